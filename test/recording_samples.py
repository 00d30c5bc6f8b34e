"""Sample messages of the sim node's types, and helpers to write/compare them (recording tests)."""
import math
import threading
from typing import List, Tuple

import numpy as np

NS = 1_000_000_000


def qos(depth=100):
    from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=depth,
                      reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.VOLATILE)


def stamp(time_ns):
    from builtin_interfaces.msg import Time
    return Time(sec=time_ns // NS, nanosec=time_ns % NS)


def topic_types():
    from diagnostic_msgs.msg import DiagnosticArray
    from geometry_msgs.msg import PointStamped, WrenchStamped
    from rosgraph_msgs.msg import Clock
    from sensor_msgs.msg import JointState
    from std_msgs.msg import Bool
    from visualization_msgs.msg import MarkerArray
    return {
        '/contact/force': WrenchStamped,
        '/pantograph/joint_states': JointState,
        '/pantograph/panhead_height': PointStamped,
        '/catenary/uplift': PointStamped,
        '/contact/in_contact': Bool,
        '/catenary/wire_profile': MarkerArray,
        '/diagnostics': DiagnosticArray,
        '/clock': Clock,
    }


def make_message(topic: str, k: int, time_ns: int):
    """A message for step k with values that differ per step and per field."""
    from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
    from geometry_msgs.msg import Point, PointStamped, WrenchStamped
    from rosgraph_msgs.msg import Clock
    from sensor_msgs.msg import JointState
    from std_msgs.msg import Bool, ColorRGBA, Header
    from visualization_msgs.msg import Marker, MarkerArray
    t = stamp(time_ns)
    if topic == '/contact/force':
        m = WrenchStamped()
        m.header.stamp, m.header.frame_id = t, 'pantograph'
        m.wrench.force.z = 150.0 + 40.0 * math.sin(0.01 * k) + k * 1e-6
        m.wrench.torque.x = -k * 0.5
        return m
    if topic == '/pantograph/joint_states':
        return JointState(header=Header(stamp=t, frame_id='pantograph'),
                          name=['frame', 'plunger', 'panhead'],
                          position=[0.01 * k, -0.002 * k, 1e-3 * math.cos(k)],
                          velocity=[0.1, 0.2 + k, -0.3], effort=[float(k % 7), 0.0, 0.0])
    if topic in ('/pantograph/panhead_height', '/catenary/uplift'):
        m = PointStamped()
        m.header.stamp, m.header.frame_id = t, 'catenary'
        m.point.x = k * 83.33e-3
        m.point.z = (0.05 if topic == '/catenary/uplift' else -0.01) * math.sin(0.002 * k)
        return m
    if topic == '/contact/in_contact':
        return Bool(data=(k % 5) != 0)
    if topic == '/catenary/wire_profile':
        xs = np.linspace(0.0, 63.0, 20 + k % 3)
        line = Marker(ns='contact_wire', id=1, type=Marker.LINE_STRIP, action=Marker.ADD)
        line.header.stamp, line.header.frame_id = t, 'catenary'
        line.pose.orientation.w = 1.0
        line.scale.x = 0.02
        line.color = ColorRGBA(r=1.0, g=0.5, b=0.0, a=1.0)
        line.points = [Point(x=float(x), y=0.0, z=5.08 + 0.001 * k * float(x)) for x in xs]
        drop = Marker(ns='droppers', id=2, type=Marker.LINE_LIST, action=Marker.ADD)
        drop.header.stamp, drop.header.frame_id = t, 'catenary'
        drop.points = [Point(x=4.5, z=6.48), Point(x=4.5, z=5.08 + 1e-4 * k)]
        return MarkerArray(markers=[line, drop])
    if topic == '/diagnostics':
        m = DiagnosticArray()
        m.header.stamp = t
        m.status = [DiagnosticStatus(level=DiagnosticStatus.OK, name='sim: timing',
                                     message='ok', hardware_id='catenary_ros',
                                     values=[KeyValue(key='real_time_factor', value=f'{1 + k * 1e-3:.6f}'),
                                             KeyValue(key='note', value='text')])]
        return m
    if topic == '/clock':
        return Clock(clock=t)
    raise KeyError(topic)


def rates(fast_every=1, profile_every=50, diag_every=1000):
    """How often (in steps) each topic is published, as the node does (fast topics every step)."""
    every = {t: fast_every for t in topic_types()}
    every['/catenary/wire_profile'] = profile_every
    every['/diagnostics'] = diag_every
    return every


def write_sample(recorder, steps: int, dt_ns: int = 1_000_000, every=None,
                 t0_ns: int = 0, batched: bool = False) -> List[Tuple[str, int, int, object]]:
    """Register all topics and write `steps` steps; returns [(topic, log_ns, pub_ns, msg)].

    batched: as the sim node does, serialize and hand each step's run of messages with one
    publish time to write_many() (the rest one by one with write())."""
    from rclpy.serialization import serialize_message
    every = every or rates()
    types = topic_types()
    for topic, cls in types.items():
        recorder.register(topic, cls, qos(10 if topic in ('/diagnostics', '/catenary/wire_profile')
                                          else 100))
    written = []
    for k in range(steps):
        time_ns = t0_ns + k * dt_ns
        run = []
        for topic in types:
            if k % every[topic]:
                continue
            msg = make_message(topic, k, time_ns)
            publish_ns = time_ns + 17 if topic == '/contact/in_contact' else time_ns
            if not batched:
                recorder.write(topic, msg, time_ns, publish_ns)
            elif publish_ns == time_ns:
                run.append((topic, serialize_message(msg)))
            else:
                recorder.write_many(tuple(t for t, _ in run), [d for _, d in run], time_ns)
                run = []
                recorder.write(topic, msg, time_ns, publish_ns)
            written.append((topic, time_ns, publish_ns, msg))
        if run:
            recorder.write_many(tuple(t for t, _ in run), [d for _, d in run], time_ns)
    return written


def _plain(value):
    if hasattr(value, 'tolist') and not isinstance(value, (str, bytes)):
        return value.tolist()
    if isinstance(value, (bytes, bytearray)):   # rclpy: byte fields are 1-byte bytes
        return value[0] if len(value) == 1 else list(value)
    return value


def assert_same(expected, actual, where='msg'):
    """Field-by-field equality of an rclpy message with a decoded one (mcap_ros2 or rosbags)."""
    fields = getattr(type(expected), 'get_fields_and_field_types', None)
    if fields is None:
        exp, act = _plain(expected), _plain(actual)
        if isinstance(exp, (list, tuple)):
            act = list(act)
            assert len(exp) == len(act), f'{where}: length {len(act)} != {len(exp)}'
            for i, (e, a) in enumerate(zip(exp, act)):
                assert_same(e, a, f'{where}[{i}]')
            return
        assert exp == act, f'{where}: {act!r} != {exp!r}'
        return
    for name in fields():
        assert_same(getattr(expected, name), getattr(actual, name), f'{where}.{name}')


class SpinningNode:
    """An rclpy node in its own context, spun by a background thread (test-side subscribers)."""

    def __init__(self, name: str):
        import rclpy
        from rclpy.executors import SingleThreadedExecutor
        self.context = rclpy.Context()
        rclpy.init(context=self.context)
        self.node = rclpy.create_node(name, context=self.context)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self.running = False
        self.thread = threading.Thread(target=self._spin, daemon=True)

    def start(self):
        """Call after creating the subscriptions."""
        self.running = True
        self.thread.start()

    def _spin(self):
        while self.running and self.context.ok():
            self.executor.spin_once(timeout_sec=0.05)

    def close(self):
        self.running = False
        self.thread.join(timeout=5)
        self.executor.shutdown()
        self.node.destroy_node()
        self.context.try_shutdown()


class SchedulingProbe:
    """A thread beside a timing test that sleeps `period_s` at a time and keeps how late it wakes: what the
    machine's scheduling does to a sleeping process while the test runs. A test takes its slack from it
    instead of a fixed allowance a loaded machine can exceed.

        with SchedulingProbe() as probe:
            ...                                   # the timed part of the test
        bound = expected_s + probe.slack_s(floor_s=0.05)
    """

    def __init__(self, period_s: float = 0.001):
        self.period_s = period_s
        self._late: List[float] = []
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)

    def _run(self) -> None:
        import time
        due = time.monotonic()
        while not self._stop.is_set():
            due += self.period_s
            pause = due - time.monotonic()
            if pause > 0:
                time.sleep(pause)
            now = time.monotonic()
            self._late.append(max(0.0, now - due))
            due = max(due, now)          # after a stall, measure the next period from now

    def __enter__(self) -> 'SchedulingProbe':
        self._thread.start()
        return self

    def __exit__(self, *exc) -> None:
        self._stop.set()
        self._thread.join(timeout=5)

    @property
    def late_s(self) -> np.ndarray:
        return np.array(self._late if self._late else [0.0])

    def slack_s(self, floor_s: float, factor: float = 3.0, cap_s: float = math.inf) -> float:
        """max(floor_s, factor x the worst lateness seen), at most cap_s (where a larger slack would let the
        test pass a real failure)."""
        return min(cap_s, max(floor_s, factor * float(self.late_s.max())))

    def percentile_s(self, q: float) -> float:
        return float(np.percentile(self.late_s, q))


def record_simulated_pass(path, cfg, speed_kmh=None, dropper_every=0, dropper_radius_m=None, roof=None,
                          roof_every=1, parameters=None):
    """Run one pass of the ModelConfig `cfg` (core Simulation, until past the analysed window) and record what
    the sim node records of it for `catenary report`: the config metadata and attachment, the fast topics the
    report reads, every `dropper_every` steps catenary/dropper_forces (the droppers within `dropper_radius_m`,
    default a span, of the pantograph, as the node publishes them) and, with `roof` (a function t -> (z, z')),
    every `roof_every` steps a pantograph/base_motion message that also drives the simulation
    (set_base_state), as the node takes it (None: no message). Returns {'dropper_samples': [(log_ns, index, forces)],
    'roof_samples': [(log_ns, z)], 'steps': n}."""
    from geometry_msgs.msg import PointStamped, WrenchStamped
    from sensor_msgs.msg import JointState
    from std_msgs.msg import Header

    from catenary_ros.core.simulation import make_simulation
    from catenary_ros.recording.metadata import encode_dict
    from catenary_ros.recording.writer import McapRecorder
    speed_kmh = cfg.simulation.speed_kmh if speed_kmh is None else speed_kmh
    sim = make_simulation(cfg, speed_kmh=speed_kmh, end='window')
    radius = cfg.line.span_length_m if dropper_radius_m is None else dropper_radius_m
    rec = McapRecorder(str(path))
    rec.add_metadata('catenary_ros.config', encode_dict(cfg.to_dict()))
    rec.add_metadata('catenary_ros.parameters', encode_dict({'speed_kmh': float(speed_kmh), **(parameters or {})}))
    name = cfg.source_path.name if cfg.source_path else f'{cfg.name}.yaml'
    rec.add_attachment(name, 'application/yaml', cfg.source_text.encode('utf-8'), 0)
    for topic, cls in (('/contact/force', WrenchStamped), ('/pantograph/panhead_height', PointStamped),
                       ('/catenary/uplift', PointStamped), ('/catenary/support_uplift', PointStamped)):
        rec.register(topic, cls, qos())
    if dropper_every:
        rec.register('/catenary/dropper_forces', JointState, qos(10))
    if roof is not None:
        rec.register('/pantograph/base_motion', JointState, qos(10))
    out = {'dropper_samples': [], 'roof_samples': [], 'steps': 0}
    while not sim.finished:
        k = sim.step_index
        state = roof(sim.time_s) if roof is not None and k % roof_every == 0 else None
        if state is not None:   # received before the step, at the time of the last one
            time_ns = round(sim.time_s * NS)
            z, z_dot = state
            sim.set_base_state(0, z, z_dot)
            rec.write('/pantograph/base_motion', JointState(header=Header(stamp=stamp(time_ns)), name=['roof'],
                                                            position=[z], velocity=[z_dot]), time_ns)
            out['roof_samples'].append((time_ns, z))
        sample = sim.step().pantographs[0]
        time_ns = round(sim.time_s * NS)
        force = WrenchStamped()
        force.header.stamp = stamp(time_ns)
        force.wrench.force.z = float(sample.contact_force_n)
        rec.write('/contact/force', force, time_ns)
        for topic, x, z in (('/pantograph/panhead_height', sample.position_m, 0.0),
                            ('/catenary/uplift', sample.position_m, sample.uplift_m),
                            ('/catenary/support_uplift', sample.nearest_support_x_m, sample.nearest_support_uplift_m)):
            p = PointStamped()
            p.header.stamp = stamp(time_ns)
            p.point.x, p.point.z = float(x), float(z)
            rec.write(topic, p, time_ns)
        if dropper_every and sim.step_index % dropper_every == 0:
            near = sim.droppers_near(radius)
            forces = sim.dropper_forces()[near]
            rec.write('/catenary/dropper_forces',
                      JointState(header=Header(stamp=stamp(time_ns)), name=[f'dropper_{j}' for j in near.tolist()],
                                 position=sim.dropper_positions_m[near].tolist(), effort=forces.tolist()), time_ns)
            out['dropper_samples'].append((time_ns, near, forces))
    rec.close()
    out['steps'] = sim.step_index
    return out
