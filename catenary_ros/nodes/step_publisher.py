"""A step's results out of the sim node: each pantograph's fast topics and /clock, the wire profile, the dropper
forces; each published and recorded as the same CDR bytes. The hot path (every published step).

Fast path: every message is serialized once, into a template (fast_cdr.py), and the same bytes are published
(rclpy's Publisher.publish takes bytes) and recorded: no message objects, no second serialization for the
recording. Where a template cannot be made, the messages are built (messages.SampleMessages) and serialized.
"""
from __future__ import annotations

from typing import Optional

from rclpy.serialization import serialize_message
from rosgraph_msgs.msg import Clock as ClockMsg
from sensor_msgs.msg import JointState
from visualization_msgs.msg import MarkerArray

from catenary_ros.nodes import messages as msgs
from catenary_ros.nodes.fast_cdr import ClockCdr, SampleCdr
from catenary_ros.nodes.wire_profile_cdr import WireProfileSerializer


class StepPublisher:
    """The publishers of a step's results. `settings.params` is the node's current SimParameters (publish_clock
    is read at each publish); `recording` is the run's RunRecording or None (set at the start of each run)."""

    def __init__(self, node, settings, log):
        self._node = node
        self._settings = settings
        self._log = log
        self.recording = None
        self._clock_pub = node.create_publisher(ClockMsg, msgs.CLOCK, msgs.qos(msgs.FAST_QOS_DEPTH))
        self._profile_pub = node.create_publisher(MarkerArray, msgs.WIRE_PROFILE, msgs.qos(msgs.SLOW_QOS_DEPTH))
        # Resolved names, looked up once (Publisher.topic_name is a call into rcl each time).
        self.clock_topic = self._clock_pub.topic_name
        self.profile_topic = self._profile_pub.topic_name
        self._clock_cdr = ClockCdr()
        self._profile_serializer = WireProfileSerializer()
        self._dropper_pub = None        # catenary/dropper_forces, made once a model asks for it
        self._dropper_topic: Optional[str] = None
        self._dropper_forces_on = False
        self._pubs: list[dict] = []          # per pantograph: relative topic -> publisher
        self._pub_topics: list[dict] = []    # per pantograph: relative topic -> (publisher, resolved name)
        self._fast_record_topics: tuple = ((), ())
        self._builders: list[msgs.SampleMessages] = []
        self._sample_cdrs: Optional[list[SampleCdr]] = None
        self._sim = None
        self._span_m = 0.0
        self._last_control_msgs: list = []   # lockstep: the last control step's messages, to send again

    # -- set-up ----------------------------------------------------------------------------------------------------
    def make_pantograph_publishers(self, names) -> None:
        """The fast topics of each pantograph, under the naming scheme of messages.py (the old ones destroyed)."""
        for pubs in self._pubs:
            for pub in pubs.values():
                self._node.destroy_publisher(pub)
        fast = msgs.qos(msgs.FAST_QOS_DEPTH)
        self._pubs, self._pub_topics = [], []
        for i in range(len(names)):
            ns = msgs.pantograph_namespace(names, i)
            self._pubs.append({topic: self._node.create_publisher(msg_type, ns + topic, fast)
                               for topic, msg_type in msgs.FAST_TOPIC_TYPES.items()})
            self._pub_topics.append({topic: (pub, pub.topic_name) for topic, pub in self._pubs[-1].items()})
        # the recorder's layouts of a fast step (see publish_fast), without and with /clock
        fast_names = tuple(pubs[topic][1] for pubs in self._pub_topics for topic in msgs.FAST_TOPIC_TYPES)
        self._fast_record_topics = (fast_names, (self.clock_topic,) + fast_names)

    def new_model(self, sim, cfg) -> None:
        """The simulation whose results are published, and its model's config (the dropper forces topic)."""
        self._sim = sim
        self._span_m = cfg.line.span_length_m
        self._dropper_forces_on = cfg.analysis.dropper_statistics
        if self._dropper_forces_on and self._dropper_pub is None:
            self._dropper_pub = self._node.create_publisher(JointState, msgs.DROPPER_FORCES,
                                                            msgs.qos(msgs.SLOW_QOS_DEPTH))
            self._dropper_topic = self._dropper_pub.topic_name
        names = sim.pantograph_names
        self._builders = [msgs.SampleMessages(name, sim.mass_names[i]) for i, name in enumerate(names)]
        try:     # the fast path (fast_cdr.py); the plain one if a template cannot be made
            self._sample_cdrs = [SampleCdr(name, sim.mass_names[i]) for i, name in enumerate(names)]
        except ValueError as exc:
            self._log.warning(f'fast message path unavailable ({exc}): building messages instead')
            self._sample_cdrs = None

    def new_run(self, recording) -> None:
        """A run starts: its recording (RunRecording or None); no control step kept."""
        self.recording = recording
        self._last_control_msgs = []

    def model_channels(self) -> list:
        """Recording channels (topic, type, QoS) of the model's topics: the dropper forces if the model has them,
        then each pantograph's fast topics."""
        fast, slow = msgs.qos(msgs.FAST_QOS_DEPTH), msgs.qos(msgs.SLOW_QOS_DEPTH)
        channels = [(self._dropper_topic, JointState, slow)] if self._dropper_forces_on else []
        for pubs in self._pubs:
            channels += [(pub.topic_name, msgs.FAST_TOPIC_TYPES[topic], fast) for topic, pub in pubs.items()]
        return channels

    def contact_force_subscribers(self, i: int) -> int:
        """Subscribers of pantograph i's contact force (lockstep: a controller is connected both ways)."""
        return self._pubs[i][msgs.CONTACT_FORCE].get_subscription_count()

    # -- per step --------------------------------------------------------------------------------------------------
    def publish_fast(self, res, t_ns: int, keep: bool = False) -> None:
        """The step result `res` on every pantograph's fast topics (and /clock), recorded; `keep`: a lockstep
        control step, kept to be sent again (republish_control_step)."""
        rec = self.recording
        if rec is not None and not rec.active:
            rec = None
        publish_clock = self._settings.params.publish_clock
        sent = []
        if publish_clock:
            sent.append((self._clock_pub, self.clock_topic, self._clock_cdr.serialize(t_ns)))
        cdrs = self._sample_cdrs
        stamp = msgs.stamp(t_ns) if cdrs is None else None
        for i, (pubs, sample) in enumerate(zip(self._pub_topics, res.pantographs)):
            if cdrs is not None:
                data = cdrs[i].serialize(t_ns, sample)
            else:
                data = {topic: serialize_message(msg) for topic, msg in self._builders[i].build(stamp, sample).items()}
            for topic in msgs.FAST_TOPIC_TYPES:
                pub, name = pubs[topic]
                sent.append((pub, name, data[topic]))
        for pub, _, data in sent:
            pub.publish(data)
        if rec is not None:
            rec.write_many(self._fast_record_topics[bool(publish_clock)], [data for _, _, data in sent], t_ns)
        if keep:
            self._last_control_msgs = [(pub, data) for pub, _, data in sent]

    def republish_control_step(self) -> None:
        for pub, data in self._last_control_msgs:
            pub.publish(data)

    def publish_profile(self, t_ns: int) -> None:
        """The wire profile now (and the dropper forces, if the model has them), recorded."""
        data = self._profile_serializer.serialize(t_ns, self._sim.wire_profile())   # see wire_profile_cdr.py
        self._profile_pub.publish(data)
        if self.recording is not None and self.recording.active:
            self.recording.write(self.profile_topic, data, t_ns)
        if self._dropper_forces_on:
            self._publish_dropper_forces(t_ns)

    def _publish_dropper_forces(self, t_ns: int) -> None:
        """The droppers within a span of a pantograph: one name each (dropper_<index along the line>), the
        position along the line [m] in `position`, the force [N] (0 when slack) in `effort`."""
        sim = self._sim
        near = sim.droppers_near(self._span_m)
        msg = JointState()
        msg.header.stamp = msgs.stamp(t_ns)
        msg.header.frame_id = 'catenary'
        msg.name = [f'dropper_{j}' for j in near.tolist()]
        msg.position = sim.dropper_positions_m[near].tolist()
        msg.effort = sim.dropper_forces()[near].tolist()
        data = serialize_message(msg)
        self._dropper_pub.publish(data)
        if self.recording is not None and self.recording.active:
            self.recording.write(self._dropper_topic, data, t_ns)
