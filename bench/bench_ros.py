# SPDX-FileCopyrightText: 2026 nt_event_control maintainers
# SPDX-License-Identifier: Apache-2.0

"""
Benchmark of the ROS lockstep loop against the bare message rate (prints figures; not a test).

    python bench/bench_ros.py [--duration 1.0] [--repeats 3] [--params-file config/pmsm.yaml]

1. Lockstep loop: plant, observer, controller and a command counter in one process on one
   executor (``sim_main.build_nodes`` + ``sim_main.run_lockstep``), PMSM scenario of
   ``--duration`` simulated seconds at 20 kHz.  Reported: wall time of the sample loop
   (first measurement to the plant's last sample; start-up wiring and the drain of
   ``run_lockstep`` are excluded), simulated seconds, real-time factor and samples/s.
2. Bare message rate: stand-in nodes that exchange exactly the per-sample messages of the
   real loop (JointState measurement to two subscribers, JointState estimates, the
   ``lockstep/decided`` handshake, ``/clock`` every ``clock_every_samples``, and
   ``u_q_command`` at the very samples where the real run triggered) with the same QoS,
   the same lockstep rule, the same executor and spin loop, and no computation.

Each is measured ``--repeats`` times (interleaved) and the medians are quoted, with the
issue's goals: real-time factor >= 0.3 and loop rate >= 0.5 x bare rate.

``--paced`` measures instead the paced loop's per-sample decision latency (p50 / p99 / max,
undecided samples) in one and three processes, with and without ``realtime_priority``: see
``bench/paced_latency.py``, which takes the arguments after ``--paced``.

``--observe`` measures instead what observing the loop costs: the real loop in three
settings, interleaved in the same run, each in a fresh context --

* ``off``: no ``~/controller_state`` (``state_every_samples: 0``) and no /diagnostics status
  during the run (``diagnostics_period_s: 60``);
* ``state``: the state topic every ``--state-every`` samples (default: the shipped 20), no status;
* ``state+diagnostics``: the shipped defaults (state every 20 samples, a status per node a
  second).

Reported per setting: median wall time, real-time factor and process CPU seconds (all threads)
per simulated second, and each one's cost against ``off`` (rate and CPU).  The state topic has no
subscriber here (a plot tool or a recorder adds the cost of delivering to it, see README).  Then,
less sensitive to the machine's load, the CPU time of the pieces themselves in a tight loop: one
state message (assembled and published), one status of each node, the per-sample test; and their
share of the ``off`` loop's CPU time per sample.
"""

from __future__ import annotations

import argparse
import os
import random
import statistics
import sys
import time


ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, ROOT)
# Stay off other DDS traffic on the machine (override by setting these).
os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
os.environ.setdefault('ROS_DOMAIN_ID', str(random.randint(100, 200)))

from nt_event_control.nodes.contract import create_command_publisher  # noqa: E402
from nt_event_control.nodes.contract import ns_to_stamp  # noqa: E402
from nt_event_control.nodes.contract import QOS_COMMAND  # noqa: E402
from nt_event_control.nodes.contract import QOS_DECIDED  # noqa: E402
from nt_event_control.nodes.contract import QOS_ESTIMATES  # noqa: E402
from nt_event_control.nodes.contract import QOS_MEASUREMENT  # noqa: E402
from nt_event_control.nodes.contract import sample_ns  # noqa: E402
from nt_event_control.nodes.contract import stamp_to_ns  # noqa: E402
from nt_event_control.nodes.contract import TOPIC_COMMAND  # noqa: E402
from nt_event_control.nodes.contract import TOPIC_DECIDED  # noqa: E402
from nt_event_control.nodes.contract import TOPIC_ESTIMATES  # noqa: E402
from nt_event_control.nodes.contract import TOPIC_MEASUREMENT  # noqa: E402
from nt_event_control.nodes.history import RECORD_ALL_ARGS  # noqa: E402
from nt_event_control.nodes.runner import make_executor  # noqa: E402
from nt_event_control.nodes.sim_main import build_nodes  # noqa: E402
from nt_event_control.nodes.sim_main import run_lockstep  # noqa: E402
import rclpy  # noqa: E402
from rclpy.node import Node  # noqa: E402
from rosgraph_msgs.msg import Clock  # noqa: E402
from sensor_msgs.msg import JointState  # noqa: E402
from std_msgs.msg import Float64MultiArray  # noqa: E402
from std_msgs.msg import MultiArrayDimension  # noqa: E402
from std_msgs.msg import UInt64MultiArray  # noqa: E402


RTF_GOAL = 0.3
RATIO_GOAL = 0.5
TIMEOUT_S = 900.0


# ---- shared -------------------------------------------------------------------------------
class SampleClock:
    """Wall time from the first measurement published to the plant's last sample."""

    def __init__(self):
        self.start = None
        self.end = None

    def mark_start(self) -> None:
        if self.start is None:
            self.start = time.perf_counter()

    def mark_end(self) -> None:
        if self.end is None:
            self.end = time.perf_counter()

    @property
    def wall(self) -> float:
        return self.end - self.start


def in_context(ros_args, body):
    """Run body(context) in a fresh rclpy Context initialised with ros_args."""
    context = rclpy.Context()
    rclpy.init(args=['bench_ros'] + ros_args, context=context)
    try:
        return body(context)
    finally:
        rclpy.try_shutdown(context=context)


def executor_name(context) -> str:
    """Return the class make_executor() picks (the one run_lockstep spins)."""
    executor = make_executor(context=context)
    executor.shutdown()
    return type(executor).__name__


# ---- 1. the real loop ---------------------------------------------------------------------
def instrument(plant, clock: SampleClock) -> None:
    """Time the plant's sample loop by wrapping two of its methods on the instance."""
    publish, advance = plant._publish_measurement, plant._advance

    def timed_publish():
        clock.mark_start()
        publish()

    def timed_advance():
        advance()
        if plant.finished:
            clock.mark_end()

    plant._publish_measurement = timed_publish
    plant._advance = timed_advance


def run_loop(params_file: str, duration: float, extra=()) -> dict:
    """One lockstep run of the three real nodes; figures and the message pattern it produced."""
    ros_args = ['--ros-args', '--params-file', params_file, '-p', f'duration_s:={duration!r}']
    ros_args += list(RECORD_ALL_ARGS) + list(extra)  # the main job's recording, as sim does

    def body(context):
        plant, observer, controller, counter_node, counter = build_nodes(context=context)
        nodes = [plant, observer, controller, counter_node]
        clock = SampleClock()
        instrument(plant, clock)
        cpu0 = time.process_time()
        try:
            run_lockstep(plant, nodes, timeout_s=TIMEOUT_S)
            cpu = time.process_time() - cpu0
        finally:
            for n in nodes:
                n.destroy_node()
        samples = plant.k + 1
        if not controller.trigger_count == plant.commands_received == counter.count:
            raise RuntimeError(
                f'message counts differ: triggers {controller.trigger_count}, plant received '
                f'{plant.commands_received}, counter saw {counter.count}'
            )
        return {
            'samples': samples,
            'wall': clock.wall,
            'sim_s': plant.k / plant.fs,
            'fs': plant.fs,
            'triggers': controller.trigger_count,
            'trigger_samples': {k for k, _ in controller.decisions},
            'n_estimates': len(observer.bank.labels()),
            'clock_every': plant.params['clock_every_samples'],
            'peers': plant.params['lockstep_peers'],
            'executor': executor_name(context),
            'cpu_s': cpu,
            'states': controller.state.published if controller.state is not None else 0,
            'statuses': sum(n.diagnostics.published for n in (plant, observer, controller)),
        }

    return in_context(ros_args, body)


# ---- 2. bare stand-ins --------------------------------------------------------------------
class BarePlant(Node):
    """The plant's messages and lockstep rule, no physics."""

    def __init__(self, pattern: dict, clock: SampleClock, **kw):
        super().__init__('bare_plant', **kw)
        self.fs, self.n_samples, self.every = (
            pattern['fs'],
            pattern['samples'],
            pattern['clock_every'],
        )
        self.peers, self.clock = pattern['peers'], clock
        self.pub_meas = self.create_publisher(JointState, TOPIC_MEASUREMENT, QOS_MEASUREMENT)
        self.pub_clock = self.create_publisher(Clock, '/clock', 10)
        self.create_subscription(Float64MultiArray, TOPIC_COMMAND, self._on_command, QOS_COMMAND)
        self.create_subscription(UInt64MultiArray, TOPIC_DECIDED, self._on_decided, QOS_DECIDED)
        self._msg = JointState()
        self._msg.name = ['motor', 'motor_u_q']
        self._clock_msg = Clock()
        self.k = 0
        self.commands_received = 0
        self.decided_k, self.decided_triggers = -1, 0
        self.finished = False
        self._timer = self.create_timer(0.01, self._try_start)

    def _try_start(self) -> None:
        if (
            self.pub_meas.get_subscription_count() >= self.peers
            and self.count_publishers(TOPIC_DECIDED) >= 1
            and self.count_subscribers(TOPIC_ESTIMATES) >= 1
        ):
            self._timer.cancel()
            self.clock.mark_start()
            self._publish()

    def _on_command(self, _msg) -> None:
        self.commands_received += 1
        self._try_advance()

    def _on_decided(self, msg) -> None:
        self.decided_k, self.decided_triggers = int(msg.data[0]), int(msg.data[1])
        self._try_advance()

    def _try_advance(self) -> None:
        while (
            not self.finished
            and self.decided_k == self.k
            and self.commands_received >= self.decided_triggers
        ):
            if self.k + 1 >= self.n_samples:
                self.finished = True
                self.clock.mark_end()
                return
            self.k += 1
            self._publish()

    def _publish(self) -> None:
        msg = self._msg
        ns = sample_ns(self.k, self.fs)
        ns_to_stamp(ns, msg.header.stamp)
        msg.position = [0.0, float('nan')]
        msg.velocity = [0.0, float('nan')]
        msg.effort = [0.0, 0.0]
        if self.k % self.every == 0:
            ns_to_stamp(ns, self._clock_msg.clock)
            self.pub_clock.publish(self._clock_msg)
        self.pub_meas.publish(msg)


class BareObserver(Node):
    """One estimates message per measurement, same stamp, same length."""

    def __init__(self, n_estimates: int, **kw):
        super().__init__('bare_observer', **kw)
        self.pub = self.create_publisher(JointState, TOPIC_ESTIMATES, QOS_ESTIMATES)
        self.create_subscription(
            JointState, TOPIC_MEASUREMENT, self._on_measurement, QOS_MEASUREMENT
        )
        self._out = JointState()
        self._out.name = [f'z_{i}' for i in range(n_estimates)]
        self._values = [0.0] * n_estimates

    def _on_measurement(self, msg) -> None:
        self._out.header.stamp = msg.header.stamp
        self._out.position = self._values
        self.pub.publish(self._out)


class BareController(Node):
    """Pairs measurement and estimates by stamp; commands at the real run's trigger samples."""

    def __init__(self, pattern: dict, **kw):
        super().__init__('bare_controller', **kw)
        self.fs, self.fire_at = pattern['fs'], pattern['trigger_samples']
        self.pub_cmd = create_command_publisher(self)
        self.pub_decided = self.create_publisher(UInt64MultiArray, TOPIC_DECIDED, QOS_DECIDED)
        self.create_subscription(
            JointState, TOPIC_MEASUREMENT, self._on_measurement, QOS_MEASUREMENT
        )
        self.create_subscription(JointState, TOPIC_ESTIMATES, self._on_estimates, QOS_ESTIMATES)
        self._cmd = Float64MultiArray()
        self._cmd.layout.dim = [MultiArrayDimension(label='u_q_volts', size=1, stride=1)]
        self._decided = UInt64MultiArray()
        self._pending = set()  # stamps that have one of the pair
        self.triggers = 0

    def _on_measurement(self, msg) -> None:
        self._pair(stamp_to_ns(msg.header.stamp))

    def _on_estimates(self, msg) -> None:
        self._pair(stamp_to_ns(msg.header.stamp))

    def _pair(self, ns: int) -> None:
        if ns not in self._pending:
            self._pending.add(ns)
            return
        self._pending.discard(ns)
        k = int(round(ns * self.fs / 1e9))
        if k in self.fire_at:
            self._cmd.data = [0.0]
            self.pub_cmd.publish(self._cmd)
            self.triggers += 1
        self._decided.data = [k, self.triggers]
        self.pub_decided.publish(self._decided)


def run_bare(pattern: dict) -> dict:
    """One lockstep run of the stand-ins with the real run's message pattern."""

    def body(context):
        clock = SampleClock()
        plant = BarePlant(pattern, clock, context=context)
        controller = BareController(pattern, context=context)
        counter_node = rclpy.create_node('bare_command_counter', context=context)
        counter_node.create_subscription(
            Float64MultiArray, TOPIC_COMMAND, lambda _m: None, QOS_COMMAND
        )
        nodes = [
            plant,
            BareObserver(pattern['n_estimates'], context=context),
            controller,
            counter_node,
        ]
        try:
            run_lockstep(plant, nodes, timeout_s=TIMEOUT_S)
        finally:
            for n in nodes:
                n.destroy_node()
        if controller.triggers != pattern['triggers'] or plant.k + 1 != pattern['samples']:
            raise RuntimeError(
                f'bare run diverged: {plant.k + 1} samples, {controller.triggers} commands'
            )
        return {'samples': plant.k + 1, 'wall': clock.wall}

    return in_context([], body)


# ---- 3. the loop as OS processes ----------------------------------------------------------
PROCESS_LAYOUTS = {
    # name: the processes besides the plant, each a module of the tree's nt_event_control.nodes
    'three': ('observer_node', 'controller_node'),
    'composed': ('composed',),  # observer + controller in one process
}


def process_cpu_s(pid: int) -> float:
    """Return the CPU seconds (user + system) a live process has used, from /proc."""
    try:
        with open(f'/proc/{pid}/stat') as fh:
            fields = fh.read().rsplit(')', 1)[1].split()
    except OSError:
        return 0.0
    return (int(fields[11]) + int(fields[12])) / os.sysconf('SC_CLK_TCK')


def run_processes(tree: str, layout: str, params_file: str, duration: float) -> dict:
    """
    One lockstep run of the loop as processes of the source tree ``tree``, plant last.

    The rate is read off ``/clock`` (every ``clock_every_samples``), which any version of the
    plant publishes: wall time and simulated time from the first /clock message to the last,
    received here (one more subscriber, of a message every 20 samples); the CPU time of the node
    processes over the same span from /proc (every 10th /clock message).  The counts come from
    the plant's and the controller's summary lines.
    """
    import re
    import signal
    import subprocess
    import tempfile

    env = dict(os.environ, PYTHONPATH=tree, PYTHONUNBUFFERED='1')
    env.pop('_ROS_WHEELS_BOOTSTRAP_COMPLETE', None)
    base = ['--ros-args', '--params-file', params_file, '-p', f'duration_s:={duration!r}']
    ticks = []  # (wall, simulated seconds)
    marks = []  # (simulated seconds, CPU seconds of the node processes) every 10th tick
    procs = {}

    def on_clock(m) -> None:
        ticks.append((time.perf_counter(), stamp_to_ns(m.clock) / 1e9))
        if len(ticks) % 10 == 1:
            marks.append((ticks[-1][1], sum(process_cpu_s(p.pid) for p in procs.values())))

    def body(context):
        node = rclpy.create_node('bench_clock', context=context)
        node.create_subscription(Clock, '/clock', on_clock, 10)
        executor = make_executor(context=context)
        executor.add_node(node)
        logs = {}
        try:
            with tempfile.TemporaryDirectory() as tmp:
                for name in PROCESS_LAYOUTS[layout] + ('plant_node',):
                    logs[name] = open(os.path.join(tmp, name + '.log'), 'w+')
                    procs[name] = subprocess.Popen(
                        [sys.executable, '-m', f'nt_event_control.nodes.{name}'] + base,
                        cwd=tree,
                        env=env,
                        stdout=logs[name],
                        stderr=subprocess.STDOUT,
                    )
                end = time.monotonic() + TIMEOUT_S
                while procs['plant_node'].poll() is None and time.monotonic() < end:
                    executor.spin_once(timeout_sec=0.1)
                for name in PROCESS_LAYOUTS[layout]:
                    procs[name].send_signal(signal.SIGINT)
                    procs[name].wait(timeout=30)
                text = {}
                for name, fh in logs.items():
                    fh.seek(0)
                    text[name] = fh.read()
                    fh.close()
        finally:
            for p in procs.values():
                if p.poll() is None:
                    p.kill()
            executor.shutdown()
            node.destroy_node()
        plant = dict(re.findall(r'(\w+)=([\w.]+)', text['plant_node'].split('plant summary:')[-1]))
        ctrl = re.search(
            r'controller summary: samples_total=(\d+), triggers=(\d+)', ''.join(text.values())
        )
        if ctrl is None or not plant.get('samples'):
            raise RuntimeError(f'{layout} run of {tree} failed:\n' + '\n'.join(text.values()))
        triggers = int(ctrl.group(2))
        if not int(plant['commands_received']) == int(plant['controller_triggers']) == triggers:
            raise RuntimeError(f'message counts differ: plant {plant}, controller {triggers}')
        (w0, s0), (w1, s1) = ticks[0], ticks[-1]
        (m0, c0), (m1, c1) = marks[0], marks[-1]
        fs = (int(plant['samples']) - 1) / duration
        return {
            'samples': int(plant['samples']),
            'triggers': triggers,
            'wall': w1 - w0,
            'sim_s': s1 - s0,
            'rtf': (s1 - s0) / (w1 - w0),
            'cpu_us_per_sample': 1e6 * (c1 - c0) / ((m1 - m0) * fs),
        }

    return in_context([], body)


def processes(args) -> int:
    """Measure the loop as processes: each tree x layout, interleaved; print the medians."""
    trees = args.tree or [ROOT]
    runs = {}
    for i in range(args.repeats):
        for tree in trees:
            for layout in args.layouts.split(','):
                if layout == 'composed' and not os.path.exists(
                    os.path.join(tree, 'nt_event_control', 'nodes', 'composed.py')
                ):
                    continue  # a tree from before the composed executable
                r = run_processes(tree, layout, args.params_file, args.duration)
                runs.setdefault((tree, layout), []).append(r)
                print(
                    f"run {i + 1}/{args.repeats} {tree} {layout}: {r['samples']} samples, "
                    f"{r['triggers']} triggers, wall {r['wall']:.3f} s, RTF {r['rtf']:.3f}, "
                    f"CPU {r['cpu_us_per_sample']:.0f} us/sample, "
                    f'load {os.getloadavg()[0]:.1f}',
                    file=sys.stderr,
                    flush=True,
                )
    print(
        f'{os.cpu_count()} cores, load average {os.getloadavg()[0]:.2f}; lockstep, '
        f'duration_s {args.duration:g}; {args.repeats} runs each, interleaved'
    )
    for (tree, layout), rs in runs.items():
        rtf = statistics.median(r['rtf'] for r in rs)
        fs = (rs[0]['samples'] - 1) / args.duration
        walls = runs_text(r['rtf'] for r in rs)
        cpu = statistics.median(r['cpu_us_per_sample'] for r in rs)
        print(
            f'{tree} {layout:9s}: real-time factor {rtf:.3f} (runs {walls}), '
            f"{rtf * fs:,.0f} samples/s, {rs[0]['triggers']} triggers, CPU of the node processes "
            f'{cpu:.0f} us per sample'
        )
    return 0


# ---- report -------------------------------------------------------------------------------
def runs_text(values, fmt='{:.3f}') -> str:
    return ', '.join(fmt.format(v) for v in values)


OBSERVE_SETTINGS = {
    'off': ['-p', 'controller:state_every_samples:=0', '-p', 'diagnostics_period_s:=60.0'],
    'state': ['-p', 'diagnostics_period_s:=60.0'],  # state_every_samples set in main
    'state+diagnostics': [],  # the shipped defaults
}


def observe(args) -> int:
    """Cost of ~/controller_state and /diagnostics: the three settings, interleaved."""
    runs = {name: [] for name in OBSERVE_SETTINGS}
    every = ['-p', f'controller:state_every_samples:={args.state_every}']
    for i in range(args.repeats):
        for name, extra in OBSERVE_SETTINGS.items():
            extra = extra + (every if name != 'off' else [])
            r = run_loop(args.params_file, args.duration, extra)
            runs[name].append(r)
            wall, cpu, states, statuses = r['wall'], r['cpu_s'], r['states'], r['statuses']
            print(
                f'run {i + 1}/{args.repeats} {name}: wall {wall:.3f} s, CPU {cpu:.3f} s, '
                f'{states} state messages, {statuses} statuses',
                file=sys.stderr,
                flush=True,
            )
    first = runs['off'][0]
    executor, samples, triggers = first['executor'], first['samples'], first['triggers']
    print(
        f'rclpy executor: {executor}, {os.cpu_count()} cores, load average '
        f'{os.getloadavg()[0]:.2f}; scenario {args.params_file}, duration_s {args.duration:g} '
        f'-> {samples} samples, {triggers} triggers; '
        f'state every {args.state_every} samples; {args.repeats} runs each, interleaved'
    )
    base = None
    for name, rs in runs.items():
        wall = statistics.median(r['wall'] for r in rs)
        cpu = statistics.median(r['cpu_s'] / r['sim_s'] for r in rs)
        rtf = first['sim_s'] / wall
        walls = runs_text(r['wall'] for r in rs)
        states, statuses = rs[0]['states'], rs[0]['statuses']
        line = (
            f'{name:18s}: wall median {wall:.3f} s (runs {walls}), '
            f'real-time factor {rtf:.3f}, CPU {cpu:.2f} s per simulated s, '
            f'{states} state messages, {statuses} statuses'
        )
        if base is None:
            base = (rtf, cpu)
        else:
            line += (
                f'; vs off: rate {100 * (rtf / base[0] - 1):+.1f} %, '
                f'CPU {100 * (cpu / base[1] - 1):+.1f} %'
            )
        print(line)
    pieces(args, statistics.median(r['cpu_s'] / r['samples'] for r in runs['off']))
    return 0


def pieces(args, loop_cpu_per_sample_s: float) -> None:
    """CPU time of one state message, one status per node and the per-sample test."""
    from nt_event_control.core.controller import Decision

    extra = ['-p', f'controller:state_every_samples:={args.state_every}']
    ros_args = ['--ros-args', '--params-file', args.params_file] + extra

    def body(context):
        plant, observer, controller, counter_node, _ = build_nodes(context=context)
        try:
            controller.first_k, controller.last_k = 0, 1000  # as after a run, for the status
            dec = Decision(True, 1.0, 1.1, False)
            state, n = controller.state, 20_000
            t0 = time.process_time()
            for i in range(n):
                k = i * state.every
                state.publish(k, k / controller.fs, 52.0, dec)
            publish_s = (time.process_time() - t0) / n
            statuses = {}
            for node in (plant, observer, controller):
                t0 = time.process_time()
                for _ in range(1000):
                    node.diagnostics.publish()
                statuses[node.diagnostics.name] = (time.process_time() - t0) / 1000
            every = state.every
            t0 = time.process_time()
            hits = 0
            for k in range(1_000_000):
                if state is not None and k % every == 0:
                    hits += 1
            test_s = (time.process_time() - t0) / 1_000_000
            return publish_s, statuses, test_s
        finally:
            for n in (plant, observer, controller, counter_node):
                n.destroy_node()

    publish_s, statuses, test_s = in_context(ros_args, body)
    per_sample = publish_s / args.state_every + test_s
    loop_us = 1e6 * loop_cpu_per_sample_s
    share = 100 * per_sample / loop_cpu_per_sample_s
    print(
        f'pieces (CPU): one state message {1e6 * publish_s:.1f} us (assembled and published, '
        f'no subscriber), the per-sample test {1e6 * test_s:.2f} us; every {args.state_every} '
        f'samples: {1e6 * per_sample:.2f} us per sample = {share:.2f} % of the off loop '
        f'({loop_us:.1f} us CPU per sample)'
    )
    total = sum(statuses.values())
    text = ', '.join(f'{name} {1e6 * t:.0f} us' for name, t in statuses.items())
    print(
        f'pieces (CPU): one status each: {text}; at 1 Hz {1e3 * total:.2f} ms per second of wall '
        f'time ({100 * total:.3f} % of one core)'
    )


def main(argv=None) -> int:
    argv = sys.argv[1:] if argv is None else list(argv)
    if argv[:1] == ['--paced']:  # bench/paced_latency.py, with its own arguments
        import paced_latency

        return paced_latency.main(argv[1:])
    ap = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    ap.add_argument(
        '--duration', type=float, default=1.0, help='simulated seconds per run (duration_s)'
    )
    ap.add_argument(
        '--repeats', type=int, default=3, help='runs of each measurement; medians are quoted'
    )
    ap.add_argument('--params-file', default=os.path.join(ROOT, 'config', 'pmsm.yaml'))
    ap.add_argument(
        '--observe',
        action='store_true',
        help='measure the cost of ~/controller_state and /diagnostics instead (on vs off)',
    )
    ap.add_argument(
        '--state-every', type=int, default=20, help='state_every_samples with --observe'
    )
    ap.add_argument(
        '--processes',
        action='store_true',
        help='measure the loop as OS processes instead (plant, observer, controller; and plant '
        '+ composed)',
    )
    ap.add_argument(
        '--layouts', default='three,composed', help='with --processes: three and/or composed'
    )
    ap.add_argument(
        '--tree',
        action='append',
        help='with --processes: a source tree to run (repeatable; default: this one), e.g. an '
        'export of another branch, to compare in the same run',
    )
    args = ap.parse_args(argv)
    if args.observe:
        return observe(args)
    if args.processes:
        return processes(args)

    loops, bares = [], []
    for i in range(args.repeats):
        loops.append(run_loop(args.params_file, args.duration))
        bares.append(run_bare(loops[-1]))
        print(
            f"run {i + 1}/{args.repeats}: loop {loops[-1]['wall']:.3f} s, "
            f"bare {bares[-1]['wall']:.3f} s",
            file=sys.stderr,
            flush=True,
        )

    first = loops[0]
    samples, sim_s = first['samples'], first['sim_s']
    wall = statistics.median(r['wall'] for r in loops)
    loop_rate = statistics.median(r['samples'] / r['wall'] for r in loops)
    bare_rate = statistics.median(r['samples'] / r['wall'] for r in bares)
    rtf = sim_s / wall
    ratio = loop_rate / bare_rate
    print(
        f"rclpy executor: {first['executor']}, ROS_DOMAIN_ID {os.environ['ROS_DOMAIN_ID']}, "
        f'{os.cpu_count()} cores'
    )
    print(
        f'scenario: {args.params_file}, duration_s {args.duration:g} -> {samples} samples '
        f"at {first['fs']:.0f} Hz, "
        f"{first['triggers']} triggers ({100 * first['triggers'] / samples:.1f} % of samples)"
    )
    print(
        f'(a) lockstep loop: wall median {wall:.3f} s '
        f"(runs {runs_text(r['wall'] for r in loops)}), "
        f'simulated {sim_s:.4f} s, real-time factor {rtf:.3f}, {loop_rate:,.0f} samples/s, '
        f'{1e6 / loop_rate:.1f} us/sample; CPU (all threads, wiring included) '
        f"{1e6 * statistics.median(r['cpu_s'] / r['samples'] for r in loops):.1f} us/sample"
    )
    print(
        f"(b) bare messages: wall median {statistics.median(r['wall'] for r in bares):.3f} s "
        f"(runs {runs_text(r['wall'] for r in bares)}), {bare_rate:,.0f} samples/s, "
        f'{1e6 / bare_rate:.1f} us/sample'
    )
    print(f'loop_rate / bare_rate = {ratio:.3f}')
    print(
        f"goal real-time factor >= {RTF_GOAL}: {'met' if rtf >= RTF_GOAL else 'NOT met'} "
        f'({rtf:.3f})'
    )
    print(
        f'goal loop rate >= {RATIO_GOAL} x bare rate: '
        f"{'met' if ratio >= RATIO_GOAL else 'NOT met'} ({ratio:.3f})"
    )
    return 0


if __name__ == '__main__':
    sys.exit(main())
