# SPDX-FileCopyrightText: 2026 nt_event_control maintainers
# SPDX-License-Identifier: Apache-2.0

"""
Cost of recording on the lockstep loop (prints figures; not a test).

    python bench/bench_recording.py [--duration 2.0] [--repeats 3] [--params-file config/pmsm.yaml]

Runs the main job's loop (``sim_main.build_nodes`` + ``run_lockstep``, one process, one executor)
``--repeats`` times without and with the in-process recorder (``sim --record``), interleaved
(off, on, off, on, ...), each in a fresh rclpy context.  Reports per run the real-time factor
(simulated seconds / wall seconds from the first sample to the last) and the process's CPU
seconds per simulated second (all its threads, less sensitive to other load on the machine), then
the medians, the medians of the on/off ratios of neighbouring runs, the bag's size and its
messages per topic.
"""

from __future__ import annotations

import argparse
import os
import random
import shutil
import statistics
import sys
import tempfile
import time


ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, ROOT)
# Stay off other DDS traffic on the machine (override by setting these).
os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
os.environ.setdefault('ROS_DOMAIN_ID', str(random.randint(100, 200)))

from nt_event_control.nodes.history import RECORD_ALL_ARGS  # noqa: E402
from nt_event_control.nodes.recorder import RecorderNode  # noqa: E402
from nt_event_control.nodes.sim_main import build_nodes  # noqa: E402
from nt_event_control.nodes.sim_main import run_lockstep  # noqa: E402
import rclpy  # noqa: E402


TIMEOUT_S = 900.0


def one_run(params_file: str, duration: float, bag: str | None) -> dict:
    """Run the loop once; with ``bag``, record it there. Return RTF, triggers and the bag."""
    ctx = rclpy.Context()
    args = ['bench', '--ros-args', '--params-file', params_file, '-p', f'duration_s:={duration!r}']
    args += list(RECORD_ALL_ARGS)  # the main job's recording, as sim does
    rclpy.init(args=args, context=ctx)
    try:
        plant, observer, controller, counter_node, counter = build_nodes(context=ctx)
        nodes = [plant, observer, controller, counter_node]
        recorder = RecorderNode(path=bag, context=ctx) if bag else None
        if recorder:
            nodes.append(recorder)
        cpu0 = time.process_time()
        try:
            wall = run_lockstep(plant, nodes, timeout_s=TIMEOUT_S)
        finally:
            cpu = time.process_time() - cpu0
            recording = recorder.close() if recorder else None
        result = {
            'rtf': (plant.k / plant.fs) / wall,
            'cpu_per_s': cpu / (plant.k / plant.fs),
            'triggers': controller.trigger_count,
            'received': plant.commands_received,
            'recording': recording,
        }
        for n in nodes:
            n.destroy_node()
        return result
    finally:
        rclpy.shutdown(context=ctx)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    ap.add_argument('--duration', type=float, default=2.0, help='simulated seconds per run')
    ap.add_argument('--repeats', type=int, default=3, help='runs with and without recording')
    ap.add_argument('--params-file', default=os.path.join(ROOT, 'config', 'pmsm.yaml'))
    args = ap.parse_args(argv)
    tmp = tempfile.mkdtemp(prefix='bench_recording_')
    off, on, ratios, cpu_ratios, cpu_off, cpu_on = [], [], [], [], [], []
    try:
        for i in range(args.repeats):
            a = one_run(args.params_file, args.duration, None)
            b = one_run(args.params_file, args.duration, os.path.join(tmp, f'run{i}'))
            rec = b['recording']
            cmds = next(
                n for t, n in rec['messages_per_topic'].items() if t.endswith('u_q_command')
            )
            assert b['triggers'] == b['received'] == cmds, (b['triggers'], b['received'], cmds)
            off.append(a['rtf'])
            on.append(b['rtf'])
            ratios.append(b['rtf'] / a['rtf'])
            cpu_off.append(a['cpu_per_s'])
            cpu_on.append(b['cpu_per_s'])
            cpu_ratios.append(b['cpu_per_s'] / a['cpu_per_s'])
            print(
                f"run {i + 1}: RTF off {a['rtf']:.3f}, on {b['rtf']:.3f} (ratio "
                f"{ratios[-1]:.3f}); CPU s per simulated s off {a['cpu_per_s']:.2f}, on "
                f"{b['cpu_per_s']:.2f} (ratio {cpu_ratios[-1]:.3f}); bag {rec['size_mb']:.2f} MB, "
                f"{rec['messages']} messages, "
                f"commands in bag {cmds} == triggers {b['triggers']}",
                flush=True,
            )
        print(
            f'median RTF over {args.repeats} runs of {args.duration:g} s simulated: recording off '
            f'{statistics.median(off):.3f}, on {statistics.median(on):.3f}; median on/off ratio '
            f'{statistics.median(ratios):.3f} (cost {100 * (1 - statistics.median(ratios)):.1f} %)'
        )
        print(
            f'median CPU s per simulated s: off {statistics.median(cpu_off):.2f}, on '
            f'{statistics.median(cpu_on):.2f}; median on/off ratio '
            f'{statistics.median(cpu_ratios):.3f}'
        )
        print(
            f"bag: {rec['size_mb'] / args.duration:.2f} MB per simulated second (zstd chunks); "
            + ', '.join(f'{t} {n}' for t, n in rec['messages_per_topic'].items())
        )
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
