# SPDX-FileCopyrightText: 2026 nt_event_control maintainers
# SPDX-License-Identifier: Apache-2.0

"""
The speed reference changed three times through ``speed_reference`` while the loop runs.

    python bench/reference_topic.py [--rtf 0.02] [--out doc/figures/speed_reference_topic.png]

Runs plant, observer and controller in this process (one executor, ``config/pmsm.yaml``,
20 kHz, 1.2 s simulated, schedule 500 rpm, no load) twice in lockstep and once paced at
``--rtf``.  A separate node publishes three references while the loop runs: 1500 rpm at 0.3 s,
1000 rpm at 0.6 s, 2000 rpm at 0.9 s, then one NaN and one beyond the rated speed (rejected).
In lockstep each reference is stamped with the sample it applies from and published 10 ms of
simulated time before it (deterministic); paced, it is unstamped (zero stamp: the next decided
sample, what ``ros2 topic pub`` sends) and published when the plant passes that time.  A fourth
node counts ``u_q_command`` messages independently.  Prints one line per run and a JSON summary;
draws the speed and the reference of each run (the plant's record) into ``--out``.  Run it inside
a private network namespace (``unshare -n``).
"""

from __future__ import annotations

import argparse
import json
import math
import os
import random
import sys
import time


ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, ROOT)
os.environ.setdefault('ROS_DOMAIN_ID', str(random.randint(100, 200)))
os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')

from nt_event_control.core.reference import rad_s_to_rpm  # noqa: E402
from nt_event_control.core.reference import rpm_to_rad_s  # noqa: E402
from nt_event_control.nodes.contract import ns_to_stamp  # noqa: E402
from nt_event_control.nodes.controller_node import ControllerNode  # noqa: E402
from nt_event_control.nodes.history import RECORD_ALL_ARGS  # noqa: E402
from nt_event_control.nodes.observer_node import ObserverNode  # noqa: E402
from nt_event_control.nodes.plant_node import PlantNode  # noqa: E402
from nt_event_control.nodes.runner import make_executor  # noqa: E402
from nt_event_control.nodes.sim_main import CommandCounter  # noqa: E402
from nt_event_control.nodes.speed_reference import QOS_SPEED_REFERENCE  # noqa: E402
from nt_event_control.nodes.timeline import SampleGrid  # noqa: E402
import rclpy  # noqa: E402
from sensor_msgs.msg import JointState  # noqa: E402


FS = 20000.0
DURATION_S = 1.2
CHANGES = [(0.3, 1500.0), (0.6, 1000.0), (0.9, 2000.0)]  # (s, rpm)
BAD = [(1.0, math.nan), (1.05, 5000.0)]  # rejected: non-finite, beyond rated (4107 rpm)
LEAD_S = 0.01  # lockstep: published this long (simulated) before the sample it applies from


def run(mode: str, rtf: float) -> dict:
    grid = SampleGrid(FS)
    args = ['bench', '--ros-args', '--params-file', os.path.join(ROOT, 'config', 'pmsm.yaml')]
    args += ['-p', f'duration_s:={DURATION_S!r}', '-p', f'time_mode:={mode}']
    args += ['-p', 'controller:reference_times_s:=[0.0]']
    args += ['-p', 'controller:reference_speed_rpm:=[500.0]']
    args += ['-p', f'plant:real_time_factor:={rtf!r}', '-p', 'plant:lockstep_peers:=2']
    args += list(RECORD_ALL_ARGS)
    ctx = rclpy.Context()
    rclpy.init(args=args, context=ctx)
    try:
        plant = PlantNode(context=ctx)
        observer = ObserverNode(context=ctx)
        controller = ControllerNode(context=ctx)
        source = rclpy.create_node('reference_source', context=ctx)
        pub = source.create_publisher(JointState, '/speed_reference', QOS_SPEED_REFERENCE)
        counter_node = rclpy.create_node('command_counter', context=ctx)
        counter = CommandCounter(counter_node)
        in_force = {}  # the reference the controller decided each sample with [rad/s]
        original = controller.speed_ref.value

        def taken(k, scheduled):
            in_force[k] = original(k, scheduled)
            return in_force[k]

        controller.speed_ref.value = taken
        todo = []
        for t, rpm in CHANGES + BAD:
            msg = JointState()
            msg.velocity = [rpm_to_rad_s(rpm)]
            k_apply = int(round(t * FS))
            if mode == 'lockstep':
                ns_to_stamp(grid.ns(k_apply), msg.header.stamp)
                todo.append((k_apply - int(round(LEAD_S * FS)), msg))
            else:
                todo.append((k_apply, msg))  # zero stamp: the next decided sample
        ex = make_executor(context=ctx)
        nodes = (plant, observer, controller, source, counter_node)
        for n in nodes:
            ex.add_node(n)
        published_at = []
        try:
            while pub.get_subscription_count() < 1:
                ex.spin_once(timeout_sec=0.05)
            t0 = time.perf_counter()
            while not plant.finished:
                while todo and plant.k >= todo[0][0]:
                    published_at.append(plant.k)
                    pub.publish(todo.pop(0)[1])
                ex.spin_once(timeout_sec=0.5)
            wall = time.perf_counter() - t0
            end = time.monotonic() + 10.0
            while counter.count < controller.totals['commands'] and time.monotonic() < end:
                ex.spin_once(timeout_sec=0.05)
        finally:
            ex.shutdown()
        c = controller.counters()
        out = {
            'mode': mode,
            'samples': plant.k + 1,
            'wall_s': round(wall, 2),
            'published_at_samples': published_at,
            'triggers_total': c['triggers_total'],
            'commands_seen_by_counter': counter.count,
            'commands_received_by_plant': plant.commands_received,
            'references_accepted': c['references_accepted_total'],
            'references_applied': c['references_applied_total'],
            'references_rejected': c['reference_rejected_total'],
            'reference_rejected_by_cause': {
                k.replace('reference_rejected_', ''): v
                for k, v in c.items()
                if k.startswith('reference_rejected_') and k != 'reference_rejected_total'
            },
            'speed_rpm': [rad_s_to_rpm(w) for w in plant.record['speed']],
            'reference_rpm': [
                rad_s_to_rpm(in_force[k]) if k in in_force else math.nan
                for k in range(len(plant.record['speed']))
            ],
            'decisions': list(controller.decisions),
        }
        if mode == 'paced':
            s = plant.summary()
            out['lag_median_samples'] = s.get('controller_lag_samples_median')
            out['lag_max_samples'] = s.get('controller_lag_samples_max')
        # the reference in force per sample, as the controller decided it: from the applied
        # sample of each change (the first decided sample after publication, paced)
        for n in nodes:
            n.destroy_node()
        return out
    finally:
        rclpy.try_shutdown(context=ctx)


def applied_samples(r: dict) -> list:
    """Return, per change, the first sample decided with it (lockstep: its stamped sample)."""
    out = []
    for (_, rpm), at in zip(CHANGES, r['published_at_samples']):
        ref = r['reference_rpm']
        ks = (k for k in range(at, len(ref)) if abs(ref[k] - rpm) < 1e-6)
        out.append(next(ks, None))
    return out


def settled(r: dict) -> list:
    """Return, per change, the mean |speed - reference| [rpm] over 50 ms before the next."""
    out = []
    ends = [t for t, _ in CHANGES[1:]] + [DURATION_S]
    for (t, rpm), end in zip(CHANGES, ends):
        lo, hi = int(round((end - 0.05) * FS)), int(round(end * FS))
        seg = r['speed_rpm'][lo:hi]
        out.append(round(sum(abs(v - rpm) for v in seg) / len(seg), 2))
    return out


def figure(runs: list, path: str) -> None:
    import matplotlib

    matplotlib.use('Agg')
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(len(runs), 1, figsize=(8, 2.6 * len(runs)), sharex=True)
    for ax, r in zip(axes, runs):
        t = [k / FS for k in range(len(r['speed_rpm']))]
        ref = r['reference_rpm']  # NaN on samples the controller did not decide (paced lag)
        ax.plot(t, r['speed_rpm'], lw=0.6, label='speed (plant)')
        ax.plot(t, ref, 'k--', lw=1.0, label='reference decided with (speed_reference)')
        for tc, _ in BAD:
            ax.axvline(tc, color='r', lw=0.6, ls=':')
        title = (
            f"{r['mode']}: {r['triggers_total']} triggers = {r['commands_seen_by_counter']} "
            f"commands counted, {r['references_rejected']} references rejected (red)"
        )
        ax.set_title(title, fontsize=9)
        ax.set_ylabel('rpm')
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize=8, loc='upper left')
    axes[-1].set_xlabel('t [s]')
    fig.tight_layout()
    os.makedirs(os.path.dirname(path), exist_ok=True)
    fig.savefig(path, dpi=110)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    ap.add_argument('--rtf', type=float, default=0.02, help='real-time factor of the paced run')
    ap.add_argument(
        '--out', default=os.path.join(ROOT, 'doc', 'figures', 'speed_reference_topic.png')
    )
    args = ap.parse_args()
    runs = [run('lockstep', args.rtf), run('lockstep', args.rtf), run('paced', args.rtf)]
    for r in runs:
        r['applied'] = applied_samples(r)
        r['settled_error_rpm'] = settled(r)
    same = all(runs[0][key] == runs[1][key] for key in ('decisions', 'speed_rpm', 'reference_rpm'))
    summary = {'lockstep_runs_identical': same, 'runs': []}
    for r in runs:
        row = {k: v for k, v in r.items() if k not in ('speed_rpm', 'reference_rpm', 'decisions')}
        summary['runs'].append(row)
        print(
            f"{r['mode']}: {r['samples']} samples in {r['wall_s']} s, references published at "
            f"samples {r['published_at_samples'][:3]}, applied from samples "
            f"{r['applied']}, mean |error| over the last 50 ms of each {r['settled_error_rpm']} "
            f"rpm; triggers {r['triggers_total']} = counter {r['commands_seen_by_counter']} = "
            f"plant {r['commands_received_by_plant']}; references accepted "
            f"{r['references_accepted']}, applied {r['references_applied']}, rejected "
            f"{r['references_rejected']} {r['reference_rejected_by_cause']}"
            + (
                f", lag median/max {r['lag_median_samples']}/{r['lag_max_samples']} samples"
                if r['mode'] == 'paced'
                else ''
            ),
            flush=True,
        )
    print(f'lockstep runs identical (decisions and speeds): {same}')
    figure([runs[0], runs[2]], args.out)
    print(f'figure: {args.out}')
    print(json.dumps(summary))
    ok = same and all(
        r['triggers_total'] == r['commands_seen_by_counter'] == r['commands_received_by_plant']
        for r in runs
    )
    return 0 if ok else 1


if __name__ == '__main__':
    raise SystemExit(main())
