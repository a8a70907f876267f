# SPDX-FileCopyrightText: 2026 nt_event_control maintainers
# SPDX-License-Identifier: Apache-2.0

r"""
Identify a motor through its SimpleFOC board, design the controller for it, choose m, write it.

    ros2 run nt_event_control identify --params-file config/simplefoc.yaml \
        [--port /dev/ttyACM0] [--baud-rate 921600] [--plant] \
        [--pole-pairs N] [--bus-voltage-v V] [--rated-current-a A] [--rated-speed-rpm RPM] \
        [--current-limit-a A] [--max-speed-rpm RPM] [--budget-bps BIT_S] [--inductance-h H] \
        [--spec-rms-rpm RPM] [--spec-dip-rpm RPM] [--spec-rise-s S] [--spec-overshoot-pct PCT] \
        [--board NAME] [--out motor.yaml] [--report-dir DIR]

(also ``python -m nt_event_control.identify``; no ROS is needed).  The params file gives what
cannot be measured -- pole pairs, bus voltage, rated current and speed, the sample rate -- and the
bridge section (port, baud rate, monitoring); its R_s, L_s, psi_f, J, B are not used, except
with ``--plant``: then the experiments run on the simulated plant with the file's motor data and
sensor noise, no serial link.

Steps: the experiments (:mod:`.simplefoc.identify`: pulses, steps, coast-down, within the current
limit -- default the rated current -- and the speed limit -- default the rated speed), the fit
(:mod:`.core.identification`), the design and its checks (:mod:`.core.design`), the choice of m
(:mod:`.threshold_choice`: the sweep on the identified model with the link budget, default half
the baud rate), then ``motor.yaml`` and the report (:mod:`.motor_file`).  Exit status: 0 written;
2 a bad parameter; 3 the experiment stopped (a limit, a fault, no current sense, a locked rotor,
a stop signal); 4 the fit is poor; 5 the design fails its checks or no m meets the spec.  No
file is written unless everything passed, and the motor is disabled whatever happens.
"""

from __future__ import annotations

import argparse
import datetime
import math
import os
import signal
import sys
import threading


IDENTIFY_SAMPLE_TIMEOUT_S = 0.5


class _Stopped(BaseException):
    """SIGINT or SIGTERM (a BaseException: no ``except Exception`` on the way swallows it)."""


class _StopRequest(threading.Event):
    """
    A stop signal's flag, its name, and whether the handler may raise at once.

    While a drive is open the handler only sets the flag: the drive checks it every few
    milliseconds and stops the motor itself (zero target, ``ME0``) before it raises; an exception
    raised between two bytecodes of the link's code could land inside a serial write or a held
    lock.  Before and after the experiments (reading the file, fitting, designing) no hardware is
    in use and the handler raises at once.
    """

    def __init__(self):
        super().__init__()
        self.name = None
        self.drive_open = False


def _parser():
    ap = argparse.ArgumentParser(prog='identify', description=__doc__.split('\n\n')[0])
    ap.add_argument('--params-file', required=True, help='e.g. config/simplefoc.yaml')
    ap.add_argument('--port', help="serial port (default: the bridge section's)")
    ap.add_argument('--baud-rate', type=int, help="bit/s (default: the bridge section's)")
    ap.add_argument(
        '--plant',
        action='store_true',
        help="run on the simulated plant (the file's motor and noise), no serial link",
    )
    for name, unit in (
        ('pole-pairs', ''),
        ('bus-voltage-v', 'V'),
        ('rated-current-a', 'A'),
        ('rated-speed-rpm', 'rpm'),
    ):
        ap.add_argument(f'--{name}', type=float, help=f"override the file ({unit or 'count'})")
    ap.add_argument('--current-limit-a', type=float, help='A; default the rated current')
    ap.add_argument('--max-speed-rpm', type=float, help='rpm; default the rated speed')
    ap.add_argument('--budget-bps', type=float, help='host->drive bit/s; default baud / 2')
    ap.add_argument('--spec-rms-rpm', type=float)
    ap.add_argument('--spec-dip-rpm', type=float)
    ap.add_argument('--spec-rise-s', type=float)
    ap.add_argument('--spec-overshoot-pct', type=float)
    ap.add_argument(
        '--inductance-h',
        type=float,
        help='L_s from the data sheet [H]: given, not fitted (for a motor whose L_s / R_s is too '
        'short for the sample rate)',
    )
    ap.add_argument(
        '--max-interval',
        type=float,
        default=0.05,
        help='largest 95 %% half-width of R_s, L_s, k_t, J (share of the value)',
    )
    ap.add_argument('--board', default=None, help='board name for the file (default: the port)')
    ap.add_argument('--out', default='motor.yaml', help='the parameter file to write')
    ap.add_argument(
        '--report-dir', default=None, help='report.md and report.png (default: beside --out)'
    )
    return ap


def _positive(name, v):
    if v is not None and not (math.isfinite(v) and v > 0):
        from .core.errors import ParameterError  # noqa: PLC0415

        raise ParameterError(name, f'must be a finite number > 0, got {v}')
    return v


def main(argv=None) -> int:
    args = _parser().parse_args(argv)
    stop = _StopRequest()

    def on_signal(signum, frame):
        stop.name = stop.name or signal.Signals(signum).name
        stop.set()
        if not stop.drive_open:
            raise _Stopped(stop.name)

    old = {s: signal.signal(s, on_signal) for s in (signal.SIGINT, signal.SIGTERM)}
    try:
        return _run(args, stop)
    except _Stopped as exc:
        print(f'error: stopped by {exc}: motor disabled, no file written', file=sys.stderr)
        return 3
    finally:
        for s, h in old.items():
            signal.signal(s, h)


def _log(text):
    print(text, file=sys.stderr, flush=True)


def _run(args, stop) -> int:  # noqa: C901 - the steps in order, each a few lines
    from .core.errors import ParameterError  # noqa: PLC0415
    from .core.params import read_params_file  # noqa: PLC0415
    from .core.params import resolve  # noqa: PLC0415

    try:
        sections = read_params_file(args.params_file)
        over = {}
        for key, name in (
            ('pole_pairs', 'pole_pairs'),
            ('bus_voltage_v', 'bus_voltage_v'),
            ('rated_current_a', 'rated_current_a'),
            ('rated_speed_rpm', 'rated_speed_rpm'),
        ):
            v = _positive(name, getattr(args, key))
            if v is not None:
                over[name] = v
        params = resolve(sections, over)
        for name in (
            'current_limit_a',
            'max_speed_rpm',
            'budget_bps',
            'inductance_h',
            'spec_rms_rpm',
            'spec_dip_rpm',
            'spec_rise_s',
            'spec_overshoot_pct',
        ):
            _positive(name, getattr(args, name))
        if not 0 < args.max_interval < 1:
            raise ParameterError('max_interval', f'must be in (0, 1), got {args.max_interval}')
        drive, limits, board, baud, cfg = _drive(args, sections, params, over, stop)
    except ParameterError as exc:
        print(f'error: {exc}', file=sys.stderr)
        return 2
    from .core.identification import IdentificationError  # noqa: PLC0415
    from .core.identification import identify  # noqa: PLC0415
    from .simplefoc.identify import ExperimentAborted  # noqa: PLC0415
    from .simplefoc.identify import run_experiments  # noqa: PLC0415

    _log(
        f'identify: {board}; limits {limits.current_a:g} A, '
        f'{limits.speed_rad_s * 30 / math.pi:.0f} rpm, {limits.voltage_v:.4g} V'
    )
    stop.drive_open = True
    try:
        drive.start()
        record = run_experiments(drive, limits, _log)
    except ExperimentAborted as exc:
        if stop.is_set():
            raise _Stopped(stop.name) from None  # the drive stopped the motor on the flag
        print(f'error: {exc}', file=sys.stderr)
        return 3
    finally:
        drive.close()
        stop.drive_open = False
    if stop.is_set():  # the signal came as the last experiment ended
        raise _Stopped(stop.name)
    _log(f'record: {len(record)} samples ({len(record) / record.sample_rate_hz:.2f} s); fitting')
    try:
        fit = identify(
            record,
            params['pole_pairs'],
            max_relative_half_width=args.max_interval,
            inductance_h=args.inductance_h,
        )
    except IdentificationError as exc:
        print(f'error: the record cannot be fitted: {exc}; no file written', file=sys.stderr)
        return 4
    truth = _truth(params) if args.plant else None
    for k in (
        'stator_resistance_ohm',
        'stator_inductance_h',
        'torque_constant_nm_per_a',
        'rotor_inertia_kgm2',
        'viscous_damping_nms_per_rad',
    ):
        v, hw = fit.values[k], fit.half_width[k]
        _log(
            f'  {k:28s} {v:.5g} +- {hw:.2g}'
            + (f'   (truth {truth[k]:.5g}: {100 * (v / truth[k] - 1):+.3g} %)' if truth else '')
        )
    if fit.poor:
        print('error: poor fit, no file written: ' + '; '.join(fit.poor), file=sys.stderr)
        return 4
    return _design_and_write(args, sections, params, record, fit, truth, board, baud, cfg)


def _truth(params) -> dict:
    kt = params['pole_pairs'] * params['flux_linkage_wb']
    return {
        'stator_resistance_ohm': params['stator_resistance_ohm'],
        'stator_inductance_h': params['stator_inductance_h'],
        'torque_constant_nm_per_a': kt,
        'flux_linkage_wb': params['flux_linkage_wb'],
        'rotor_inertia_kgm2': params['rotor_inertia_kgm2'],
        'viscous_damping_nms_per_rad': params['viscous_damping_nms_per_rad'],
    }


def _drive(args, sections, params, over, stop):
    """Return the drive, its limits, the board's name, the baud rate and the Commander config."""
    from .core.pmsm import PMSMParameters  # noqa: PLC0415
    from .core.pmsm import PMSMPlant  # noqa: PLC0415
    from .core.reference import rpm_to_rad_s  # noqa: PLC0415
    from .simplefoc.config import bridge_parameters  # noqa: PLC0415
    from .simplefoc.config import commander_config  # noqa: PLC0415
    from .simplefoc.config import make_link  # noqa: PLC0415
    from .simplefoc.identify import Limits  # noqa: PLC0415
    from .simplefoc.identify import LinkDrive  # noqa: PLC0415
    from .simplefoc.identify import PlantDrive  # noqa: PLC0415

    bridge_sections = dict(sections)
    bridge_sections['/**'] = {**sections.get('/**', {}), **over}
    bp = bridge_parameters(bridge_sections)
    if args.port:
        bp['port'] = args.port
    if args.baud_rate:
        bp['baud_rate'] = args.baud_rate
    bp['follow_check_samples'] = 0  # the motor data are what is being measured
    # a board silent this long is a fault; no level of the sequence can spin the motor past the
    # speed limit (steady speed <= 70 % of it) or drive more than 60 % of the current limit, so
    # the bridge's 0.1 s is not needed here and a busy host is not taken for a dead board
    bp['sample_timeout_s'] = max(bp['sample_timeout_s'], IDENTIFY_SAMPLE_TIMEOUT_S)
    cfg = commander_config(bp)
    v_lim = params['bus_voltage_v'] / math.sqrt(3.0)
    limits = Limits(
        args.current_limit_a or params['rated_current_a'],
        rpm_to_rad_s(args.max_speed_rpm or params['rated_speed_rpm']),
        v_lim,
    )
    fs = params['sample_rate_hz']
    if args.plant:
        pm = PMSMParameters(**{k: params[k] for k in PMSMParameters.__dataclass_fields__})
        plant = PMSMPlant(
            pm,
            1.0 / fs,
            0.0,
            0.0,
            speed_noise_rad_s=rpm_to_rad_s(params['speed_noise_rpm']),
            current_noise_a=params['current_noise_a'],
            noise_seed=params['noise_seed'],
        )
        drive = PlantDrive(plant, fs, limits, cfg.monitor_decimals, stop)
        return (
            drive,
            limits,
            args.board or 'simulated plant (no serial link)',
            bp['baud_rate'],
            cfg,
        )
    link = make_link(bp)
    drive = LinkDrive(link, limits, stop_event=stop, log=_log)
    board = args.board or f"SimpleFOC board on {bp['port']} at {bp['baud_rate']} baud"
    return drive, limits, board, bp['baud_rate'], cfg


def _design_and_write(args, sections, params, record, fit, truth, board, baud, cfg) -> int:
    from .core.design import closed_loop_figures  # noqa: PLC0415
    from .core.design import design  # noqa: PLC0415
    from .core.design import scenario  # noqa: PLC0415
    from .core.errors import ParameterError  # noqa: PLC0415
    from .core.pmsm import PMSMParameters  # noqa: PLC0415
    from .motor_file import draw_report_figure  # noqa: PLC0415
    from .motor_file import motor_sections  # noqa: PLC0415
    from .motor_file import render_motor_yaml  # noqa: PLC0415
    from .motor_file import report_markdown  # noqa: PLC0415
    from .motor_file import write_atomically  # noqa: PLC0415
    from .motor_file import write_motor_yaml  # noqa: PLC0415
    from .simplefoc.protocol import bits_per_second  # noqa: PLC0415
    from .threshold_choice import choose_m  # noqa: PLC0415
    from .threshold_choice import default_spec  # noqa: PLC0415

    fs = params['sample_rate_hz']
    motor = {
        k: params[k] for k in ('pole_pairs', 'bus_voltage_v', 'rated_current_a', 'rated_speed_rpm')
    }
    for k in (
        'stator_inductance_h',
        'stator_resistance_ohm',
        'viscous_damping_nms_per_rad',
        'rotor_inertia_kgm2',
        'flux_linkage_wb',
    ):
        motor[k] = float(f'{fit.values[k]:.6g}')
    pm = PMSMParameters(**motor)
    try:
        d = design(pm, fs)
    except ParameterError as exc:
        print(
            f'error: the design fails the start-up checks: {exc}; no file written', file=sys.stderr
        )
        return 5
    if not d.sampled_loop_radius < 1.0:
        print(
            f'error: the sampled loop is not stable at {fs:g} Hz (spectral radius '
            f'{d.sampled_loop_radius:.4f}); no file written',
            file=sys.stderr,
        )
        return 5
    _log(f'design: sampled loop spectral radius {d.sampled_loop_radius:.4f}; {d.p_check}')
    sc = scenario(pm)
    noise = record.rest_noise or (0.0, 0.0)
    plant_extra = {
        'speed_noise_rpm': float(f'{noise[0] * 30 / math.pi:.3g}'),
        'current_noise_a': float(f'{noise[1]:.3g}'),
    }
    extra = {**plant_extra, 'noise_seed': params['noise_seed']}
    shared_extra = {k: params[k] for k in ('metrics_transient_s', 'metrics_recovery_band_rpm')}
    template = dict(sections)
    if 'bridge' in template and (args.port or args.baud_rate):
        template['bridge'] = {
            **template['bridge'],
            **({'port': args.port} if args.port else {}),
            **({'baud_rate': args.baud_rate} if args.baud_rate else {}),
        }
    secs = motor_sections(fit, motor, d, sc, template, shared_extra, plant_extra)

    def single(m):
        return closed_loop_figures(pm, {**d.params, 'm': m}, extra=extra)

    periodic = single(0.0)
    spec = default_spec(periodic, pm.rated_speed_rpm)
    for k, a in (
        ('rms_rpm', 'spec_rms_rpm'),
        ('dip_rpm', 'spec_dip_rpm'),
        ('rise_time_s', 'spec_rise_s'),
        ('overshoot_pct', 'spec_overshoot_pct'),
    ):
        if getattr(args, a) is not None:
            setattr(spec, k, getattr(args, a))
    budget = args.budget_bps or 0.5 * baud
    out_dir = args.report_dir or os.path.dirname(os.path.abspath(args.out))
    choice = choose_m(secs, d.m_grid, budget, spec, single, log=_log)
    if choice.m is None:
        print(
            'error: no m of the grid meets the spec within the budget; no file written: '
            + '; '.join(f'm = {m:g}: ' + ', '.join(r) for m, r in sorted(choice.why_not.items())),
            file=sys.stderr,
        )
        return 5
    d.params['m'] = choice.m
    secs['controller']['m'] = choice.m
    figures = single(choice.m)
    row = choice.chosen
    monitor_bps = bits_per_second(fs * cfg.worst_case_line_bytes())
    h2d_mean, h2d_peak = row['h2d_bit_s'], row['h2d_peak_bit_s_100ms']
    serial = {
        'drive->host monitoring [bit/s] (worst-case lines)': (
            f'{monitor_bps:,.0f} ({100 * monitor_bps / baud:.3g} % of {baud:,} baud)'
        ),
        'host->drive targets [bit/s] mean / peak 100 ms': (
            f'{h2d_mean:,.0f} / {h2d_peak:,.0f} ({100 * h2d_peak / baud:.3g} % of baud)'
        ),
    }
    rms_w, rms_i = fit.residual_rms['speed_rad_s'], fit.residual_rms['current_a']
    per_s = figures['updates_per_s']
    report_md = os.path.join(out_dir, 'report.md')
    date = datetime.datetime.now(datetime.timezone.utc).strftime('%Y-%m-%d %H:%M UTC')
    header = [
        f'Motor identified on {date}, board: {board}.',
        f'Made by: nt_event_control identify --params-file {os.path.basename(args.params_file)}'
        + (' --plant' if args.plant else ''),
        f'Fit: {fit.samples} residuals, RMS speed {rms_w:.3g} rad/s, '
        f'current {1e3 * rms_i:.3g} mA; intervals 95 %.',
        f'Design (nt_event_control/core/design.py): sampled loop spectral radius '
        f'{d.sampled_loop_radius:.4f} at {fs:g} Hz; eq. (15) holds for P (the Lyapunov solution).',
        f'Voltage limit {d.voltage_limit_v:.4g} V (bus / sqrt 3).',
        f'm = {choice.m:g} V: the largest of {len(choice.rows)} swept within the spec and '
        f'{budget:,.0f} bit/s; predicted {per_s:.4g} triggers/s, host->drive '
        f"{row['h2d_bit_s']:,.0f} bit/s mean, speed RMS {figures['speed_error_rms_rpm']:.3g} rpm, "
        f"load dip {figures['load_response_dip_rpm']:.3g} rpm.",
        'Use it as config/simplefoc.yaml: ros2 run nt_event_control bridge --ros-args '
        '--params-file motor.yaml (and observer, controller).',
    ]
    text = render_motor_yaml(secs, fit, header)
    report_dir = out_dir
    fig_name = 'report.png'
    try:
        write_motor_yaml(args.out, text)
    except ParameterError as exc:
        print(
            f'error: the file would not be accepted by the nodes: {exc}; not written',
            file=sys.stderr,
        )
        return 5
    trace = _predicted_trace(pm, d.params, extra)
    draw_report_figure(os.path.join(report_dir, fig_name), record, fit, trace)
    md = report_markdown(fit, truth, d, choice, figures, serial, header, fig_name)

    def write_md(tmp):
        with open(tmp, 'w', encoding='utf-8') as fh:
            fh.write(md)

    write_atomically(os.path.join(report_dir, 'report.md'), write_md)
    _log(f'wrote {args.out} and {report_md} (+ {fig_name})')
    print(args.out)
    return 0


def _predicted_trace(pm, design_params, extra):
    """(t, speed rpm, reference rpm, label) of the offline run with the chosen design."""
    from .core.design import full_params  # noqa: PLC0415
    from .core.simulator import simulate  # noqa: PLC0415

    params = full_params(pm, design_params, extra)
    tr = simulate(params)
    return tr.t, tr.signals['speed_rpm'], tr.signals['speed_ref_rpm'], f"m = {params['m']:g} V"


if __name__ == '__main__':
    sys.exit(main())
