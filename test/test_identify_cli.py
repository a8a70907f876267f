# SPDX-FileCopyrightText: 2026 nt_event_control maintainers
# SPDX-License-Identifier: Apache-2.0

"""
The ``identify`` program on the simulated plant (``--plant``) and on the simulated board.

What it did: the file it wrote (read back as the nodes read it) and the estimates in it, or, for
bad input, its exit status, its message, no file, and the board's motor disabled.
"""

import math
import os
import signal
import subprocess
import sys
import time

from bridge_helpers import BoardProcess
from nt_event_control.core.params import read_params_file
from nt_event_control.core.params import resolve
from nt_event_control.simplefoc.config import bridge_parameters
from nt_event_control.simplefoc.sim.sketch import README_SKETCH
import pytest
import yaml


ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
SIMPLEFOC_YAML = os.path.join(ROOT, 'config', 'simplefoc.yaml')
# the board's watchdog widened where a test judges something else (a starved host trips 100 ms)
WIDE_WATCHDOG = README_SKETCH.with_values(watchdog_timeout_ms=60000)
GIMBAL = {
    'pole_pairs': 11.0,
    'stator_inductance_h': 2.2e-3,
    'stator_resistance_ohm': 5.6,
    'viscous_damping_nms_per_rad': 3.0e-6,
    'rotor_inertia_kgm2': 2.5e-5,
    'flux_linkage_wb': 0.005,
    'bus_voltage_v': 24.0,
    'rated_current_a': 1.0,
    'rated_speed_rpm': 1200.0,
}


def params_file(tmp_path, motor=None, plant=None, name='in.yaml'):
    """config/simplefoc.yaml with other motor data and plant settings."""
    with open(SIMPLEFOC_YAML, encoding='utf-8') as fh:
        doc = yaml.safe_load(fh)
    doc['/**']['ros__parameters'].update(motor or {})
    doc['/**/plant']['ros__parameters'].update(plant or {})
    path = tmp_path / name
    path.write_text(yaml.safe_dump(doc))
    return str(path)


def identify(*args, timeout=600):
    env = dict(os.environ, PYTHONPATH=ROOT + os.pathsep + os.environ.get('PYTHONPATH', ''))
    return subprocess.run(
        [sys.executable, '-m', 'nt_event_control.identify', *args],
        capture_output=True,
        text=True,
        timeout=timeout,
        env=env,
    )


def test_another_motor_on_the_plant_gives_a_file_the_nodes_take(tmp_path):
    src = params_file(tmp_path, GIMBAL, {'speed_noise_rpm': 0.0, 'current_noise_a': 0.0})
    out = tmp_path / 'motor.yaml'
    proc = identify('--params-file', src, '--plant', '--out', str(out))
    assert proc.returncode == 0, proc.stderr
    sections = read_params_file(str(out))
    p = resolve(sections)  # as the observer and controller nodes resolve it
    bridge_parameters(sections)  # as the bridge does
    for name in ('stator_resistance_ohm', 'stator_inductance_h', 'rotor_inertia_kgm2',
                 'flux_linkage_wb', 'viscous_damping_nms_per_rad'):  # fmt: skip
        assert p[name] == pytest.approx(GIMBAL[name], rel=1e-3), name
    unit = GIMBAL['stator_resistance_ohm'] * GIMBAL['rated_current_a'] / 2.52
    assert p['m_bar'] == pytest.approx(1.2 * unit, rel=0.01)
    assert 0.0 <= p['m'] < p['m_bar']
    assert p['current_limit_a'] == GIMBAL['rated_current_a']
    text = out.read_text()
    assert 'identified: +-' in text and 'board: simulated plant' in text
    assert (tmp_path / 'report.md').exists() and (tmp_path / 'report.png').stat().st_size > 0
    report = (tmp_path / 'report.md').read_text()
    assert '| chosen |' in report and 'spectral radius' in report
    assert not [f for f in os.listdir(tmp_path) if f.startswith('.')]  # no temporary left


def test_a_poor_fit_writes_no_file(tmp_path):
    src = params_file(tmp_path)  # the shipped sensor noise: L_s known to +-0.8 %
    out = tmp_path / 'motor.yaml'
    proc = identify('--params-file', src, '--plant', '--out', str(out), '--max-interval', '0.005')
    assert proc.returncode == 4
    assert 'poor fit, no file written' in proc.stderr and 'stator_inductance_h' in proc.stderr
    assert os.listdir(tmp_path) == ['in.yaml']


def test_a_speed_limit_reached_stops_and_writes_nothing(tmp_path):
    src = params_file(tmp_path)
    out = tmp_path / 'motor.yaml'
    proc = identify('--params-file', src, '--plant', '--out', str(out), '--max-speed-rpm', '30')
    assert proc.returncode == 3
    assert 'speed limit reached' in proc.stderr and 'motor disabled' in proc.stderr
    assert not out.exists()


def test_a_locked_rotor_stops_and_writes_nothing(tmp_path):
    src = params_file(tmp_path, {'rotor_inertia_kgm2': 1.0e3})
    out = tmp_path / 'motor.yaml'
    proc = identify('--params-file', src, '--plant', '--out', str(out))
    assert proc.returncode == 3
    assert 'locked' in proc.stderr
    assert not out.exists()


@pytest.mark.parametrize(
    'arg, name', [('--current-limit-a=-1', 'current_limit_a'), ('--pole-pairs=0', 'pole_pairs')]
)
def test_bad_arguments_name_the_parameter(tmp_path, arg, name):
    proc = identify('--params-file', SIMPLEFOC_YAML, '--plant', arg,
                    '--out', str(tmp_path / 'm.yaml'))  # fmt: skip
    assert proc.returncode == 2
    assert name in proc.stderr
    assert not os.listdir(tmp_path)


# ---- through the serial link, against the simulated board on a pty


def identify_on_board(tmp_path, motor_file, plant, out):
    """
    Run identify on a simulated board of ``motor_file`` (plant overrides ``plant``).

    Return (process, the board's summary at the end, the link).  The board's watchdog is wide:
    these tests judge the estimates, and a starved host trips 100 ms.
    """
    board = BoardProcess(motor_file, str(tmp_path / 'tty'), plant, sketch=WIDE_WATCHDOG).start()
    try:
        proc = identify('--params-file', motor_file, '--port', board.link, '--out', str(out))
        summary = board.summary()
    finally:
        board.stop()
    return proc, summary, board.link


def test_on_the_simulated_board_the_estimates_are_the_truth(tmp_path):
    # 0.1 mA of current noise: a current column exactly 0 at rest means no current sense to the
    # link (a real sensor always reads some noise); no load (the truth is the motor alone, and
    # simplefoc.yaml's load step, 10 s after the first ME1, would turn a motor held disabled)
    out = tmp_path / 'motor.yaml'
    proc, summary, link = identify_on_board(
        tmp_path,
        SIMPLEFOC_YAML,
        {
            'speed_noise_rpm': 0.0,
            'current_noise_a': 1e-4,
            'load_torque_nm': [0.0, 0.0],
            'initial_speed_rpm': 0.0,  # at rest: the current-sense pulse waits for it otherwise
        },
        out,
    )
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert summary['enabled'] == 0 and summary['target'] == 0.0  # disabled at the end
    p = resolve(read_params_file(str(out)))
    truth = resolve(read_params_file(SIMPLEFOC_YAML))
    for name in ('stator_resistance_ohm', 'stator_inductance_h', 'rotor_inertia_kgm2',
                 'flux_linkage_wb'):  # fmt: skip
        assert p[name] == pytest.approx(truth[name], rel=0.01), name
    assert p['viscous_damping_nms_per_rad'] == pytest.approx(
        truth['viscous_damping_nms_per_rad'], rel=0.05
    )
    assert f'port: {link}' in out.read_text()


# a motor whose R_s is small against k_t: at 0 V a slow turn brakes through R_s with amperes
LARGE = {
    'pole_pairs': 5.0,
    'stator_inductance_h': 1.0e-4,
    'stator_resistance_ohm': 0.05,
    'viscous_damping_nms_per_rad': 2.0e-5,
    'rotor_inertia_kgm2': 4.0e-4,
    'flux_linkage_wb': 0.01,
    'bus_voltage_v': 48.0,
    'rated_current_a': 25.0,
    'rated_speed_rpm': 4000.0,
}


def test_the_noise_at_rest_is_measured_once_the_motor_stands(tmp_path):
    # the link's current-sense pulse at configuration leaves the rotor turning slowly; on this
    # motor the braking at 0 V draws i_q = -k_t w / R_s (about 1 A per rad/s), which is not the
    # sensors' noise: the noise written for the plant (and used for the fit's weights, the
    # pulse count and the m sweep) must be the board's 3 rpm and 0.05 A
    motor_file = params_file(tmp_path, LARGE, name='board.yaml')
    out = tmp_path / 'motor.yaml'
    proc, summary, _ = identify_on_board(
        tmp_path, motor_file, {'load_torque_nm': [0.0, 0.0], 'initial_speed_rpm': 0.0}, out
    )
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert summary['enabled'] == 0 and summary['target'] == 0.0
    plant = yaml.safe_load(out.read_text())['/**/plant']['ros__parameters']
    assert plant['current_noise_a'] == pytest.approx(0.05, rel=0.15)  # 0.2 s: std within 4 %
    assert plant['speed_noise_rpm'] == pytest.approx(3.0, rel=0.15)
    assert '40 pulses' in proc.stderr  # the pulse count follows the noise (10 x at 0.3 A)


def test_a_board_without_current_sense_is_refused(tmp_path):
    from nt_event_control.simplefoc.sim.sketch import README_SKETCH

    board = BoardProcess(
        SIMPLEFOC_YAML,
        str(tmp_path / 'tty'),
        sketch=README_SKETCH.with_values(current_sense=False),
    ).start()
    try:
        out = tmp_path / 'motor.yaml'
        proc = identify('--params-file', SIMPLEFOC_YAML, '--port', board.link, '--out', str(out))
        summary = board.summary()
    finally:
        board.stop()
    assert proc.returncode == 3
    assert 'no current sense' in proc.stderr
    assert summary['enabled'] == 0
    assert not out.exists()


def test_a_stop_signal_mid_way_disables_the_motor_and_writes_nothing(tmp_path):
    # the board's watchdog widened: this test judges the stop signal, and a starved host would
    # trip the 100 ms watchdog first (a test of its own: test_board_watchdog_faults.py)
    # at rest and without the load step (simplefoc.yaml starts at 500 rpm: the current-sense
    # pulse waits until the motor has coasted to rest, which a loaded host stretched past 20 s)
    board = BoardProcess(
        SIMPLEFOC_YAML,
        str(tmp_path / 'tty'),
        {'initial_speed_rpm': 0.0, 'load_torque_nm': [0.0, 0.0]},
        sketch=WIDE_WATCHDOG,
    ).start()
    out = tmp_path / 'motor.yaml'
    env = dict(os.environ, PYTHONPATH=ROOT + os.pathsep + os.environ.get('PYTHONPATH', ''))
    err = open(tmp_path / 'stderr.txt', 'w+')
    try:
        proc = subprocess.Popen(
            [sys.executable, '-m', 'nt_event_control.identify', '--params-file', SIMPLEFOC_YAML,
             '--port', board.link, '--out', str(out)],
            stderr=err, stdout=subprocess.DEVNULL, env=env,
        )  # fmt: skip
        deadline = time.monotonic() + 120.0
        while 'steps:' not in (tmp_path / 'stderr.txt').read_text():  # mid-way: the staircase
            assert proc.poll() is None and time.monotonic() < deadline, (
                tmp_path / 'stderr.txt'
            ).read_text()[-3000:]
            time.sleep(0.02)
        running = board.summary()
        proc.send_signal(signal.SIGINT)
        rc = proc.wait(60)
        summary = board.summary()
    finally:
        board.stop()
        err.close()
    text = (tmp_path / 'stderr.txt').read_text()
    assert running['enabled'] == 1 and abs(running['speed_rad_s']) > 0  # it was turning
    assert rc == 3
    assert 'stopped by SIGINT' in text
    assert summary['enabled'] == 0 and summary['target'] == 0.0
    assert not out.exists() and not (tmp_path / 'report.md').exists()
    assert math.isfinite(summary['speed_rad_s'])


def test_a_stop_signal_inside_a_guarded_io_call_is_not_swallowed(tmp_path, monkeypatch, capsys):
    # the link's serial calls map their errors with ``except Exception``; a SIGINT landing inside
    # one must still end the run as a stop (exit 3, the signal named, the motor stopped by the
    # drive), not be taken for an I/O error
    from nt_event_control import identify as cli
    from nt_event_control.simplefoc import identify as experiments

    drives = []
    calls = [0]
    sample = experiments.PlantDrive._sample

    def guarded_sample(self):
        calls[0] += 1
        if calls[0] == 300:  # mid-way through the first hold at 0 V
            drives.append(self)
            try:
                os.kill(os.getpid(), signal.SIGINT)
                time.sleep(0.05)  # the handler runs here, inside the guarded call
            except Exception:
                pass
        return sample(self)

    monkeypatch.setattr(experiments.PlantDrive, '_sample', guarded_sample)
    out = tmp_path / 'motor.yaml'
    rc = cli.main(['--params-file', SIMPLEFOC_YAML, '--plant', '--out', str(out)])
    err = capsys.readouterr().err
    assert rc == 3, err[-2000:]
    assert 'stopped by SIGINT' in err
    assert drives and drives[0].stopped_reason in ('stop signal', 'closed')
    assert not drives[0].enabled and not drives[0].plant.enabled
    assert calls[0] < 400  # it stopped at the next sample, not at the end of the experiments
    assert not out.exists()
