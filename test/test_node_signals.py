"""SIGINT stops the nodes through rclpy's context shutdown, never as a KeyboardInterrupt: one raised inside an
object's __del__ (rclpy's Task.__del__, seen in a CI run of test_signal_stops_cleanly_...) cannot be caught and
prints a traceback. In a fresh interpreter, as signal handlers are per process."""
import subprocess
import sys

import pytest

pytest.importorskip('rclpy')

_PROGRAM = r'''
import os, signal, sys, time
import rclpy
from catenary_ros.nodes.signals import stop_on_sigint_without_keyboard_interrupt
if sys.argv[1] == 'handler':
    stop_on_sigint_without_keyboard_interrupt()
rclpy.init()
try:
    os.kill(os.getpid(), signal.SIGINT)
    deadline = time.monotonic() + 5.0
    while rclpy.ok() and time.monotonic() < deadline:   # Python code running when the signal lands
        sum(range(1000))
    print('context shut down' if not rclpy.ok() else 'context still up')
except KeyboardInterrupt:
    print('KeyboardInterrupt')
'''


@pytest.mark.parametrize('mode, expected', [('handler', 'context shut down'), ('default', 'KeyboardInterrupt')])
def test_sigint_shuts_the_context_down_without_keyboard_interrupt(ros_env, mode, expected):
    out = subprocess.run([sys.executable, '-c', _PROGRAM, mode], env=ros_env, capture_output=True, text=True,
                         timeout=60)
    assert out.stdout.strip() == expected, out.stderr[-2000:]
