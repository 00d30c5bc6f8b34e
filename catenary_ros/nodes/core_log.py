"""The core's notices in a node's ROS log.

The physics core is ROS-free, so it says what a user should know while it works (a modal basis being computed:
~35 s at the seed line's default mesh, minutes on bigger lines) on Python's `logging`, logger
``catenary_ros.core``. A node forwards those records to its rclpy logger, so they appear where its other lines
do (the console, /rosout, the ROS log files)."""
from __future__ import annotations

import logging

CORE_LOGGER = "catenary_ros.core"


class RosLogHandler(logging.Handler):
    """A logging handler that writes through an rclpy logger, at the record's level."""

    def __init__(self, ros_logger):
        super().__init__(logging.INFO)
        self.ros_logger = ros_logger

    def emit(self, record: logging.LogRecord) -> None:
        text = record.getMessage()
        if record.levelno >= logging.ERROR:
            self.ros_logger.error(text)
        elif record.levelno >= logging.WARNING:
            self.ros_logger.warning(text)
        else:
            self.ros_logger.info(text)


def forward_core_log(ros_logger) -> RosLogHandler:
    """Start forwarding the core's INFO and higher records to ``ros_logger``; stop_forwarding() ends it."""
    handler = RosLogHandler(ros_logger)
    core = logging.getLogger(CORE_LOGGER)
    core.addHandler(handler)
    if not core.isEnabledFor(logging.INFO):
        core.setLevel(logging.INFO)
    return handler


def stop_forwarding(handler: RosLogHandler) -> None:
    logging.getLogger(CORE_LOGGER).removeHandler(handler)
