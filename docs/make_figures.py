# SPDX-FileCopyrightText: 2026 nt_event_control maintainers
# SPDX-License-Identifier: Apache-2.0

"""
Regenerate every figure and results table of the README (offline core only, no ROS).

    python docs/make_figures.py            # ~1 min on 2 cores

Writes docs/figures/*.png, docs/results.json and docs/results.md.
"""

from __future__ import annotations

import json
from multiprocessing import Pool
import os
import sys


HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.dirname(HERE)
sys.path.insert(0, ROOT)

from nt_event_control.core.metrics import summarize  # noqa: E402
from nt_event_control.core.params import read_params_file  # noqa: E402
from nt_event_control.core.params import resolve  # noqa: E402
from nt_event_control.core.simulator import simulate  # noqa: E402


SWEEP_M = (0.0, 0.2, 0.4, 0.8)
RUNS = (
    [('pmsm', f'm = {m:g} V', 'pmsm.yaml', {'m': m}) for m in SWEEP_M]
    + [('pmsm_literal', f'm = {m:g} V', 'pmsm_paper_literal.yaml', {'m': m}) for m in SWEEP_M]
    + [
        ('robot_arm', 'proposed', 'robot_arm.yaml', {}),
        ('robot_arm', 'baseline [17]', 'robot_arm.yaml', {'controller_type': 'baseline'}),
        ('robot_arm', 'periodic (m = 0)', 'robot_arm.yaml', {'m': 0.0, 'm_bar': 0.0}),
    ]
)


def _run(job):
    group, label, cfg, ov = job
    p = resolve(read_params_file(os.path.join(ROOT, 'config', cfg)), ov)
    tr = simulate(p)
    return (
        group,
        label,
        tr,
        summarize(tr, p['metrics_transient_s'], p.get('metrics_recovery_band_rpm', 5.0)),
    )


def _fmt(v, nd=1):
    if v is None:
        return 'never'
    if isinstance(v, float):
        return f'{v:.{nd}f}'
    return str(v)


def main() -> int:
    from nt_event_control.plots import plot_pmsm_runs
    from nt_event_control.plots import plot_strict_feedback_runs

    with Pool(2) as pool:
        results = pool.map(_run, RUNS)
    groups: dict = {}
    for group, label, tr, m in results:
        groups.setdefault(group, {})[label] = (tr, m)
    fig_dir = os.path.join(HERE, 'figures')
    plot_pmsm_runs({k: v[0] for k, v in groups['pmsm'].items()}, fig_dir, 'pmsm')
    plot_pmsm_runs({k: v[0] for k, v in groups['pmsm_literal'].items()}, fig_dir, 'pmsm_literal')
    plot_strict_feedback_runs(
        {k: v[0] for k, v in groups['robot_arm'].items()}, fig_dir, 'robot_arm'
    )

    out = {g: {k: v[1] for k, v in runs.items()} for g, runs in groups.items()}
    with open(os.path.join(HERE, 'results.json'), 'w') as fh:
        json.dump(out, fh, indent=1)
    lines = []
    for g, title in [
        ('pmsm', 'PMSM, shipped settings (config/pmsm.yaml)'),
        (
            'pmsm_literal',
            "PMSM, the paper's printed P and epsilon (config/pmsm_paper_literal.yaml)",
        ),
    ]:
        lines += [
            f'**{title}** (12 s, 240,001 samples at 20 kHz)',
            '',
            '| m [V] | triggers | share of samples | speed dip [rpm] | load-response dip [rpm] '
            '| recovery [ms] | speed error RMS [rpm] | max abs i_q [A] |',
            '|---|---|---|---|---|---|---|---|',
        ]
        for label, m in out[g].items():
            rec = m['recovery_time_s']
            lines.append(
                f'| {label.split()[2]} | {m["triggers"]} '
                f'| {100 * m["triggers"] / m["samples"]:.2f} % '
                f'| {_fmt(m["speed_dip_rpm"])} | {_fmt(m["load_response_dip_rpm"])} '
                f'| {"never" if rec is None else f"{1e3 * rec:.1f}"} '
                f'| {_fmt(m["speed_error_rms_rpm"], 2)} '
                f'| {_fmt(m["max_abs_i_q_a"])} |'
            )
        lines.append('')
    lines += [
        '**Robot arm** (20 s at 1 kHz, 20,001 samples)',
        '',
        '| controller | triggers | min / mean inter-event [s] | IAE [rad s] '
        '| max error after 2 s [rad] | final error [rad] | control energy |',
        '|---|---|---|---|---|---|---|',
    ]
    for label, m in out['robot_arm'].items():
        lines.append(
            f'| {label} | {m["triggers"]} '
            f'| {m["min_inter_event_s"]:.3f} / {m["mean_inter_event_s"]:.4f} '
            f'| {m["iae"]:.3f} | {m["max_abs_error"]:.4f} | {m["final_abs_error"]:.4f} '
            f'| {m["control_energy"]:.1f} |'
        )
    with open(os.path.join(HERE, 'results.md'), 'w') as fh:
        fh.write('\n'.join(lines) + '\n')
    print('\n'.join(lines))
    return 0


if __name__ == '__main__':
    sys.exit(main())
