# SPDX-FileCopyrightText: 2026 nt_event_control maintainers
# SPDX-License-Identifier: Apache-2.0

"""
Benchmark of the ROS-free core (prints figures; not a test).

    python bench/bench_core.py [--repeats 3] [--params-file config/pmsm.yaml]

1. Offline simulator throughput on the 12 s PMSM scenario at 20 kHz (240,001
   samples): wall time per run (median of --repeats), real-time factor.
2. Cost of one observer + controller sample (what the ROS nodes run per
   sample), in microseconds: median over blocks of 10,000 samples replayed
   from a recorded run.
"""

from __future__ import annotations

import argparse
import os
import platform
import statistics
import sys
import time


sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

from nt_event_control.core.build import observer_exo  # noqa: E402
from nt_event_control.core.params import read_params_file  # noqa: E402
from nt_event_control.core.params import resolve  # noqa: E402
from nt_event_control.core.simulator import build_loop  # noqa: E402
from nt_event_control.core.simulator import simulate  # noqa: E402


def main() -> int:
    ap = argparse.ArgumentParser()
    here = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    ap.add_argument('--params-file', default=os.path.join(here, 'config', 'pmsm.yaml'))
    ap.add_argument('--repeats', type=int, default=3)
    args = ap.parse_args()
    params = resolve(read_params_file(args.params_file))
    print(f'python {platform.python_version()} on {platform.machine()}, {os.cpu_count()} cores')
    print(
        f'scenario: {params["duration_s"]} s at {params["sample_rate_hz"]:.0f} Hz, '
        f'm = {params["m"]} V'
    )

    walls = []
    trace = None
    for _ in range(args.repeats):
        t0 = time.perf_counter()
        trace = simulate(params)
        walls.append(time.perf_counter() - t0)
    med = statistics.median(walls)
    n = trace.t.size
    print(
        f'offline simulator: {n} samples, wall median {med:.3f} s '
        f'(runs: {", ".join(f"{w:.3f}" for w in walls)}), '
        f'{params["duration_s"] / med:.1f}x real time, {1e6 * med / n:.2f} us/sample '
        '(plant + observer + controller + recording)'
    )

    # per-sample observer + controller cost, replaying the recorded measurements
    loop = build_loop(params)
    bank, ctrl, ref = loop.observer, loop.controller, loop.reference
    b = loop.model.input_gain
    obs_exo = observer_exo(params)
    pm_state = None
    if params['model'] == 'pmsm':
        from nt_event_control.core.build import pmsm_parameters

        pm_state = pmsm_parameters(params).state
    fs = params['sample_rate_hz']
    speed = trace.signals['speed_rpm'] * (3.141592653589793 / 30.0) if pm_state else None
    iq = trace.signals['i_q_a'] if pm_state else None
    u_app = trace.signals['u_q_applied_v'] if pm_state else trace.u
    block = 10000
    costs = []
    x0_prev = None
    for start in range(0, min(n, 200000) - block, block):
        t0 = time.perf_counter()
        for k in range(start, start + block):
            t = k / fs
            exo = ref.exo(t)
            if pm_state:
                s, i = float(speed[k]), float(iq[k])
                x = pm_state(s, i, exo[0])
                x0 = pm_state(s, i, 0.0)
            else:
                x = x0 = trace.x[k].tolist()
            if x0_prev is None:
                bank.reset(x0)
            else:
                bank.step(x0_prev, b * float(u_app[k - 1]), obs_exo)
            ctrl.step(t, x, ref.derivatives(t), bank.estimates, exo)
            x0_prev = x0
        costs.append((time.perf_counter() - t0) / block * 1e6)
    print(
        f'observer + controller per sample: median {statistics.median(costs):.2f} us '
        f'(min {min(costs):.2f}, max {max(costs):.2f}, {len(costs)} blocks of {block}); '
        f'budget at {fs:.0f} Hz: {1e6 / fs:.0f} us'
    )
    return 0


if __name__ == '__main__':
    sys.exit(main())
