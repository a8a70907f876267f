# SPDX-FileCopyrightText: 2026 nt_event_control maintainers
# SPDX-License-Identifier: Apache-2.0

"""
The stale-estimate policies against the over-current trip, offline (not a test).

    python bench/stale_policy.py [--params-file config/pmsm.yaml] [--lengths 50,200,1000]

The paper scenario (config/pmsm.yaml: 500 -> 1500 rpm at 8 s, 0.5 N m load from 10 s, sensor
noise), run sample by sample through the core objects as the nodes call them, with an
*estimate outage*: from sample k0 on, for N samples, no estimates reach the controller (the
observer keeps running; its estimates are lost in transport or late, as in a paced run whose
observer lags).  The controller node's rules are replayed exactly:

* the first ``estimate_timeout_samples`` (20) samples of an outage are not decided yet (the
  measurement waits for its estimates): the last command stays in force;
* from then on each sample is decided under ``estimate_loss_policy``:
  ``zero_feedforward`` (zero estimates), ``hold_last_estimates`` (the last estimates that
  arrived) or ``hold_command`` (no decision: the last command stays in force);
* when the outage ends the next sample is decided with fresh estimates again.

For each policy, outage start and length it prints the largest |i_q| (true current, A) from
the outage start to 0.3 s after its end, whether the drive tripped (|i_q| > 31.5 A, 4.5 x
rated) and the largest speed error in that window (rpm).  The last line is one JSON object.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys


ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, ROOT)

from nt_event_control.core.build import observer_exo  # noqa: E402
from nt_event_control.core.build import pmsm_parameters  # noqa: E402
from nt_event_control.core.params import read_params_file  # noqa: E402
from nt_event_control.core.params import resolve  # noqa: E402
from nt_event_control.core.simulator import build_loop  # noqa: E402


POLICIES = ('zero_feedforward', 'hold_last_estimates', 'hold_command')
TIMEOUT = 20  # estimate_timeout_samples (the default)
AFTER_S = 0.3  # window after the outage [s]


_CACHE: dict = {}


def run(params, policy: str, k0: int, n_out: int) -> dict:
    """One run up to 0.3 s after the outage; returns the figures of its window."""
    loop = build_loop(params, cache=_CACHE)
    plant, bank, ctrl, ref = loop.plant, loop.observer, loop.controller, loop.reference
    pm = pmsm_parameters(params)
    fs = params['sample_rate_hz']
    b = loop.model.input_gain
    oexo = observer_exo(params)
    end = min(int(round(params['duration_s'] * fs)) + 1, k0 + n_out + int(AFTER_S * fs))
    zero = (0.0,) * bank.size
    x0_prev, u_prev, u_held = None, 0.0, 0.0
    last_est = zero
    max_iq, max_err_rpm, decided_stale = 0.0, 0.0, 0
    rpm = 30.0 / math.pi
    for k in range(end):
        t = k / fs
        exo = ref.exo(t)
        speed_m, iq_m = plant.measure()
        x = pm.state(speed_m, iq_m, exo[0])
        x0 = pm.state(speed_m, iq_m, 0.0)
        if x0_prev is None:
            bank.reset(x0)
        else:
            bank.step(x0_prev, b * u_prev, oexo)
        est = bank.estimates
        out = k0 <= k < k0 + n_out
        if not out:
            u_held = ctrl.step(t, x, ref.derivatives(t), est, exo).u
            last_est = est
        elif k - (k0 - 1) > TIMEOUT and policy != 'hold_command':
            use = zero if policy == 'zero_feedforward' else last_est
            u_held = ctrl.step(t, x, ref.derivatives(t), use, exo).u
            decided_stale += 1
        if k >= k0:
            max_iq = max(max_iq, abs(plant.i_q))
            max_err_rpm = max(max_err_rpm, abs(exo[0] - plant.speed) * rpm)
        u_prev, _ = plant.advance(u_held, t)
        x0_prev = x0
    return {
        'max_abs_i_q_a': round(max_iq, 2),
        'tripped': plant.tripped,
        'max_speed_error_rpm': round(max_err_rpm, 1),
        'decided_stale': decided_stale,
    }


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split('\n\n')[1])
    ap.add_argument('--params-file', default=os.path.join(ROOT, 'config', 'pmsm.yaml'))
    ap.add_argument('--lengths', default='50,200,1000,4000', help='outage lengths [samples]')
    ap.add_argument(
        '--starts', default='8.0,10.0,10.002,11.0', help='outage start times [s] (load at 10 s)'
    )
    args = ap.parse_args()
    params = resolve(read_params_file(args.params_file))
    fs = params['sample_rate_hz']
    rows = []
    baseline = {}
    for t0 in [float(s) for s in args.starts.split(',')]:
        k0 = int(round(t0 * fs))
        baseline[t0] = run(params, 'hold_command', k0, 0)
        print(f'no outage, window from {t0} s: {baseline[t0]}', flush=True)
        for n in [int(s) for s in args.lengths.split(',')]:
            for pol in POLICIES:
                r = run(params, pol, k0, n)
                r.update({'policy': pol, 'start_s': t0, 'samples': n})
                rows.append(r)
                print(
                    f'{pol:20s} start {t0:7.3f} s  {n:5d} samples: max |i_q| '
                    f"{r['max_abs_i_q_a']:6.2f} A  tripped {str(r['tripped']):5s}  "
                    f"max speed error {r['max_speed_error_rpm']:7.1f} rpm",
                    flush=True,
                )
    print(json.dumps({'baseline': baseline, 'runs': rows}))
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
