# SPDX-FileCopyrightText: 2026 nt_event_control maintainers
# SPDX-License-Identifier: Apache-2.0

"""
The running loop retains no Python object per sample.

test_memory_bounds.py checks the containers we know of; this one looks for any we do not.  The
plant, observer and controller run in lockstep in this process with the settings a deployed node
has (no ``record_samples``, the shipped params file, a diagnostics status a second), past a
warm-up; then tracemalloc counts what the Python heap holds more after ``MEASURED`` further
samples, after a full garbage collection.  One object kept per sample (a float in a list: 32
bytes) would be 1.9 MB here.  The first snapshot is taken only after ``TRACED`` traced samples:
tracemalloc sees only what was allocated after it started, so a pool of rclpy's that renews its
objects (at ``publish`` of /diagnostics and /clock, and in the executor) shows as growth until it
has been renewed once, although it does not grow (measured: 167 KiB over the first 100,000 traced
samples, 14 KiB over the next 100,000).  The verdict is a byte count of
what the loop did, whatever the machine's speed: the samples are counted, not timed.
"""

import gc
import os
import tracemalloc

from nt_event_control.nodes.runner import make_executor
from nt_event_control.nodes.sim_main import build_nodes
import rclpy
from ros_helpers import PMSM_YAML


WARMUP = 20_000  # samples (1 s simulated at 20 kHz) before tracing starts
TRACED = 60_000  # samples traced before the first snapshot: rclpy's pools renew (below)
MEASURED = 60_000  # samples between the two snapshots
# the Python heap may hold this much more after MEASURED samples: 2.2 bytes per sample, 15 times
# below one retained float per sample
ALLOWED_BYTES = 128 * 1024


def test_the_loop_keeps_no_python_object_per_sample():
    ctx = rclpy.Context()
    duration_s = (WARMUP + TRACED + MEASURED) / 20000.0 + 0.5
    args = ['--ros-args', '--params-file', PMSM_YAML]
    args += ['-p', f'plant:duration_s:={duration_s!r}']
    rclpy.init(args=['test'] + args, context=ctx)
    plant, observer, controller, counter_node, _ = build_nodes(context=ctx)
    counter_node.destroy_node()  # the main job's command counter keeps every command: not a node's
    ex = make_executor(context=ctx)
    for n in (plant, observer, controller):
        ex.add_node(n)

    def run_to(k):
        while plant.k < k and not plant.finished:
            ex.spin_once(timeout_sec=0.05)
        assert plant.k >= k, f'the loop stopped at sample {plant.k}'

    try:
        run_to(WARMUP)
        gc.collect()
        tracemalloc.start(8)
        try:
            run_to(WARMUP + TRACED)
            gc.collect()
            before = tracemalloc.take_snapshot()
            triggers_before = controller.trigger_count
            run_to(WARMUP + TRACED + MEASURED)
            gc.collect()
            after = tracemalloc.take_snapshot()
        finally:
            tracemalloc.stop()
        assert controller.trigger_count - triggers_before > 1000  # commands went out meanwhile
        stats = after.compare_to(before, 'traceback')
        grown = sum(s.size_diff for s in stats)
        top = '\n'.join(
            f'{s.size_diff:+d} B, {s.count_diff:+d} objects at '
            + ' <- '.join(
                f'{os.path.basename(f.filename)}:{f.lineno}' for f in reversed(s.traceback)
            )
            for s in stats[:5]
        )
        per_sample = grown / MEASURED
        print(
            f'\nPython heap after {MEASURED} more samples: {grown:+d} B ({per_sample:.3f} B each)'
        )
        print(top)
        assert grown < ALLOWED_BYTES, f'the heap grew by {grown} B over {MEASURED} samples:\n{top}'
    finally:
        ex.shutdown()
        for n in (plant, observer, controller):
            n.destroy_node()
        rclpy.try_shutdown(context=ctx)
        gc.collect()
