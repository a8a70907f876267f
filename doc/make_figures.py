# SPDX-FileCopyrightText: 2026 nt_event_control maintainers
# SPDX-License-Identifier: Apache-2.0

"""
Regenerate every figure and results table of the README (offline core only, no ROS).

    python doc/make_figures.py            # ~15 s on 2 cores (compiled kernels cached)

Writes doc/figures/*.png, doc/results.json and doc/results.md: the reproduction runs, and
the trade-off sweep of the PMSM scenario over m in [0, 1] V (0.05 V steps) and two m_bar,
with the recommendation for a 115,200-baud and a 921,600-baud SimpleFOC link.
"""

from __future__ import annotations

import json
from multiprocessing import Pool
import os
import shutil
import sys
import tempfile


HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.dirname(HERE)
sys.path.insert(0, ROOT)

from nt_event_control import sweep  # noqa: E402
from nt_event_control.core.metrics import summarize  # noqa: E402
from nt_event_control.core.params import read_params_file  # noqa: E402
from nt_event_control.core.params import resolve  # noqa: E402
from nt_event_control.core.simulator import simulate  # noqa: E402


SWEEP_M = (0.0, 0.2, 0.4, 0.8)
TRADEOFF_GRID = [('m', [round(0.05 * i, 2) for i in range(21)]), ('m_bar', [1.2, 2.0])]
LINKS_BPS = (115200, 921600)
_TAG = 'SPDX-'  # split, so that REUSE does not read these lines as this file's own header
SPDX = (
    f'<!-- {_TAG}FileCopyrightText: 2026 nt_event_control maintainers -->\n'
    f'<!-- {_TAG}License-Identifier: Apache-2.0 -->\n\n'
)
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
                f"| {label.split()[2]} | {m['triggers']} "
                f"| {100 * m['triggers'] / m['samples']:.2f} % "
                f"| {_fmt(m['speed_dip_rpm'])} | {_fmt(m['load_response_dip_rpm'])} "
                f"| {'never' if rec is None else f'{1e3 * rec:.1f}'} "
                f"| {_fmt(m['speed_error_rms_rpm'], 2)} "
                f"| {_fmt(m['max_abs_i_q_a'])} |"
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
            f"| {label} | {m['triggers']} "
            f"| {m['min_inter_event_s']:.3f} / {m['mean_inter_event_s']:.4f} "
            f"| {m['iae']:.3f} | {m['max_abs_error']:.4f} | {m['final_abs_error']:.4f} "
            f"| {m['control_energy']:.1f} |"
        )
    tradeoff = tradeoff_sweep(fig_dir)
    out['tradeoff'] = tradeoff
    with open(os.path.join(HERE, 'results.json'), 'w') as fh:
        json.dump(out, fh, indent=1)
    lines += [''] + tradeoff_lines(tradeoff)
    with open(os.path.join(HERE, 'results.md'), 'w') as fh:
        fh.write(SPDX + '\n'.join(lines) + '\n')
    print('\n'.join(lines))
    return 0


def tradeoff_sweep(fig_dir: str) -> dict:
    """Sweep the PMSM scenario over m in [0, 1] V and two m_bar: table, figure, advice."""
    sections = read_params_file(os.path.join(ROOT, 'config', 'pmsm.yaml'))
    configs = sweep.configurations(TRADEOFF_GRID, None)
    budgets = [('bps', float(b)) for b in LINKS_BPS]
    with tempfile.TemporaryDirectory() as tmp:
        _, summary = sweep.sweep(
            sections, {}, configs, tmp, os.cpu_count() or 1, None, budgets, None, False, True,
            log=lambda *a, **k: None,
        )  # fmt: skip
        shutil.copy(os.path.join(tmp, 'tradeoff.png'), os.path.join(fig_dir, 'pmsm_tradeoff.png'))
        with open(os.path.join(tmp, 'sweep.json')) as fh:
            doc = json.load(fh)
    keep = (
        'm', 'm_bar', 'triggers', 'updates_per_s', 'updates_per_s_peak_100ms', 'h2d_bit_s',
        'h2d_peak_bit_s_100ms', 'speed_error_rms_rpm', 'speed_dip_rpm', 'load_response_dip_rpm',
        'recovery_time_s', 'pareto_speed_error_rms_rpm', 'pareto_speed_dip_rpm',
    )  # fmt: skip
    # how much of a recommendation is the noise's luck: the same configuration, other seeds
    robust = []
    for rec in summary['recommendations']:
        c = rec['configuration']
        seeds = [{'noise_seed': s, **c} for s in range(1, 5)]
        with tempfile.TemporaryDirectory() as tmp:
            sweep.sweep(
                sections, {}, seeds, tmp, os.cpu_count() or 1, None, [], None, False, False,
                log=lambda *a, **k: None,
            )  # fmt: skip
            with open(os.path.join(tmp, 'sweep.json')) as fh:
                got = json.load(fh)['rows']
        robust.append(
            {
                'configuration': c,
                'seeds': [1, 2, 3, 4],
                'speed_error_rms_rpm': [r['speed_error_rms_rpm'] for r in got],
                'h2d_peak_bit_s_100ms': [r['h2d_peak_bit_s_100ms'] for r in got],
            }
        )
    return {
        'rows': [{k: r[k] for k in keep} for r in doc['rows']],
        'recommendations': summary['recommendations'],
        'objective': summary['objective'],
        'other_seeds': robust,
    }


def tradeoff_lines(t: dict) -> list[str]:
    lines = [
        '**Trade-off sweep, PMSM shipped settings** (m = 0 ... 1 V in 0.05 V steps, '
        'm_bar = 1.2 and 2.0 V; host->drive = SimpleFOC target lines, 8N1; peak = busiest 100 ms)',
        '',
        '| m [V] | m_bar [V] | updates/s (mean / peak) | host->drive [bit/s] (mean / peak) '
        '| speed error RMS [rpm] | speed dip [rpm] | Pareto (RMS / dip) |',
        '|---|---|---|---|---|---|---|',
    ]
    for r in t['rows']:
        lines.append(
            f"| {r['m']:g} | {r['m_bar']:g} | {r['updates_per_s']:,.0f} / "
            f"{r['updates_per_s_peak_100ms']:,.0f} | {r['h2d_bit_s']:,.0f} / "
            f"{r['h2d_peak_bit_s_100ms']:,.0f} | {r['speed_error_rms_rpm']:.2f} "
            f"| {_fmt(r['speed_dip_rpm'])} "
            f"| {'yes' if r['pareto_speed_error_rms_rpm'] else '-'} / "
            f"{'yes' if r['pareto_speed_dip_rpm'] else '-'} |"
        )
    lines += ['', '| SimpleFOC link | recommended (best speed error RMS, peak within the link) |',
              '|---|---|']  # fmt: skip
    for rec in t['recommendations']:
        c = rec['configuration']
        what = (
            f"m = {c['m']:g} V, m_bar = {c['m_bar']:g} V: speed error RMS "
            f"{rec[t['objective']]:.2f} rpm, peak {rec['h2d_peak_bit_s_100ms']:,.0f} bit/s"
            if rec['met']
            else f"none fits; closest m = {c['m']:g} V, m_bar = {c['m_bar']:g} V"
        )
        lines.append(f"| {rec['budget']:,.0f} baud | {what} |")
    lines += ['', '| recommended configuration, noise seeds 1-4 | speed error RMS [rpm] '
              '| peak host->drive [bit/s] |', '|---|---|---|']  # fmt: skip
    for rob in t['other_seeds']:
        c = rob['configuration']
        rms, peak = rob['speed_error_rms_rpm'], rob['h2d_peak_bit_s_100ms']
        lines.append(
            f"| m = {c['m']:g} V, m_bar = {c['m_bar']:g} V | {min(rms):.2f} ... {max(rms):.2f} "
            f'| {min(peak):,.0f} ... {max(peak):,.0f} |'
        )
    return lines


if __name__ == '__main__':
    sys.exit(main())
