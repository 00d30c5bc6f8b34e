"""Live-loop benchmarks of the `sim` node (live pacing, and what recording costs the loop).

Every run starts `sim` as its own process (the colcon-installed executable when $CATENARY_INSTALL_PREFIX is set,
else `python -m catenary_ros.nodes.sim_node`) on a private local DDS domain, stops it with SIGINT and reads the
figures the node writes itself at exit (parameter `stats_file`: achieved real-time factor, tick and step
lateness, deadline misses, recording; docs/node.md "Loop timing").

live_run()       real-time factor 1, 1 ms physics step, all fast topics every step, recording on, continuous,
                 with a CommandProbe in this process measuring command-to-effect latency, and the sim's RSS
                 sampled from /proc.
throughput()     real-time factor 0 (as fast as possible), the same topics, with and without recording,
                 alternated (off, on, off, on ...) so machine load hits both alike: steps/s and the ratio.

Command-to-effect latency (CommandProbe): the probe publishes an actuator command with a value no other
command in flight has (1.000, 1.001, ... N) every `period_s`, stamping the send instant with the system clock.
The sim applies the held command in every step and reports the applied force in pantograph/joint_states
effort[0] (stamped like the step's contact/force). The first joint_states whose effort[0] equals a command's
value names the first step computed with it (its stamp); latency = DDS reception instant, in this process, of
the contact/force message with that stamp minus the send instant. Reception instants are rmw's
`received_timestamp` (system clock, the moment DDS delivered the sample to this process), so the probe's own
executor delays are not counted; `sim_publish` is the same up to the sim's `source_timestamp` (one DDS hop
less). Commands sent before both directions are matched are not counted; a command never seen applied within
1 s is counted as lost.

    source scripts/env.sh; python -m bench.bench_live [--seconds 20] [--throughput 5]
"""
from __future__ import annotations

import argparse
import json
import os
import random
import signal
import struct
import subprocess
import sys
import tempfile
import threading
import time
from collections import OrderedDict
from pathlib import Path
from typing import Optional

from bench._common import rss_slope_mb_per_h
from bench.node_runs import command, ros_args, ros_environment  # (sets local DDS here too)

#: The hardware-in-the-loop configuration: 1 kHz physics, real time, every fast topic every step, recording on.
LIVE_PARAMS = dict(run_mode='continuous', time_step_s=0.001, real_time_factor=1.0, publish_rate_hz=1000.0,
                   record=True)
_STAMP = struct.Struct('<iI')      # header.stamp right after the 4-byte CDR encapsulation header


def percentile(values, q: float) -> Optional[float]:
    if not values:
        return None
    ordered = sorted(values)
    return ordered[min(len(ordered) - 1, max(0, int(round(q / 100.0 * (len(ordered) - 1)))))]


def summary_ms(values_s) -> dict:
    ms = [1e3 * v for v in values_s]
    return {'count': len(ms), 'p50_ms': percentile(ms, 50), 'p99_ms': percentile(ms, 99),
            'max_ms': max(ms) if ms else None, 'mean_ms': sum(ms) / len(ms) if ms else None}


def rss_mb(pid: int) -> Optional[float]:
    try:
        for line in Path(f'/proc/{pid}/status').read_text().splitlines():
            if line.startswith('VmRSS:'):
                return int(line.split()[1]) / 1024.0
    except OSError:
        return None
    return None


def children(pid: int) -> list:
    """Pids of the processes whose parent is `pid` (none expected of the sim: its recorder runs in-process)."""
    found = []
    for entry in Path('/proc').iterdir():
        if entry.name.isdigit():
            try:
                status = (entry / 'status').read_text()
            except OSError:
                continue
            if any(line.split()[1:2] == [str(pid)] for line in status.splitlines() if line.startswith('PPid:')):
                found.append(int(entry.name))
    return found


def cpu_s(pid: int) -> Optional[float]:
    """CPU seconds (user + system, all threads) a process has used so far, from /proc/<pid>/stat."""
    try:
        fields = Path(f'/proc/{pid}/stat').read_text().rsplit(')', 1)[1].split()
        return (int(fields[11]) + int(fields[12])) / os.sysconf('SC_CLK_TCK')
    except (OSError, IndexError, ValueError):
        return None


class CommandProbe:
    """Publishes distinctive actuator commands and finds the first contact-force message computed with each."""

    def __init__(self, period_s: float = 0.02):
        import rclpy
        from geometry_msgs.msg import WrenchStamped
        from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
        from sensor_msgs.msg import JointState

        self.period_s = period_s
        self.context = rclpy.Context()
        rclpy.init(context=self.context)
        self.node = rclpy.create_node(f'bench_live_probe_{os.getpid()}', context=self.context)
        qos = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1000, reliability=ReliabilityPolicy.RELIABLE)
        self._WrenchStamped, self._JointState = WrenchStamped, JointState
        self.pub = self.node.create_publisher(WrenchStamped, '/pantograph/actuator_force', qos)
        # raw: only the stamp of contact/force is needed (parsed from the CDR bytes); joint_states is decoded.
        # Received by the probe's own thread (the StepLoop's waiter + take, as the sim's StepLoop takes commands),
        # not by an executor: rclpy's executor costs ~0.2 ms of CPU per message, and at 2 x 1 kHz the probe took
        # over a third of a core from the 2-core machine the sim under test runs on. The probe has no other
        # callbacks, so it needs no executor at all (graph queries such as get_subscription_count need none).
        from catenary_ros.nodes._rclpy_adapter import subscription_waiter
        from catenary_ros.nodes.step_loop import StepLoopGroup, taken_by_the_loop
        taken_here = StepLoopGroup()
        self.force_sub = self.node.create_subscription(WrenchStamped, '/contact/force', taken_by_the_loop, qos,
                                                       raw=True, callback_group=taken_here)
        self.joint_sub = self.node.create_subscription(JointState, '/pantograph/joint_states', taken_by_the_loop,
                                                       qos, raw=True, callback_group=taken_here)
        self._waiter = subscription_waiter(self.context)
        self.lock = threading.Lock()
        self.forces_received = 0
        self._force_rx: OrderedDict[int, tuple[int, int]] = OrderedDict()   # stamp -> (received, source) ns
        self._pending: dict[float, tuple[int, int]] = {}                    # value -> (seq, sent ns)
        self._effect_stamp: dict[int, tuple[int, int]] = {}                 # stamp -> (seq, sent ns)
        self.latency_s: list[float] = []          # send -> contact/force received by DDS in this process
        self.to_publish_s: list[float] = []       # send -> contact/force published by the sim (source stamp)
        self.sent = 0
        self.lost = 0
        self._seq = 0
        self._counting = False
        self._stop = threading.Event()
        self._spin_thread = threading.Thread(target=self._spin, daemon=True)
        self._spin_thread.start()
        self._send_thread: Optional[threading.Thread] = None

    # -- receiving -------------------------------------------------------------------------------------------
    def _spin(self) -> None:
        subs = [self.force_sub, self.joint_sub]
        while not self._stop.is_set() and self.context.ok():
            if self._waiter.wait(subs, 0.05):
                self._on_messages(self._take_all(self.force_sub), self._take_all(self.joint_sub))

    def _take_all(self, sub) -> list:
        out = []
        with sub.handle:
            while True:
                got = sub.handle.take_message(sub.msg_type, sub.raw)
                if got is None:
                    return out
                out.append(got)

    def _on_messages(self, forces, joints) -> None:
        # Every message comes with rmw's reception timestamp, so draining a queue late costs no accuracy.
        from rclpy.serialization import deserialize_message
        with self.lock:
            for data, info in forces:
                sec, nsec = _STAMP.unpack_from(data, 4)
                stamp = sec * 1_000_000_000 + nsec
                self.forces_received += 1
                self._force_rx[stamp] = (info['received_timestamp'], info['source_timestamp'])
                while len(self._force_rx) > 5000:
                    self._force_rx.popitem(last=False)
                self._resolve(stamp)
            for data, _info in joints:
                msg = deserialize_message(data, self._JointState)
                if not msg.effort:
                    continue
                hit = self._pending.pop(msg.effort[0], None)
                if hit is not None:
                    stamp = msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec
                    self._effect_stamp[stamp] = hit
                    self._resolve(stamp)

    def _resolve(self, stamp: int) -> None:
        hit = self._effect_stamp.get(stamp)
        rx = self._force_rx.get(stamp)
        if hit is None or rx is None:
            return
        del self._effect_stamp[stamp]
        seq, sent_ns = hit
        if seq >= 0:
            self.latency_s.append((rx[0] - sent_ns) * 1e-9)
            self.to_publish_s.append((rx[1] - sent_ns) * 1e-9)

    # -- sending ---------------------------------------------------------------------------------------------
    def wait_connected(self, timeout_s: float) -> bool:
        """Both directions matched and the sim's topics arriving."""
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            if self.pub.get_subscription_count() > 0 and self.forces_received > 0:
                return True
            time.sleep(0.05)
        return False

    def _send_loop(self) -> None:
        # Intervals drawn uniformly from 0.5-1.5 periods, not a fixed period: a fixed 20 ms is 10 of the sim's
        # 2 ms ticks, so every command would arrive at about the same phase of the tick for a whole run, and the
        # run would measure the latency of that one phase.
        intervals = random.Random(0)
        next_at = time.monotonic()
        while not self._stop.is_set():
            self._seq += 1
            value = 1.0 + 0.001 * (self._seq % 1000)
            msg = self._WrenchStamped()
            msg.wrench.force.z = value
            now_ns = time.time_ns()
            with self.lock:
                self._expire(now_ns)
                self._pending[value] = (self._seq if self._counting else -1, now_ns)
                if self._counting:
                    self.sent += 1
            self.pub.publish(msg)
            next_at += self.period_s * (0.5 + intervals.random())
            self._stop.wait(max(0.0, next_at - time.monotonic()))

    def _expire(self, now_ns: int) -> None:
        for value, (seq, sent_ns) in list(self._pending.items()):
            if now_ns - sent_ns > 1_000_000_000:
                del self._pending[value]
                if seq >= 0:
                    self.lost += 1

    def start_sending(self) -> None:
        self._send_thread = threading.Thread(target=self._send_loop, daemon=True)
        self._send_thread.start()

    def start_counting(self) -> None:
        with self.lock:
            self._counting = True

    def stop_counting(self) -> None:
        with self.lock:
            self._counting = False

    def result(self) -> dict:
        with self.lock:
            measured = len(self.latency_s)
            return {'method': 'distinct command values, first joint_states effort[0] equal to one, the '
                              'contact/force with that stamp; rmw reception timestamps (system clock)',
                    'command_period_s': self.period_s, 'sent': self.sent, 'measured': measured,
                    'lost': self.lost, 'latency': summary_ms(self.latency_s),
                    'to_sim_publish': summary_ms(self.to_publish_s)}

    def close(self) -> None:
        self._stop.set()
        if self._send_thread is not None:
            self._send_thread.join(timeout=5)
        self._spin_thread.join(timeout=5)
        self._waiter.close()
        self.node.destroy_node()
        self.context.try_shutdown()


# ---------------------------------------------------------------------------------------------------------------
#: The machine's own scheduling jitter, measured while the sim runs: a 1 kHz loop that does nothing but sleep
#: to absolute deadlines (like cyclictest). Its lateness is what any 1 kHz process gets on this machine at that
#: moment (other jobs, the hypervisor), the floor under the sim's tick lateness.
_JITTER_LOOP = r"""
import json, sys, time
period, seconds = 0.001, float(sys.argv[1])
bins = [0] * 2501                       # 0.1 ms bins up to 250 ms
late_max, misses, n = 0.0, 0, 0
start = time.monotonic()
k = 1
while True:
    due = start + k * period
    now = time.monotonic()
    if now < due:
        time.sleep(due - now)
        now = time.monotonic()
    late = now - due
    bins[min(2500, int(late / 1e-4))] += 1
    late_max = max(late_max, late)
    n += 1
    if late > period:
        misses += 1
        k += int(late / period)         # skip the periods already missed, as the sim's timer does
    k += 1
    if now - start >= seconds:
        break
def pct(q):
    rank, acc = max(1, int(q / 100.0 * n + 0.999999)), 0
    for i, c in enumerate(bins):
        acc += c
        if acc >= rank:
            return min((i + 1) * 0.1, late_max * 1e3)
print(json.dumps({'period_s': period, 'count': n, 'p50_ms': pct(50), 'p99_ms': pct(99), 'p999_ms': pct(99.9),
                  'max_ms': late_max * 1e3, 'missed_periods': misses}))
"""


def start_jitter_reference(seconds: float) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, '-c', _JITTER_LOOP, str(seconds)], stdout=subprocess.PIPE, text=True,
                            stdin=subprocess.DEVNULL)


def jitter_result(proc: subprocess.Popen, timeout_s: float = 60.0) -> Optional[dict]:
    try:
        out, _ = proc.communicate(timeout=timeout_s)
        return json.loads(out)
    except (subprocess.TimeoutExpired, ValueError):
        proc.kill()
        proc.wait()
        return None


def _start_sim(params: dict, workdir: Path, env: Optional[dict] = None) -> tuple[subprocess.Popen, Path, Path]:
    stats = workdir / 'stats.json'
    log = workdir / 'sim.log'
    argv = command('sim') + ros_args(record_dir=str(workdir / 'recordings'), stats_file=str(stats), **params)
    out = open(log, 'w')
    proc = subprocess.Popen(argv, env=dict(ros_environment(), **(env or {})), cwd=workdir, stdout=out,
                            stderr=subprocess.STDOUT,
                            stdin=subprocess.DEVNULL, start_new_session=True)
    out.close()
    return proc, stats, log


def _wait_started(proc: subprocess.Popen, log: Path, timeout_s: float = 60.0) -> None:
    """The node logs one INFO line when it is built and about to spin (model, speed, recording)."""
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if proc.poll() is not None:
            raise RuntimeError(f'sim exited with {proc.returncode}:\n{log.read_text()[-3000:]}')
        if 'run_mode' in log.read_text(errors='replace'):
            return
        time.sleep(0.05)
    raise TimeoutError(f'sim not up within {timeout_s} s:\n{log.read_text()[-3000:]}')


def _stop_sim(proc: subprocess.Popen, stats: Path, log: Path, timeout_s: float = 30.0) -> dict:
    if proc.poll() is None:
        proc.send_signal(signal.SIGINT)
        try:
            proc.wait(timeout=timeout_s)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()
            raise RuntimeError(f'sim did not stop on SIGINT within {timeout_s} s')
    if not stats.is_file():
        raise RuntimeError(f'sim wrote no stats file (exit {proc.returncode}):\n{log.read_text()[-3000:]}')
    return json.loads(stats.read_text())


def _recording_size(workdir: Path) -> int:
    return sum(p.stat().st_size for p in (workdir / 'recordings').glob('*.mcap')) if (workdir / 'recordings').is_dir() \
        else 0


def live_run(seconds: float, tick_period_s: float = 0.002, probe: bool = True, record: bool = True,
             rss_every_s: float = 5.0, warm_s: float = 60.0, jitter_reference: bool = True, progress=None,
             sim_params: Optional[dict] = None, sim_env: Optional[dict] = None) -> dict:
    """One real-time run of `seconds` wall seconds (after start-up); see the module docstring. `sim_params`, `sim_env`:
    more parameters and environment variables of the sim only (e.g. bench_realtime.py's thread_priority)."""
    params = dict(LIVE_PARAMS, record=record, tick_period_s=tick_period_s, **(sim_params or {}))
    prb = CommandProbe() if probe else None
    with tempfile.TemporaryDirectory(prefix='bench_live_') as tmp:
        workdir = Path(tmp)
        proc, stats_path, log = _start_sim(params, workdir, sim_env)
        rss = []
        jitter = None
        try:
            _wait_started(proc, log)
            t0 = time.monotonic()
            cpu0 = cpu_s(proc.pid)
            rss.append((0.0, rss_mb(proc.pid)))
            jitter = start_jitter_reference(seconds) if jitter_reference else None
            if prb is not None:
                prb.start_sending()          # values sent before matching are not counted
                if not prb.wait_connected(30.0):
                    raise TimeoutError('probe: no connection to the sim within 30 s')
                prb.start_counting()
            end = t0 + seconds
            next_rss = t0 + rss_every_s
            while True:
                now = time.monotonic()
                if proc.poll() is not None:
                    raise RuntimeError(f'sim exited early ({proc.returncode}):\n{log.read_text()[-3000:]}')
                if now >= next_rss:
                    rss.append((now - t0, rss_mb(proc.pid)))
                    next_rss += rss_every_s
                    if progress:
                        progress(f'  live {now - t0:6.0f}/{seconds:.0f} s, sim RSS {rss[-1][1]:.1f} MB')
                if now >= end:
                    break
                time.sleep(min(0.2, max(0.0, min(end, next_rss) - now)))
            rss.append((time.monotonic() - t0, rss_mb(proc.pid)))
            cpu1, t1 = cpu_s(proc.pid), time.monotonic()
            sim_cpu_pct = 100.0 * (cpu1 - cpu0) / (t1 - t0) if cpu0 is not None and cpu1 is not None else None
            helpers = children(proc.pid)
            helper_rss = [rss_mb(pid) for pid in helpers]
            helper_cpu = [cpu_s(pid) for pid in helpers]       # since it started, with the first chunk
            if prb is not None:
                prb.stop_counting()
            figures = _stop_sim(proc, stats_path, log)
            bytes_recorded = _recording_size(workdir)
            machine_jitter = jitter_result(jitter) if jitter is not None else None
        finally:
            if proc.poll() is None:
                proc.kill()
                proc.wait()
            if jitter is not None and jitter.poll() is None:
                jitter.kill()
                jitter.wait()
            if prb is not None:
                prb.close()
    warm = next(((t, v) for t, v in rss if t >= warm_s), None) if seconds > warm_s else None
    out = {'parameters': params, 'wall_s': seconds, 'sim': figures, 'sim_cpu_pct': sim_cpu_pct,
           'helper_processes': len(helpers),
           'helper_rss_mb': sum(v for v in helper_rss if v is not None) if helpers else None,
           'helper_cpu_pct': (100.0 * sum(v for v in helper_cpu if v is not None) / (t1 - t0)) if helpers else None,
           'machine_jitter_1khz': machine_jitter,
           'recording_bytes': bytes_recorded,
           'recording_bytes_per_sim_s': bytes_recorded / figures['sim_time_s'] if figures['sim_time_s'] else None,
           'rss_mb': {'start': rss[0][1], 'end': rss[-1][1], 'growth': rss[-1][1] - rss[0][1],
                      'warm_at_s': warm[0] if warm else None, 'warm': warm[1] if warm else None,
                      'growth_after_warm': rss[-1][1] - warm[1] if warm else None,
                      'samples': [[round(t, 1), v] for t, v in rss]}}
    if prb is not None:
        out['command_latency'] = prb.result()
    return out


def throughput(seconds: float, pairs: int = 2, progress=None) -> dict:
    """Steps/s at real_time_factor 0 without and with recording, alternated; ratio = with / without."""
    runs = {'off': [], 'on': []}
    for i in range(pairs):
        for mode in ('off', 'on'):
            params = dict(LIVE_PARAMS, real_time_factor=0.0, record=mode == 'on')
            with tempfile.TemporaryDirectory(prefix='bench_tp_') as tmp:
                proc, stats_path, log = _start_sim(params, Path(tmp))
                try:
                    _wait_started(proc, log)
                    end = time.monotonic() + seconds
                    while time.monotonic() < end:
                        if proc.poll() is not None:
                            raise RuntimeError(f'sim exited early:\n{log.read_text()[-3000:]}')
                        time.sleep(0.1)
                    figures = _stop_sim(proc, stats_path, log)
                finally:
                    if proc.poll() is None:
                        proc.kill()
                        proc.wait()
            steps_per_s = figures['real_time_factor_achieved_overall'] / figures['time_step_s']
            runs[mode].append(steps_per_s)
            if progress:
                progress(f'  throughput {i + 1}/{pairs} recording {mode}: {steps_per_s:.0f} steps/s')
    ratios = [on / off for off, on in zip(runs['off'], runs['on'])]
    ratio = sum(ratios) / len(ratios)
    # overhead = how much lower the achievable real-time factor is with recording ("under 10 %
    # slower"); the extra wall time per step is given too (1 / ratio - 1)
    return {'seconds_per_run': seconds, 'steps_per_s_without': runs['off'], 'steps_per_s_with': runs['on'],
            'ratio_per_pair': ratios, 'ratio': ratio, 'recording_overhead_pct': 100.0 * (1.0 - ratio),
            'extra_time_per_step_pct': 100.0 * (1.0 / ratio - 1.0),
            'us_per_step_without': 1e6 * len(runs['off']) / sum(runs['off']),
            'us_per_step_with': 1e6 * len(runs['on']) / sum(runs['on'])}


def recording_cost_live(seconds: float, pairs: int = 2, progress=None) -> dict:
    """The live loop (1 kHz physics, real_time_factor 1, all fast topics) without and with recording,
    alternated: achieved real-time factor and tick lateness of each (recording costs the live
    loop little). No probe and no jitter reference, so the two runs differ only in `record`."""
    runs = {'off': [], 'on': []}
    for i in range(pairs):
        for mode in ('off', 'on'):
            r = live_run(seconds, probe=False, record=mode == 'on', jitter_reference=False, rss_every_s=seconds)
            sim = r['sim']
            runs[mode].append({'rtf': sim['real_time_factor_achieved_overall'],
                               'tick_p99_ms': sim['tick_lateness']['p99_ms'],
                               'step_p99_ms': sim['step_lateness']['p99_ms'],
                               'deadline_misses': sim['deadline_misses'],
                               'late_ticks': sim['late_ticks'], 'rebases': sim['schedule_rebases']})
            if progress:
                progress(f'  live recording {mode} {i + 1}/{pairs}: rtf {runs[mode][-1]["rtf"]:.4f}, '
                         f'tick p99 {runs[mode][-1]["tick_p99_ms"]:.2f} ms')
    mean = lambda mode, key: sum(x[key] for x in runs[mode]) / len(runs[mode])  # noqa: E731
    rtf_off, rtf_on = mean('off', 'rtf'), mean('on', 'rtf')
    return {'seconds_per_run': seconds, 'runs': runs, 'rtf_without': rtf_off, 'rtf_with': rtf_on,
            'rtf_cost_pct': 100.0 * (1.0 - rtf_on / rtf_off),
            'tick_p99_ms_without': mean('off', 'tick_p99_ms'), 'tick_p99_ms_with': mean('on', 'tick_p99_ms')}


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--seconds', type=float, default=20.0, help='live run length [wall s]')
    parser.add_argument('--tick-period', type=float, default=0.002)
    parser.add_argument('--no-record', action='store_true')
    parser.add_argument('--memory', action='store_true',
                        help="bench/run.py's memory stage: no command probe and no jitter reference beside the run; "
                             "adds the RSS slope after 2 min (rss_slope_mb_per_h)")
    parser.add_argument('--throughput', type=float, default=0.0, help='seconds per throughput run (0: skip)')
    parser.add_argument('--json', default='')
    args = parser.parse_args(argv)
    log = lambda text: print(text, file=sys.stderr, flush=True)  # noqa: E731
    result = {'live': live_run(args.seconds, args.tick_period, record=not args.no_record, progress=log,
                               probe=not args.memory, jitter_reference=not args.memory)}
    if args.memory:
        result['live']['rss_slope_mb_per_h'] = rss_slope_mb_per_h(result['live'])
    if args.throughput > 0:
        result['throughput'] = throughput(args.throughput, progress=log)
    text = json.dumps(result, indent=2)
    if args.json:
        Path(args.json).write_text(text + '\n')
    print(text)
    return 0


if __name__ == '__main__':
    sys.exit(main())
