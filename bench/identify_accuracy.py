# SPDX-FileCopyrightText: 2026 nt_event_control maintainers
# SPDX-License-Identifier: Apache-2.0

r"""
Accuracy of the identification and of the design made from it, on motors with known data.

    python bench/identify_accuracy.py [--via plant|board] [--motors table1,gimbal,large]

For each motor (Table 1, a gimbal motor, a larger one) and each sensor case (noise-free; the
shipped simulated noise, 3 rpm and 0.05 A, with the monitor's 3-decimal quantization), the
identification experiments run on the simulated plant at 2 kHz (``--via plant``, the
``identify --plant`` path) or on the simulated SimpleFOC board over a pty (``--via board``, the
serial path, in real time), and the fit is compared with the truth.  Then the design rule is
applied to the identified data and to the true data, and both designs run the scenario on the
*true* plant (same noise seed): speed-error RMS, load-step dip, triggers.  Prints two Markdown
tables (parameter errors; closed-loop figures and their ratio) and the wall time.
"""

from __future__ import annotations

import argparse
import math
import os
import sys
import tempfile
import threading
import time

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

from nt_event_control.core.design import closed_loop_figures  # noqa: E402
from nt_event_control.core.design import design  # noqa: E402
from nt_event_control.core.design import scenario  # noqa: E402
from nt_event_control.core.identification import identify  # noqa: E402
from nt_event_control.core.pmsm import PMSMParameters  # noqa: E402
from nt_event_control.core.pmsm import PMSMPlant  # noqa: E402
from nt_event_control.simplefoc.identify import Limits  # noqa: E402
from nt_event_control.simplefoc.identify import PlantDrive  # noqa: E402
from nt_event_control.simplefoc.identify import run_experiments  # noqa: E402


MOTORS = {
    'table1': PMSMParameters(),
    'gimbal': PMSMParameters(
        pole_pairs=11.0, stator_inductance_h=2.2e-3, stator_resistance_ohm=5.6,
        viscous_damping_nms_per_rad=3.0e-6, rotor_inertia_kgm2=2.5e-5, flux_linkage_wb=0.005,
        bus_voltage_v=24.0, rated_current_a=1.0, rated_speed_rpm=1200.0,
    ),
    'large': PMSMParameters(
        pole_pairs=5.0, stator_inductance_h=1.0e-4, stator_resistance_ohm=0.05,
        viscous_damping_nms_per_rad=2.0e-5, rotor_inertia_kgm2=4.0e-4, flux_linkage_wb=0.01,
        bus_voltage_v=48.0, rated_current_a=25.0, rated_speed_rpm=4000.0,
    ),
}  # fmt: skip
NOISE = {'noise-free': (0.0, 0.0), 'noisy': (3.0, 0.05)}  # rpm, A
PARAMS = (
    ('stator_resistance_ohm', 'R_s', lambda p: p.stator_resistance_ohm),
    ('stator_inductance_h', 'L_s', lambda p: p.stator_inductance_h),
    ('flux_linkage_wb', 'psi_f', lambda p: p.flux_linkage_wb),
    ('rotor_inertia_kgm2', 'J', lambda p: p.rotor_inertia_kgm2),
    ('viscous_damping_nms_per_rad', 'B', lambda p: p.viscous_damping_nms_per_rad),
)
FS = 2000.0


def record_on_plant(pm, noise):
    plant = PMSMPlant(pm, 1.0 / FS, speed_noise_rad_s=noise[0] * math.pi / 30,
                      current_noise_a=noise[1])  # fmt: skip
    lim = Limits(pm.rated_current_a, pm.rated_speed_rpm * math.pi / 30, pm.voltage_limit_v)
    drive = PlantDrive(plant, FS, lim)
    drive.start()
    return run_experiments(drive, lim, log=lambda text: None)


def record_on_board(pm, noise):
    """Record through the serial path: the simulated board (in this process) on a pty."""
    import yaml  # noqa: PLC0415

    from nt_event_control.core.params import read_params_file  # noqa: PLC0415
    from nt_event_control.simplefoc.config import bridge_parameters  # noqa: PLC0415
    from nt_event_control.simplefoc.config import make_link  # noqa: PLC0415
    from nt_event_control.simplefoc.identify import LinkDrive  # noqa: PLC0415
    from nt_event_control.simplefoc.sim_device import SimulatedSimpleFOC  # noqa: PLC0415

    root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    with open(os.path.join(root, 'config', 'simplefoc.yaml'), encoding='utf-8') as fh:
        doc = yaml.safe_load(fh)
    doc['/**']['ros__parameters'].update(
        {k: getattr(pm, k) for k in PMSMParameters.__dataclass_fields__}
    )
    # a current column exactly 0 at rest reads as no current sense: 0.1 mA at least
    doc['/**/plant']['ros__parameters'].update(
        {'speed_noise_rpm': noise[0], 'current_noise_a': max(noise[1], 1e-4),
         'initial_speed_rpm': 0.0, 'load_torque_nm': [0.0, 0.0]}
    )  # fmt: skip
    tmp = tempfile.mkdtemp(prefix='nt_accuracy_')
    path = os.path.join(tmp, 'motor.yaml')
    with open(path, 'w', encoding='utf-8') as fh:
        yaml.safe_dump(doc, fh)
    dev = SimulatedSimpleFOC(path, os.path.join(tmp, 'tty'))
    dev.start()
    try:
        bp = bridge_parameters(read_params_file(path))
        bp.update(port=dev.link, follow_check_samples=0, sample_timeout_s=0.5)
        lim = Limits(pm.rated_current_a, pm.rated_speed_rpm * math.pi / 30, pm.voltage_limit_v)
        drive = LinkDrive(make_link(bp), lim, stop_event=threading.Event(), log=lambda t: None)
        try:
            drive.start()
            return run_experiments(drive, lim, log=lambda text: None)
        finally:
            drive.close()
    finally:
        dev.stop()


def identified_motor(pm, fit):
    values = {k: getattr(pm, k) for k in PMSMParameters.__dataclass_fields__}
    for k, _, _ in PARAMS:
        values[k] = fit.values[k]
    return PMSMParameters(**values)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    ap.add_argument('--via', choices=['plant', 'board'], default='plant')
    ap.add_argument('--motors', default=','.join(MOTORS))
    args = ap.parse_args(argv)
    t0 = time.perf_counter()
    rows_p, rows_c = [], []
    for name in args.motors.split(','):
        pm = MOTORS[name]
        for case, noise in NOISE.items():
            rec = (record_on_plant if args.via == 'plant' else record_on_board)(pm, noise)
            fit = identify(rec, pm.pole_pairs)
            errs = []
            for key, label, truth in PARAMS:
                t = truth(pm)
                err = 100.0 * (fit.values[key] / t - 1.0)
                rel = 100.0 * fit.half_width[key] / t
                errs.append(f'{err:+.3g} (+-{rel:.2g})')
            verdict = 'good'
            if fit.poor:
                verdict = 'poor: ' + '; '.join(p.split(':')[0] for p in fit.poor)
            rows_p.append(f'| {name} | {case} | ' + ' | '.join(errs) + f' | {verdict} |')
            pm_id = identified_motor(pm, fit)
            extra = {**scenario(pm), 'speed_noise_rpm': noise[0], 'current_noise_a': noise[1]}
            d_true, d_id = design(pm, FS), design(pm_id, FS)
            f_true = closed_loop_figures(pm, d_true.params, extra=extra)
            f_id = closed_loop_figures(pm_id, d_id.params, plant_pm=pm, extra=extra)
            cells = []
            for key in ('speed_error_rms_rpm', 'load_response_dip_rpm', 'triggers'):
                a, b = f_id[key], f_true[key]
                diff = f' ({100 * (a / b - 1):+.2g} %)' if b else ''
                cells.append(f'{a:.4g} / {b:.4g}{diff}')
            rows_c.append(f"| {name} | {case} | {d_id.params['m']:g} / {d_true.params['m']:g} | "
                          + ' | '.join(cells) + ' |')  # fmt: skip
            print(f'{name} {case} done ({time.perf_counter() - t0:.0f} s)', file=sys.stderr)
    print(
        'Identification error against the truth, % (95 % half-width, % of the truth), via '
        f'{args.via}:\n'
    )
    print('| motor | sensors | ' + ' | '.join(p[1] for p in PARAMS) + ' | fit |')
    print('|---|---|' + '---|' * len(PARAMS) + '---|')
    print('\n'.join(rows_p))
    print('\nClosed loop on the true plant, design from identified / true data (difference):\n')
    print('| motor | sensors | m [V] | speed RMS [rpm] | load dip [rpm] | triggers |')
    print('|---|---|---|---|---|---|')
    print('\n'.join(rows_c))
    print(f'\nwall time {time.perf_counter() - t0:.1f} s', file=sys.stderr)
    return 0


if __name__ == '__main__':
    sys.exit(main())
