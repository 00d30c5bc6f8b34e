"""The core's notices (core/notices.py: e.g. a modal basis being computed) in a node's ROS log: a logging handler
that writes through the node's rclpy logger, so they appear where its other lines do (the console, /rosout, the
ROS log files)."""
from __future__ import annotations

import logging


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
