"""Stopping on SIGINT without a KeyboardInterrupt.

rclpy's signal handlers (installed by rclpy.init) shut the context down and then call the Python handler that was
there before. Python's default one raises KeyboardInterrupt at whatever line runs at that moment, also inside an
object's __del__ (rclpy's Task.__del__ was seen), where it cannot be caught and prints a traceback. With this
handler in place first, a SIGINT only shuts the context down (rclpy's part), and the node's loop ends through
rclpy.ok() / ExternalShutdownException like on SIGTERM.
"""
from __future__ import annotations

import signal
import threading


def _context_shutdown_is_enough(signum, frame) -> None:
    """(rclpy has already shut its context down when this runs.)"""


def stop_on_sigint_without_keyboard_interrupt() -> None:
    """Call before rclpy.init(), from the main thread (elsewhere Python cannot set handlers: a no-op)."""
    if threading.current_thread() is threading.main_thread():
        signal.signal(signal.SIGINT, _context_shutdown_is_enough)
