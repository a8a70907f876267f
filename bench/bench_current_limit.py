# SPDX-FileCopyrightText: 2026 nt_event_control maintainers
# SPDX-License-Identifier: Apache-2.0

"""
The controller's current limit at the paper's 0.5 N m load step (prints a table; not a test).

    python bench/bench_current_limit.py [--params-file config/simplefoc.yaml] [--figure PNG]

The offline closed loop of the params file (default: the 2 kHz hardware scenario) is run with
the paper's 0.5 N m load step at 10 s instead of the file's load, the drive's over-current trip
off (so that the unlimited peak is seen rather than a trip), for m = 0 (periodic), 0.2, 0.4
and 0.8 V and ``current_limit_a`` = 0 (off), 7 A (the rating) and 21 A (just above the 19.5 A
that 0.5 N m needs).  Per run it prints the triggers, the samples the limit moved the
candidate, the peak |i_q| in the speed step (8-10 s) and after the load step while the limit
can act (|n_p psi_f omega| <= V_dc/sqrt(3) - R_s I_max, the band within the voltage limit),
the peak |i_q| after the load step overall and the speed at the end.  ``--figure`` also draws
i_q and the speed around the load step for m = 0 and 0.2 with the limit off and at 21 A.
Bad arguments end the program with exit status 2 and one line naming the problem.
"""

from __future__ import annotations

import argparse
import math
import os
import sys

import numpy as np


ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, ROOT)

# I100: numpy is imported above the sys.path insert, and flake8-import-order checks this group
from nt_event_control.core.errors import ParameterError  # noqa: E402, I100
from nt_event_control.core.params import read_params_file  # noqa: E402
from nt_event_control.core.params import resolve  # noqa: E402
from nt_event_control.core.simulator import build_loop  # noqa: E402
from nt_event_control.core.simulator import simulate  # noqa: E402


MS = (0.0, 0.2, 0.4, 0.8)
LIMITS = (0.0, 7.0, 21.0)
LOAD_STEP_S = 10.0


def run(sections, m: float, limit: float):
    """Return the trace and the figures of one run."""
    p = resolve(
        sections,
        {
            'load_times_s': [0.0, LOAD_STEP_S],
            'load_torque_nm': [0.0, 0.5],
            'overcurrent_trip_multiple': math.inf,
            'm': m,
            'm_bar': 1.2 if m else 0.0,
            'current_limit_a': limit,
        },
    )
    loop = build_loop(p)
    tr = simulate(p, loop=loop)
    kt = p['pole_pairs'] * p['flux_linkage_wb']
    v_lim = p['bus_voltage_v'] / math.sqrt(3.0)
    t, i = tr.t, np.abs(tr.signals['i_q_a'])
    speed = tr.signals['speed_rpm']
    e = kt * speed * math.pi / 30.0
    after = t >= LOAD_STEP_S
    can_act = after & (np.abs(e) <= v_lim - p['stator_resistance_ohm'] * limit)
    step = (t >= 8.0) & (t < LOAD_STEP_S)
    return tr, {
        'm': m,
        'limit': limit,
        'triggers': tr.meta['trigger_count'],
        'limited': tr.meta['current_limited_samples'],
        'peak_step': float(i[step].max()),
        'peak_load': float(i[can_act].max()) if can_act.any() else math.nan,
        'peak_all': float(i[after].max()),
        'speed_end': float(speed[-1]),
    }


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[1])
    ap.add_argument('--params-file', default=os.path.join(ROOT, 'config', 'simplefoc.yaml'))
    ap.add_argument('--figure', default=None, metavar='PNG')
    args = ap.parse_args(argv)
    try:
        sections = read_params_file(args.params_file)
        rows, traces = [], {}
        for m in MS:
            for limit in LIMITS:
                tr, row = run(sections, m, limit)
                rows.append(row)
                traces[m, limit] = tr
    except ParameterError as err:
        print(f'error: {err}', file=sys.stderr)
        return 2
    print(
        '| m [V] | current_limit_a [A] | triggers | samples limited | peak \\|i_q\\| speed step '
        '[A] | peak \\|i_q\\| after the load step, limit can act [A] | peak after the step, '
        'all [A] | speed at 12 s [rpm] |'
    )
    print('|---|---|---|---|---|---|---|---|')
    for r in rows:
        lim = 'off' if r['limit'] == 0.0 else f"{r['limit']:g}"
        print(
            f"| {r['m']:g} | {lim} | {r['triggers']:,} | {r['limited']:,} | "
            f"{r['peak_step']:.2f} | {r['peak_load']:.2f} | {r['peak_all']:.2f} | "
            f"{r['speed_end']:.0f} |"
        )
    if args.figure:
        import matplotlib

        matplotlib.use('Agg')
        import matplotlib.pyplot as plt

        fig, (ax_i, ax_w) = plt.subplots(2, 1, sharex=True, figsize=(8, 6))
        for m in (0.0, 0.2):
            for limit, style in ((0.0, '-'), (21.0, '--')):
                tr = traces[m, limit]
                sel = (tr.t >= LOAD_STEP_S - 0.01) & (tr.t <= LOAD_STEP_S + 0.15)
                lab = f'm = {m:g} V, ' + ('no limit' if limit == 0.0 else f'limit {limit:g} A')
                ax_i.plot(tr.t[sel], tr.signals['i_q_a'][sel], style, label=lab)
                ax_w.plot(tr.t[sel], tr.signals['speed_rpm'][sel], style, label=lab)
        ax_i.axhline(21.0, color='k', lw=0.5)
        ax_i.axhline(31.5, color='r', lw=0.5)
        ax_i.text(LOAD_STEP_S + 0.1, 31.8, 'trip level 31.5 A', color='r')
        ax_i.set_ylabel('i_q [A]')
        ax_w.set_ylabel('speed [rpm]')
        ax_w.set_xlabel('t [s]')
        ax_i.legend(fontsize=8)
        ax_i.set_title('0.5 N m load step, 2 kHz hardware scenario')
        fig.tight_layout()
        fig.savefig(args.figure, dpi=100)
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
