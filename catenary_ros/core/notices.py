"""The core's notices: what a user should hear while the core works (a modal basis being computed takes ~35 s at
the seed line's default mesh, minutes on bigger lines), on Python's `logging`, logger ``catenary_ros.core``, so
that the core stays ROS-free. Who shows them: the CLI and its sweep workers on stderr (show_on_stderr), the sim
node in its ROS log (nodes/core_log.py)."""
from __future__ import annotations

import logging
import sys

LOGGER = "catenary_ros.core"


class StderrNotices(logging.Handler):
    """Each notice as a line on the sys.stderr of the moment, in one write: a sweep's workers share that stderr,
    and print()'s separate write of the newline let their lines run into each other."""

    def emit(self, record: logging.LogRecord) -> None:
        stream = sys.stderr
        stream.write(record.getMessage() + "\n")
        stream.flush()


def show(handler: logging.Handler) -> logging.Handler:
    """Send the core's INFO and higher records to ``handler`` (until hide(handler))."""
    core = logging.getLogger(LOGGER)
    core.addHandler(handler)
    if not core.isEnabledFor(logging.INFO):
        core.setLevel(logging.INFO)
    return handler


def hide(handler: logging.Handler) -> None:
    logging.getLogger(LOGGER).removeHandler(handler)


def shown() -> bool:
    """Whether this process shows the core's notices (a sweep's workers then do too)."""
    return logging.getLogger(LOGGER).isEnabledFor(logging.INFO)


def show_on_stderr() -> None:
    """show() on stderr, once per process however often it is called."""
    if not any(isinstance(h, StderrNotices) for h in logging.getLogger(LOGGER).handlers):
        show(StderrNotices())
