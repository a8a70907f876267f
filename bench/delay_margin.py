# SPDX-FileCopyrightText: 2026 nt_event_control maintainers
# SPDX-License-Identifier: Apache-2.0

"""
How many samples of decision latency a configuration tolerates before the drive trips (not a test).

    python bench/delay_margin.py [--params-file config/pmsm.yaml] [--delays 0,1,2,4,6,8,12,17]
                                 [--set NAME=VALUE ...] [--duration 3.0]

A paced loop over ROS applies each command some samples after the measurement it was decided on
(transport, executor and callback time, a backlog).  This runs the offline closed loop (the
core's own objects, stepped once per sample as the nodes step them) with the controller's output
passed through a FIFO of ``d`` samples before the plant applies it, for each ``d`` in
``--delays``, and prints the peak |i_q| after the first second, whether and when the drive's
over-current trip latched, and the saturated samples.  The default scenario is the paced soak's
(``bench/soak_paced.py``): 500 rpm, the 0.5 N m load on at t = 2 s.  The last line is JSON.
"""

from __future__ import annotations

import argparse
import collections
import json
import os
import sys


ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, ROOT)

from nt_event_control.core.params import parse_set  # noqa: E402
from nt_event_control.core.params import read_params_file  # noqa: E402
from nt_event_control.core.params import resolve  # noqa: E402
from nt_event_control.core.simulator import build_loop  # noqa: E402
from nt_event_control.core.simulator import simulate  # noqa: E402


class DelayedPlant:
    """The loop's plant, with every command applied ``delay`` samples after it was decided."""

    def __init__(self, plant, delay: int):
        self._plant = plant
        self._fifo = collections.deque([0.0] * delay)

    def advance(self, u_q: float, t: float):
        """Queue ``u_q`` and advance the plant with the command decided ``delay`` samples ago."""
        self._fifo.append(u_q)
        return self._plant.advance(self._fifo.popleft(), t)

    def __getattr__(self, name):
        return getattr(self._plant, name)


def run(params: dict, delay: int) -> dict:
    """One offline run with ``delay`` samples of actuation latency; the figures of the table."""
    loop = build_loop(params)
    trip_a = loop.plant.trip_current
    loop.plant = DelayedPlant(loop.plant, delay)
    trace = simulate(params, loop=loop, stepwise=True)
    fs = params['sample_rate_hz']
    after = trace.t >= 1.0
    i_q = abs(trace.signals['i_q_a'][after])
    tripped = bool(trace.meta['drive_tripped'])
    return {
        'delay_samples': delay,
        'delay_us': round(delay * 1e6 / fs, 1),
        'max_abs_i_q_a': round(float(i_q.max()), 2),
        'tripped': tripped,
        'saturated_samples': int(trace.saturated.sum()),
        'trip_current_a': round(trip_a, 2),
    }


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split('\n\n')[1])
    ap.add_argument('--params-file', default=os.path.join(ROOT, 'config', 'pmsm.yaml'))
    ap.add_argument('--delays', default='0,1,2,4,6,8,12,17', help='samples, comma-separated')
    ap.add_argument('--duration', type=float, default=3.0, help='simulated time [s]')
    ap.add_argument('--set', action='append', default=[], help='override NAME=VALUE')
    args = ap.parse_args()
    try:
        delays = [int(d) for d in args.delays.split(',')]
    except ValueError:
        ap.error(f'--delays: comma-separated whole numbers of samples, got {args.delays!r}')
    if any(d < 0 for d in delays):
        ap.error(f'--delays: a delay is a number of samples >= 0, got {args.delays!r}')
    if args.duration <= 1.0:
        ap.error(f'--duration: must exceed the 1 s start-up window, got {args.duration!r} s')
    overrides = {'load_times_s': [0.0, 2.0], 'load_torque_nm': [0.0, 0.5]}
    overrides['reference_times_s'] = [0.0]
    overrides['reference_speed_rpm'] = [500.0]
    overrides['duration_s'] = args.duration
    overrides.update(dict(parse_set(s) for s in args.set))
    params = resolve(read_params_file(args.params_file), overrides)
    rows = []
    # str.format, not f-strings with quoted keys: flake8-quotes on Python 3.12 reads inside them
    header = ('delay', 'max |i_q| after 1 s', 'tripped', 'saturated')
    print('{:>16} {:>20} {:>8} {:>10}'.format(*header))
    for d in delays:
        row = run(params, d)
        rows.append(row)
        print(
            '{:3d} ({delay_us:6.0f} us) {max_abs_i_q_a:18.2f} A {tripped!s:>8} '
            '{saturated_samples:10d}'.format(d, **row),
            flush=True,
        )
    safe = [r['delay_samples'] for r in rows if not r['tripped']]
    tripping = [r['delay_samples'] for r in rows if r['tripped']]
    print(json.dumps({'rows': rows, 'largest_safe': max(safe, default=None),
                      'smallest_tripping': min(tripping, default=None)}))  # fmt: skip
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
