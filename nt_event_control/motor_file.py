# SPDX-FileCopyrightText: 2026 nt_event_control maintainers
# SPDX-License-Identifier: Apache-2.0

"""
Write the identification's outputs: ``motor.yaml`` and the one-page report.

``motor.yaml`` is a params file like ``config/simplefoc.yaml``; the report is ``report.md`` with
its figure ``report.png``.

Every file is written complete or not at all: to a temporary file beside it, flushed, then
renamed over the target (:func:`write_atomically`).  ``motor.yaml`` is read back and resolved
against the parameter schema (as every node resolves its file) before the rename.
"""

from __future__ import annotations

import json
import math
import os
import tempfile

import yaml

from .core.identification import UNITS


MOTOR_KEYS = (
    'pole_pairs',
    'stator_inductance_h',
    'stator_resistance_ohm',
    'viscous_damping_nms_per_rad',
    'rotor_inertia_kgm2',
    'flux_linkage_wb',
    'bus_voltage_v',
    'rated_current_a',
    'rated_speed_rpm',
)
IDENTIFIED = (
    'stator_inductance_h',
    'stator_resistance_ohm',
    'viscous_damping_nms_per_rad',
    'rotor_inertia_kgm2',
    'flux_linkage_wb',
)
OBSERVER_KEYS = (
    'observer_gains_1',
    'observer_bandwidth_1',
    'observer_gains_2',
    'observer_bandwidth_2',
)
CONTROLLER_KEYS = (
    'controller_type',
    'reference_times_s',
    'reference_speed_rpm',
    'high_gain_L',
    'gain_K',
    'epsilon',
    'm',
    'm_bar',
    'current_limit_a',
)
SPDX = 'SPDX'  # the file's tags, built so that license scanners do not take them for ours
PLANT_KEYS = (
    'initial_speed_rpm',
    'load_times_s',
    'load_torque_nm',
    'speed_noise_rpm',
    'current_noise_a',
    'noise_seed',
)


def write_atomically(path: str, write) -> None:
    """Write ``path`` through ``write(tmp_path)`` to a temporary file, then rename it over."""
    folder = os.path.dirname(os.path.abspath(path))
    os.makedirs(folder, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=folder, prefix='.' + os.path.basename(path) + '.')
    os.close(fd)
    try:
        write(tmp)
        with open(tmp, 'rb+') as fh:
            os.fsync(fh.fileno())
        os.chmod(tmp, 0o644)
        os.replace(tmp, path)
    finally:
        if os.path.exists(tmp):
            os.unlink(tmp)


def _value(v):
    if isinstance(v, float):
        return float(f'{v:.6g}')
    if isinstance(v, list):
        return [_value(x) for x in v]
    return v


def _flow(v) -> str:
    if isinstance(v, str) and not v.isprintable():
        return json.dumps(v)  # a YAML double-quoted scalar: "\n"
    text = yaml.safe_dump(_value(v), default_flow_style=True, width=10**6).strip()
    return text[:-3].strip() if text.endswith('\n...') else text


def _section(name: str, values: dict, comments: dict | None = None) -> list[str]:
    lines = [f'{name}:', '  ros__parameters:']
    comments = comments or {}
    for k, v in values.items():
        text = f'    {k}: {_flow(v)}'
        if k in comments:
            text = f'{text:<48} # {comments[k]}'
        lines.append(text)
    return lines


def motor_sections(
    fit, motor: dict, design, scenario: dict, template: dict, shared_extra: dict, plant_extra: dict
) -> dict:
    """
    Return the sections of ``motor.yaml`` as :func:`~.core.params.read_params_file` does.

    ``template``: the sections of the params file the identification started from (its bridge
    section and controller options are kept).
    """
    shared = {
        'model': 'pmsm',
        'sample_rate_hz': design.params['sample_rate_hz'],
        'duration_s': scenario['duration_s'],
    }
    shared.update({k: motor[k] for k in MOTOR_KEYS})
    shared.update(shared_extra)
    plant_src = {**template.get('plant', {}), **scenario, **plant_extra}
    controller = {k: design.params.get(k, scenario.get(k)) for k in CONTROLLER_KEYS}
    controller.update(
        {
            k: v
            for k, v in template.get('controller', {}).items()
            if k not in controller and k != 'lyapunov_P'
        }
    )
    out = {'/**': shared}
    if 'bridge' in template:
        out['bridge'] = dict(template['bridge'])
    out['plant'] = {k: plant_src[k] for k in PLANT_KEYS if k in plant_src}
    out['observer'] = {k: design.params[k] for k in OBSERVER_KEYS}
    out['controller'] = controller
    return out


def render_motor_yaml(sections: dict, fit, header: list[str]) -> str:
    """Return the text of ``motor.yaml``: the sections, intervals as comments, the header."""
    comments = {}
    for k in IDENTIFIED:
        v, hw = fit.values[k], fit.half_width[k]
        rel = 100.0 * abs(hw / v) if v else math.inf
        comments[k] = f'identified: +-{hw:.3g} {UNITS[k]} (95 %, +-{rel:.2g} %)'
        if k == 'stator_inductance_h' and hw == 0.0:
            comments[k] = 'given (data sheet), not identified'
    comments['flux_linkage_wb'] += f" k_t {fit.values['torque_constant_nm_per_a']:.5g} N m/A"
    for k in ('pole_pairs', 'bus_voltage_v', 'rated_current_a', 'rated_speed_rpm'):
        comments[k] = 'given'
    lines = [
        f'# {SPDX}-FileCopyrightText: 2026 nt_event_control maintainers',
        f'# {SPDX}-License-Identifier: Apache-2.0',
    ]
    lines += [f'# {h}' if h else '#' for h in header]
    ctrl_comments = {
        'm': 'V; chosen by the sweep (header)',
        'm_bar': 'V',
        'epsilon': 'the design rule',
        'current_limit_a': 'A; the rated current',
    }
    for name, body in sections.items():
        title = '/**' if name == '/**' else f'/**/{name}'
        c = comments if name == '/**' else ctrl_comments if name == 'controller' else None
        lines += _section(title, body, c) + ['']
    return '\n'.join(lines)


def write_motor_yaml(path: str, text: str) -> None:
    """Check ``text`` as every node would read it, then write it atomically."""
    from .core.params import read_params_file  # noqa: PLC0415
    from .core.params import resolve  # noqa: PLC0415
    from .simplefoc.config import bridge_parameters  # noqa: PLC0415

    def write(tmp):
        with open(tmp, 'w', encoding='utf-8') as fh:
            fh.write(text)
        sections = read_params_file(tmp)
        resolve(sections)  # raises ParameterError naming a bad value: nothing is renamed
        if 'bridge' in sections:
            bridge_parameters(sections)

    write_atomically(path, write)


def report_markdown(
    fit,
    truth: dict | None,
    design,
    choice,
    figures: dict,
    serial: dict,
    header: list[str],
    figure_name: str | None,
) -> str:
    """Return the one-page report: parameters and intervals, design, m, predicted load."""
    out = ['# Motor identification report', '']
    out += [h for h in header if h] + ['']
    if figure_name:
        out += [f'![measured and fitted responses]({figure_name})', '']
    cols = '| parameter | identified | 95 % interval | unit |' + (
        ' truth | error |' if truth else ''
    )
    out += ['## Identified motor', '', cols, '|---|---|---|---|' + ('---|---|' if truth else '')]
    for k in (
        'stator_resistance_ohm',
        'stator_inductance_h',
        'torque_constant_nm_per_a',
        'flux_linkage_wb',
        'rotor_inertia_kgm2',
        'viscous_damping_nms_per_rad',
        'coulomb_friction_nm',
    ):
        if k == 'coulomb_friction_nm' and not fit.coulomb_included:
            continue
        v, hw = fit.values[k], fit.half_width[k]
        rel = 100 * abs(hw / v) if v else math.inf
        row = f'| {k} | {v:.5g} | +-{hw:.3g} ({rel:.2g} %) | {UNITS[k]} |'
        if truth:
            t = truth.get(k)
            row += f' {t:.5g} | {100 * (v / t - 1):+.3g} % |' if t else ' | |'
        out.append(row)
    rms = fit.residual_rms
    out += [
        '',
        f"Residual RMS: speed {rms['speed_rad_s']:.3g} rad/s, current "
        f"{1e3 * rms['current_a']:.3g} mA; {fit.samples} residuals in {fit.segments} segments.",
    ]
    out += [f'- {n}' for n in fit.notes]
    p = design.params
    fs = p['sample_rate_hz']
    out += ['', '## Design (core/design.py)', '', '| parameter | value |', '|---|---|']
    for k in (
        'sample_rate_hz',
        'observer_gains_1',
        'observer_bandwidth_1',
        'observer_gains_2',
        'observer_bandwidth_2',
        'high_gain_L',
        'gain_K',
        'epsilon',
        'm',
        'm_bar',
        'current_limit_a',
    ):
        out.append(f'| {k} | {_flow(p[k])} |')
    out.append(f'| voltage limit (V_dc / sqrt 3) | {design.voltage_limit_v:.4g} V |')
    out += [
        '',
        f'P: {design.p_check}.',
        f'Sampled loop at {fs:g} Hz: spectral radius '
        f'{design.sampled_loop_radius:.4f} (< 1: stable).',
    ]
    out += [f'- {n}' for n in design.notes]
    out += [
        '',
        '## Threshold m (sweep on the identified model)',
        '',
        f'Budget: {choice.budget_bps:,.0f} bit/s host -> drive (peak over 100 ms). Spec: '
        f'{_spec_text(choice.spec)}.',
        '',
        '| m [V] | updates/s | host->drive bit/s (peak) | speed RMS [rpm] | load dip [rpm] '
        '| verdict |',
        '|---|---|---|---|---|---|',
    ]
    for r in sorted(choice.rows, key=lambda r: r['m']):
        verdict = (
            'chosen' if r['m'] == choice.m else '; '.join(choice.why_not.get(r['m'], ['meets']))
        )
        cells = [f"{r['m']:g}", f"{r['updates_per_s']:.4g}", f"{r['h2d_peak_bit_s_100ms']:,.0f}",
                 _num(r.get('speed_error_rms_rpm')), _num(r.get('load_response_dip_rpm')), verdict]
        out.append('| ' + ' | '.join(cells) + ' |')
    out += ['', '## Predicted with the chosen m', '', '| figure | value |', '|---|---|']
    for k, label in (
        ('updates_per_s', 'triggers per second'),
        ('speed_error_rms_rpm', 'speed-error RMS [rpm]'),
        ('load_response_dip_rpm', 'load-step dip [rpm]'),
        ('rise_time_s', 'speed-step rise time 10-90 % [s]'),
        ('overshoot_pct', 'overshoot [%]'),
        ('max_abs_i_q_a', 'peak current magnitude [A]'),
    ):
        out.append(f'| {label} | {_num(figures.get(k))} |')
    for k, v in serial.items():
        out.append(f'| {k} | {v} |')
    return '\n'.join(out) + '\n'


def _num(v) -> str:
    return '' if v is None else f'{v:.4g}'


def _spec_text(spec) -> str:
    parts = []
    for k, unit in (
        ('rms_rpm', 'rpm RMS'),
        ('dip_rpm', 'rpm dip'),
        ('rise_time_s', 's rise'),
        ('overshoot_pct', '% overshoot'),
    ):
        v = getattr(spec, k)
        if v is not None:
            parts.append(f'<= {v:.4g} {unit}')
    return ', '.join(parts) or 'none'


def draw_report_figure(path: str, record, fit, closed_loop=None) -> None:
    """Measured vs fitted speed and current (and the predicted closed loop), one PNG."""
    import matplotlib  # noqa: PLC0415

    matplotlib.use('Agg')
    import matplotlib.pyplot as plt  # noqa: PLC0415
    import numpy as np  # noqa: PLC0415

    t = np.arange(len(record)) / record.sample_rate_hz
    rows = 3 if closed_loop is not None else 2
    fig, ax = plt.subplots(rows, 1, figsize=(8.27, 2.6 * rows), constrained_layout=True)
    ax[0].plot(t, record.speed * 30 / np.pi, lw=0.6, label='measured')
    ax[0].plot(t, fit.fitted['speed'] * 30 / np.pi, lw=0.8, ls='--', label='fitted')
    ax[0].set_ylabel('speed [rpm]')
    ax[0].legend(loc='upper left')
    ax[1].plot(t, record.i_q, lw=0.5, label='measured')
    ax[1].plot(t, fit.fitted['i_q'], lw=0.8, ls='--', label='fitted')
    ax[1].set_ylabel('i_q [A]')
    ax[1].set_xlabel('t [s]')
    ax2 = ax[1].twinx()
    ax2.plot(t, record.u_q, lw=0.6, color='tab:gray')
    ax2.set_ylabel('u_q [V]', color='tab:gray')
    if closed_loop is not None:
        tt, speed, ref, label = closed_loop
        ax[2].plot(tt, ref, lw=0.8, color='k', label='reference')
        ax[2].plot(tt, speed, lw=0.7, label=label)
        ax[2].set_ylabel('speed [rpm]')
        ax[2].set_xlabel('t [s] (offline, identified model)')
        ax[2].legend(loc='lower right')
    fig.suptitle(
        'identification: measured vs fitted' + (', predicted loop' if closed_loop else '')
    )

    def write(tmp):
        fig.savefig(tmp, dpi=110, format='png')

    try:
        write_atomically(path, write)
    finally:
        plt.close(fig)
