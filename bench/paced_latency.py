# SPDX-FileCopyrightText: 2026 nt_event_control maintainers
# SPDX-License-Identifier: Apache-2.0

"""
Paced decision latency of the ROS loop, with and without the real-time options (not a test).

    python bench/bench_ros.py --paced [--duration 5] [--repeats 3] [--rate 2000]
                                      [--priorities 0 80] [--lock-memory]
                                      [--setups one composed three]
                                      [--params-file config/simplefoc.yaml]

The simulated plant in paced mode at ``real_time_factor`` 1 (``--rate`` samples per wall
second), the observer and the controller, as

* ``one``: one OS process (``sim_main.build_nodes`` on one executor, as the main job),
* ``composed``: two OS processes, the plant and the ``composed`` executable (observer +
  controller on one executor, ``nt_event_control.nodes.composed``), and
* ``three``: three OS processes (``python -m nt_event_control.nodes.<x>_node``, as the README and
  the launch file run them),

each with ``realtime_priority`` 0 (off) and every value of ``--priorities`` (SCHED_FIFO on every
thread of each process, nodes/realtime.py; with ``--lock-memory`` each priority also with
``lock_memory``), interleaved, ``--repeats`` runs each, every run in
fresh processes on a private DDS domain.  From the plant's summary line (nodes/latency.py): the
decision latency per sample -- from the wall instant the sample is due to the receipt of
``lockstep/decided`` at the plant -- p50 / p99 / max, the samples never decided and, of them, the
ones still in flight when the plant ended (``pending``: the plant ends at its last sample, it does
not wait for the last decisions), and the achieved sample rate.  Quoted: the median over the runs
of each figure, with the load average (1 min) at the start of each run: the machine is shared,
the figures are indicative.  Run it inside a private network namespace (``unshare -n``).  The
last line is one JSON object with every run.
"""

from __future__ import annotations

import argparse
import json
import os
import random
import re
import signal
import statistics
import subprocess
import sys
import tempfile
import time


ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
SIMPLEFOC_YAML = os.path.join(ROOT, 'config', 'simplefoc.yaml')
sys.path.insert(0, ROOT)
from nt_event_control.nodes.latency import FIGURES as LATENCY  # noqa: E402 (no ROS in it)


FIGURES = LATENCY + ('publish_late_ms_p50', 'publish_late_ms_p99')
START_TIMEOUT_S = 180.0


def ros_args(a, priority: int, lock: bool = False) -> list:
    args = ['--ros-args', '--params-file', a.params_file]
    args += ['-p', 'plant:time_mode:=paced', '-p', 'plant:real_time_factor:=1.0']
    args += ['-p', f'sample_rate_hz:={float(a.rate)!r}', '-p', f'duration_s:={a.duration!r}']
    args += ['-p', f'realtime_priority:={priority}']
    if lock:
        args += ['-p', 'lock_memory:=true']
    return args


def env(domain: int) -> dict:
    out = dict(os.environ, PYTHONUNBUFFERED='1', ROS_DOMAIN_ID=str(domain))
    out.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    out['PYTHONPATH'] = ROOT + os.pathsep + out.get('PYTHONPATH', '')
    return out


def parse_summary(text: str, who: str) -> dict:
    """Return the key=value pairs of a node's summary line (numbers as numbers)."""
    m = re.search(rf'{who} summary: (.*)', text)
    if not m:
        raise RuntimeError(f'no {who} summary line:\n' + text[-3000:])
    out = {}
    for kv in m.group(1).split(', '):
        key, _, value = kv.partition('=')
        try:
            out[key] = json.loads(value)
        except ValueError:
            out[key] = value
    return out


def realtime_lines(text: str) -> dict:
    """Return the real-time options' warnings and how many processes applied them."""
    names = ("'realtime_priority'", "'lock_memory'", "'cpu_affinity'")
    lines = text.splitlines()
    return {
        'warnings': [ln for ln in lines if 'WARN' in ln and any(n in ln for n in names)],
        'applied': sum('real-time options:' in ln for ln in lines),
    }


# ---- one process: this file run as the child --------------------------------------------------
def child(argv) -> int:
    """Run the three nodes in this process (paced) and print the plant's summary as JSON."""
    from nt_event_control.nodes.realtime import apply_to_nodes
    from nt_event_control.nodes.sim_main import build_nodes
    from nt_event_control.nodes.sim_main import run_lockstep
    import rclpy

    rclpy.init(args=['paced_latency'] + argv)
    try:
        plant, observer, controller, counter_node, counter = build_nodes()
        nodes = [plant, observer, controller, counter_node]
        apply_to_nodes(nodes)  # what the runner does for an executable
        t0 = time.monotonic()
        run_lockstep(plant, nodes, timeout_s=600.0)  # until the plant's last sample, no settling
        wall = time.monotonic() - t0
        s = plant.summary()
        s['wall_s'] = wall
        print('CHILD ' + json.dumps(s), flush=True)
        for n in nodes:
            n.destroy_node()
    finally:
        rclpy.try_shutdown()
    return 0


def run_one(a, priority: int, lock: bool, tmp: str) -> dict:
    domain = random.randint(100, 200)
    proc = subprocess.run(
        [sys.executable, os.path.abspath(__file__), '--child'] + ros_args(a, priority, lock),
        capture_output=True,
        text=True,
        env=env(domain),
        timeout=600,
    )
    line = [ln for ln in proc.stdout.splitlines() if ln.startswith('CHILD ')]
    if proc.returncode != 0 or not line:
        raise RuntimeError('one-process run failed:\n' + (proc.stdout + proc.stderr)[-3000:])
    s = json.loads(line[-1].split(' ', 1)[1])
    return dict(s, **realtime_lines(proc.stderr))


def run_processes(a, priority: int, lock: bool, tmp: str, modules: dict) -> dict:
    """Run ``modules`` ({name: module}) as processes, the plant last; its summary."""
    domain = random.randint(100, 200)
    logs = {n: os.path.join(tmp, f'{n}_{domain}.log') for n in modules}
    procs = {}
    try:
        for name, module in modules.items():
            with open(logs[name], 'w') as log:
                procs[name] = subprocess.Popen(
                    [sys.executable, '-m', f'nt_event_control.nodes.{module}']
                    + ros_args(a, priority, lock),
                    stdout=log,
                    stderr=subprocess.STDOUT,
                    env=env(domain),
                )
        t0 = time.monotonic()
        procs['plant'].wait(START_TIMEOUT_S + 2 * a.duration)
        wall = time.monotonic() - t0
        for name in reversed([n for n in modules if n != 'plant']):
            procs[name].send_signal(signal.SIGINT)
            procs[name].wait(30)
    finally:
        for p in procs.values():
            if p.poll() is None:
                p.kill()
    s = parse_summary(open(logs['plant']).read(), 'plant')
    s['wall_s'] = wall  # includes the start-up of the processes
    return dict(s, **realtime_lines(''.join(open(logs[n]).read() for n in modules)))


def run_three(a, priority: int, lock: bool, tmp: str) -> dict:
    modules = {'observer': 'observer_node', 'controller': 'controller_node'}
    return run_processes(a, priority, lock, tmp, dict(modules, plant='plant_node'))


def run_composed(a, priority: int, lock: bool, tmp: str) -> dict:
    """Run the plant and the ``composed`` executable (observer + controller): two processes."""
    return run_processes(a, priority, lock, tmp, {'composed': 'composed', 'plant': 'plant_node'})


SETUPS = {'one': run_one, 'composed': run_composed, 'three': run_three}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    ap.add_argument('--duration', type=float, default=5.0, help='simulated = wall seconds per run')
    ap.add_argument('--repeats', type=int, default=3, help='runs per configuration (medians)')
    ap.add_argument('--rate', type=float, default=2000.0, help='sample rate [Hz] (= per wall s)')
    ap.add_argument(
        '--priorities', type=int, nargs='+', default=[0, 80], help='realtime_priority values'
    )
    ap.add_argument(
        '--lock-memory',
        action='store_true',
        help='also run every priority > 0 with lock_memory (a configuration of its own)',
    )
    ap.add_argument(
        '--setups', nargs='+', default=['one', 'composed', 'three'], choices=sorted(SETUPS)
    )
    ap.add_argument('--params-file', default=SIMPLEFOC_YAML)
    a = ap.parse_args(argv)
    if not (a.duration > 0 and a.repeats >= 1 and a.rate > 0):
        print('error: --duration, --rate must be > 0 and --repeats >= 1', file=sys.stderr)
        return 2
    configs = [(p, False) for p in a.priorities]
    configs += [(p, True) for p in a.priorities if p and a.lock_memory]
    runs = {(s, p, lock): [] for s in a.setups for p, lock in configs}
    with tempfile.TemporaryDirectory() as tmp:
        for i in range(a.repeats):
            for (setup, prio, lock), rs in runs.items():
                load = os.getloadavg()[0]
                r = SETUPS[setup](a, prio, lock, tmp)
                r['load_1min'] = load
                rs.append(r)
                print(
                    f'run {i + 1}/{a.repeats} {setup} process(es), realtime_priority {prio}'
                    + (' lock_memory' if lock else '')
                    + ': '
                    + ', '.join(f'{k} {r.get(k)}' for k in FIGURES)
                    + f", load {load:.2f}, real-time options applied in {r['applied']} process(es)"
                    + (f"; {r['warnings'][0]}" if r['warnings'] else ''),
                    file=sys.stderr,
                    flush=True,
                )
    print(
        f'paced {a.rate:g} Hz at real-time factor 1, {a.duration:g} s per run '
        f'({int(a.rate * a.duration) + 1} samples), {a.repeats} runs each, interleaved; '
        f'{os.cpu_count()} cores; scenario {os.path.relpath(a.params_file, ROOT)}'
    )
    print(
        '| setup | realtime_priority | p50 [ms] | p99 [ms] | max [ms] | undecided '
        '| of them: in flight at the end, before the first decision '
        '| plant publish late p50 / p99 [ms] | load avg (runs) |'
    )
    print('|---|---|---|---|---|---|---|---|---|')
    for (setup, prio, lock), rs in runs.items():
        med = {k: statistics.median(r[k] for r in rs) for k in FIGURES}
        loads = ', '.join(f"{r['load_1min']:.1f}" for r in rs)
        print(
            f"| {setup} | {prio or 'off'}{' + lock_memory' if lock else ''} "
            f"| {med['decision_latency_ms_p50']:.3f} "
            f"| {med['decision_latency_ms_p99']:.3f} | {med['decision_latency_ms_max']:.3f} "
            f"| {med['undecided_samples']:g} "
            f"| {med['undecided_pending']:g}, {med['undecided_at_start']:g} "
            f"| {med['publish_late_ms_p50']:.3f} / {med['publish_late_ms_p99']:.3f} | {loads} |"
        )
    print(
        json.dumps(
            {
                'bench': 'paced_latency',
                'rate_hz': a.rate,
                'duration_s': a.duration,
                'runs': [
                    {
                        'setup': s,
                        'realtime_priority': p,
                        'lock_memory': lock,
                        **{k: r.get(k) for k in FIGURES},
                        'samples': r.get('samples'),
                        'load_1min': r['load_1min'],
                    }
                    for (s, p, lock), rs in runs.items()
                    for r in rs
                ],
            }
        )
    )
    return 0


if __name__ == '__main__':
    if sys.argv[1:2] == ['--child']:
        raise SystemExit(child(sys.argv[2:]))
    raise SystemExit(main())
