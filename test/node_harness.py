"""Helpers for the process-level node tests (test_node_*.py): an in-process rclpy probe and small model configs.

The node under test runs as the colcon-installed executable (conftest.py's `start_installed`); the test process
talks to it over DDS through a Probe: its own rclpy context, a node and an executor spinning in a background
thread, so the test body can poll (conftest's `wait_until`) instead of sleeping.
"""
from __future__ import annotations

import math
import threading
import uuid
from pathlib import Path
from typing import Any, Callable, Optional

import yaml

REPO_ROOT = Path(__file__).resolve().parents[1]
SEED_CONFIG = REPO_ROOT / 'config' / 'seed_ktx.yaml'


def ros_args(**params: Any) -> list[str]:
    """['--ros-args', '-p', 'name:=value', ...] with ROS-YAML spelling (floats keep a decimal point)."""
    args = ['--ros-args']
    for name, value in params.items():
        if isinstance(value, bool):
            text = 'true' if value else 'false'
        elif isinstance(value, float):
            text = repr(value) if math.isfinite(value) else str(value)
        else:
            text = str(value)
        args += ['-p', f'{name}:={text}']
    return args


def short_line_config(tmp_path: Path, n_spans: int = 4, **changes) -> Path:
    """The seed line shortened to `n_spans` (window: the two middle spans), with optional top-level changes."""
    data = yaml.safe_load(SEED_CONFIG.read_text())
    data['name'] = changes.pop('name', f'seed_ktx_{n_spans}spans')
    data['line']['n_spans'] = n_spans
    mid = n_spans // 2
    data['analysis']['window_spans'] = [mid, mid + 1]
    data.update(changes)
    path = tmp_path / f'{data["name"]}.yaml'
    path.write_text(yaml.safe_dump(data, sort_keys=False))
    return path


def stamp_ns(header_or_time) -> int:
    t = getattr(header_or_time, 'stamp', header_or_time)
    return t.sec * 1_000_000_000 + t.nanosec


def diag_values(array_msg, status_suffix: str) -> Optional[dict]:
    """Key/values of the DiagnosticStatus whose name ends with `status_suffix` (e.g. ': stepping')."""
    for status in array_msg.status:
        if status.name.endswith(status_suffix):
            return {kv.key: kv.value for kv in status.values}
    return None


class Probe:
    """A test-side ROS node on its own context, spun in a background thread."""

    def __init__(self):
        import rclpy
        from rclpy.executors import SingleThreadedExecutor

        self.context = rclpy.Context()
        rclpy.init(context=self.context)
        self.node = rclpy.create_node(f'probe_{uuid.uuid4().hex[:8]}', context=self.context)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self._clients: dict = {}
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._spin, daemon=True)
        self._thread.start()

    def _spin(self) -> None:
        while not self._stop.is_set() and self.context.ok():
            self.executor.spin_once(timeout_sec=0.02)

    @staticmethod
    def qos(depth: int = 1000):
        from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
        return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=depth, reliability=ReliabilityPolicy.RELIABLE)

    def collect(self, topic: str, msg_type, depth: int = 1000) -> list:
        """Subscribe; returns the list the received messages are appended to (in arrival order)."""
        received: list = []
        self.subscribe(topic, msg_type, received.append, depth)
        return received

    def subscribe(self, topic: str, msg_type, callback: Callable[[Any], None], depth: int = 1000):
        """`callback(message)` on the probe's executor thread for each message received."""
        return self.node.create_subscription(msg_type, topic, callback, self.qos(depth))

    def publisher(self, topic: str, msg_type, depth: int = 100):
        return self.node.create_publisher(msg_type, topic, self.qos(depth))

    def every(self, period_s: float, callback: Callable[[], None]):
        """Wall-clock timer on the probe's executor (e.g. to send commands continuously)."""
        return self.node.create_timer(period_s, callback)

    def topic_types(self) -> dict[str, list[str]]:
        return dict(self.node.get_topic_names_and_types())

    def call(self, srv_type, name: str, request, timeout_s: float = 10.0):
        # Clients are kept, not destroyed: destroying one while the executor thread waits on it is a race.
        client = self._clients.get((srv_type, name))
        if client is None:
            client = self._clients[(srv_type, name)] = self.node.create_client(srv_type, name)
        if not client.wait_for_service(timeout_sec=timeout_s):
            raise TimeoutError(f'service {name} not available after {timeout_s} s')
        future = client.call_async(request)
        done = threading.Event()
        future.add_done_callback(lambda _f: done.set())
        if not done.wait(timeout_s):
            raise TimeoutError(f'service {name}: no response after {timeout_s} s')
        return future.result()

    def set_parameters(self, node_name: str, timeout_s: float = 10.0, **values) -> list:
        """Set parameters of another node; returns its SetParametersResult list (successful, reason)."""
        from rcl_interfaces.srv import SetParameters
        from rclpy.parameter import Parameter
        request = SetParameters.Request(parameters=[Parameter(k, value=v).to_parameter_msg()
                                                    for k, v in values.items()])
        return self.call(SetParameters, f'{node_name}/set_parameters', request, timeout_s).results

    def get_parameters(self, node_name: str, *names: str, timeout_s: float = 10.0) -> list:
        from rcl_interfaces.srv import GetParameters
        from rclpy.parameter import parameter_value_to_python
        response = self.call(GetParameters, f'{node_name}/get_parameters', GetParameters.Request(names=list(names)),
                             timeout_s)
        return [parameter_value_to_python(v) for v in response.values]

    def close(self) -> None:
        self._stop.set()
        self._thread.join(timeout=5.0)
        self.executor.shutdown()
        self.node.destroy_node()
        self.context.try_shutdown()
