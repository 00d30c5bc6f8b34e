"""`ros2 run catenary_ros replay <file.mcap>`: republish a recording with its original timing.

Like `ros2 bag play`: every recorded topic (or a selection) is published on its recorded name
with the QoS stored in the channel metadata (offered_qos_profiles), messages spaced as their
log times were (scaled by --rate), the recorded /clock included (or a /clock generated from
the recording's time with --clock HZ), from --start-offset seconds into the recording, once
or --loop'ed. Messages are published as the recorded CDR bytes (no decode/encode).

    replay run.mcap [--rate 2.0] [--loop] [--start-offset 10] [--topics /contact/force ...]
                    [--clock 100] [--delay 0.5] [--wait-for-subscribers]
                    [--ros-args ...]
"""
import argparse
import itertools
import signal
import sys
import threading
import time
from typing import Dict, List, Optional

_NS = 1_000_000_000
#: at the end of playback, how long to wait for reliable subscribers to acknowledge the last messages
ACK_TIMEOUT_S = 5.0


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog='replay', description=__doc__.split('\n\n')[1],
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument('file', help='recording (.mcap)')
    p.add_argument('-r', '--rate', type=float, default=1.0,
                   help='playback speed factor (2.0 = twice as fast), default 1.0')
    p.add_argument('-l', '--loop', action='store_true', help='start again at the end')
    p.add_argument('--start-offset', type=float, default=0.0, metavar='S',
                   help='start S seconds (recording time) after the first message')
    p.add_argument('--topics', nargs='+', metavar='TOPIC',
                   help='replay only these topics (default: all)')
    p.add_argument('--clock', type=float, default=None, metavar='HZ',
                   help='publish /clock at HZ from the recording time instead of the recorded '
                        '/clock messages')
    p.add_argument('-d', '--delay', type=float, default=0.0, metavar='S',
                   help='wait S seconds (wall time) before playing')
    p.add_argument('--wait-for-subscribers', action='store_true',
                   help='before playing, wait (up to --wait-timeout) until every replayed '
                        'topic has a subscriber')
    p.add_argument('--wait-timeout', type=float, default=10.0, metavar='S',
                   help='limit for --wait-for-subscribers, default 10 s')
    return p


def parse_args(argv: List[str]) -> argparse.Namespace:
    parser = build_parser()
    args = parser.parse_args(argv)
    if not args.rate > 0:
        parser.error(f'--rate must be > 0, got {args.rate}')
    if args.start_offset < 0:
        parser.error(f'--start-offset must be >= 0, got {args.start_offset}')
    if args.clock is not None and not args.clock > 0:
        parser.error(f'--clock must be > 0 Hz, got {args.clock}')
    if args.delay < 0:
        parser.error(f'--delay must be >= 0, got {args.delay}')
    if args.topics:
        args.topics = [t if t.startswith('/') else '/' + t for t in args.topics]
    return args


class Player:
    """Publishes the messages of one recording on a schedule; no ROS executor needed."""

    def __init__(self, node, args, info):
        from rclpy.qos import QoSProfile

        from catenary_ros.recording.loader import message_class
        from catenary_ros.recording.qos import QoSYamlError, profiles_from_yaml

        self.node, self.args, self.info = node, args, info
        self.stop = threading.Event()
        log = node.get_logger()
        wanted = args.topics or sorted(info.topics)
        missing = [t for t in wanted if t not in info.topics]
        if missing:
            raise ValueError(f'{info.path}: no topic {missing[0]!r} in the recording '
                             f'(topics: {", ".join(sorted(info.topics))})')
        if args.clock is not None:
            wanted = [t for t in wanted if t != '/clock']
        self.publishers: Dict[str, object] = {}
        for topic in wanted:
            meta = info.topics[topic]
            cls = message_class(meta.type_name)
            if cls is None:
                log.warning(f'{topic}: type {meta.type_name} not installed, not replayed')
                continue
            try:
                profiles = profiles_from_yaml(meta.metadata.get('offered_qos_profiles', ''))
            except QoSYamlError as exc:
                log.warning(f'{topic}: offered_qos_profiles unreadable ({exc}); '
                            'using reliable, keep_last 10')
                profiles = []
            qos = profiles[0] if profiles else QoSProfile(depth=10)
            self.publishers[topic] = node.create_publisher(cls, topic, qos)
        self.clock_pub = None
        if args.clock is not None:
            from rosgraph_msgs.msg import Clock
            self.clock_pub = node.create_publisher(Clock, '/clock', QoSProfile(depth=10))
        self.published = 0

    def wait_for_subscribers(self) -> bool:
        deadline = time.monotonic() + self.args.wait_timeout
        pubs = list(self.publishers.values()) + ([self.clock_pub] if self.clock_pub else [])
        while time.monotonic() < deadline:
            if all(p.get_subscription_count() > 0 for p in pubs):
                return True
            if self.stop.wait(0.02):
                return False
        return False

    def _publish_clock(self, time_ns: int) -> None:
        from rosgraph_msgs.msg import Clock
        msg = Clock()
        msg.clock.sec, msg.clock.nanosec = divmod(int(time_ns), _NS)
        self.clock_pub.publish(msg)

    def play_once(self) -> bool:
        """One pass; False if stopped."""
        from catenary_ros.recording.loader import iter_raw_messages
        args, info = self.args, self.info
        start_ns = info.start_ns + int(round(args.start_offset * _NS))
        clock_period_ns = int(_NS / args.clock) if args.clock else None
        next_clock_ns = start_ns
        messages = iter_raw_messages(info.path, list(self.publishers), info, start_ns)
        first = next(messages, None)     # opening the file and the first chunk takes time:
        wall0 = time.monotonic()         # start the schedule once the first message is ready
        for raw in itertools.chain([first] if first is not None else [], messages):
            if clock_period_ns is not None:
                while next_clock_ns <= raw.log_time_ns:
                    if not self._wait_until(wall0 + (next_clock_ns - start_ns) / args.rate / _NS):
                        return False
                    self._publish_clock(next_clock_ns)
                    next_clock_ns += clock_period_ns
            if not self._wait_until(wall0 + (raw.log_time_ns - start_ns) / args.rate / _NS):
                return False
            self.publishers[raw.topic].publish(raw.data)
            self.published += 1
        return not self.stop.is_set()

    def wait_for_acknowledgements(self, timeout_s: float) -> bool:
        """Until every reliable subscriber has acknowledged every message (best-effort topics: at once).
        Destroying the node right after the last publish loses the samples still in flight to a
        subscriber that was descheduled for a moment."""
        from rclpy.duration import Duration
        deadline = time.monotonic() + timeout_s
        pubs = list(self.publishers.values()) + ([self.clock_pub] if self.clock_pub else [])
        return all(p.wait_for_all_acked(Duration(seconds=max(0.0, deadline - time.monotonic()))) for p in pubs)

    def _wait_until(self, wall_target: float) -> bool:
        delay = wall_target - time.monotonic()
        if delay > 0:
            return not self.stop.wait(delay)
        return not self.stop.is_set()


def main(argv: Optional[List[str]] = None) -> int:
    argv = list(sys.argv if argv is None else argv)
    from rclpy.utilities import remove_ros_args
    args = parse_args(remove_ros_args(argv)[1:])

    from catenary_ros.recording.loader import RecordingFileError, inspect_recording
    try:
        info = inspect_recording(args.file)
    except RecordingFileError as exc:
        print(f'replay: error: {exc}', file=sys.stderr)
        return 1
    if args.start_offset * _NS > info.end_ns - info.start_ns:
        print(f'replay: error: --start-offset {args.start_offset:g} s is past the end of '
              f'{args.file} ({info.duration_s:.3f} s long)', file=sys.stderr)
        return 1

    import rclpy
    from rclpy.signals import SignalHandlerOptions
    rclpy.init(args=argv, signal_handler_options=SignalHandlerOptions.NO)
    node = rclpy.create_node('replay')
    code = 0
    try:
        try:
            player = Player(node, args, info)
        except ValueError as exc:
            print(f'replay: error: {exc}', file=sys.stderr)
            return 1

        def on_signal(signum, frame):
            player.stop.set()
        signal.signal(signal.SIGINT, on_signal)
        signal.signal(signal.SIGTERM, on_signal)

        log = node.get_logger()
        if args.delay and player.stop.wait(args.delay):
            return 0
        if args.wait_for_subscribers and not player.wait_for_subscribers():
            if player.stop.is_set():
                return 0
            log.warning(f'not every topic has a subscriber after {args.wait_timeout:g} s; '
                        'playing anyway')
        log.info(f'replaying {info.path}: {len(player.publishers)} topics, '
                 f'{info.duration_s:.3f} s of recording at rate {args.rate:g}'
                 + (', looping' if args.loop else ''))
        while player.play_once() and args.loop:
            pass
        if not player.stop.is_set() and not player.wait_for_acknowledgements(ACK_TIMEOUT_S):
            log.warning(f'not every subscriber acknowledged every message within {ACK_TIMEOUT_S:g} s')
        log.info(f'replay done: {player.published} messages published')
    except RecordingFileError as exc:
        print(f'replay: error: {exc}', file=sys.stderr)
        code = 1
    finally:
        node.destroy_node()
        if rclpy.ok():
            rclpy.shutdown()
    return code


if __name__ == '__main__':
    sys.exit(main())
