# SPDX-FileCopyrightText: 2026 nt_event_control maintainers
# SPDX-License-Identifier: Apache-2.0

"""Every bad parameter gives one clear ParameterError naming it, before anything runs."""

import json
import os
import subprocess
import sys

from conftest import CONFIG
from conftest import load
from conftest import ROOT
from nt_event_control.core.errors import ParameterError
from nt_event_control.core.simulator import build_loop
import pytest


@pytest.mark.parametrize(
    'overrides,name,rule',
    [
        ({'gain_K': [2.5, -3.0]}, 'gain_K', 'not Hurwitz'),
        ({'gain_K': [2.5, 3.0, 1.0]}, 'gain_K', 'needs 2 entries'),
        ({'observer_gains_1': [1.0, -2.0, 3.0]}, 'observer_gains_1', 'not Hurwitz'),
        ({'observer_gains_2': [7.0]}, 'observer_gains_2', 'needs exactly 2'),
        ({'m': 0.4, 'm_bar': 0.3}, 'm_bar', '> m'),
        ({'epsilon': 0.0}, 'epsilon', '> 0'),
        ({'epsilon': -1.0}, 'epsilon', '> 0'),
        ({'high_gain_L': 0.5}, 'high_gain_L', '>= 1'),
        ({'sample_rate_hz': 0.0}, 'sample_rate_hz', '> 0'),
        ({'sample_rate_hz': -20000.0}, 'sample_rate_hz', '> 0'),
        ({'lyapunov_P': [1.0, 0.5, 0.4, 1.0]}, 'lyapunov_P', 'symmetric'),
        ({'lyapunov_P': [1.0, 3.0, 3.0, 1.0]}, 'lyapunov_P', 'positive definite'),
        ({'model': 'quadrotor'}, 'model', 'unknown model'),
        ({'controller_type': 'pid'}, 'controller_type', 'nonrecursive'),
        (
            {'reference_times_s': [0.0, 8.0], 'reference_speed_rpm': [500.0]},
            'reference_speed_rpm',
            'as many',
        ),
        ({'load_times_s': [1.0]}, 'load_times_s', 'start at 0'),
        ({'rotor_inertia_kgm2': 0.0}, 'rotor_inertia_kgm2', '> 0'),
        ({'m': 'big'}, 'm', 'number'),
        ({'speed_noise_rpm': -1.0}, 'speed_noise_rpm', '>= 0'),
    ],
)
def test_pmsm_bad_parameters(overrides, name, rule):
    with pytest.raises(ParameterError) as ei:
        build_loop(load('pmsm.yaml', **overrides))
    msg = str(ei.value)
    assert msg.startswith(f"parameter '{name}'") and rule in msg and '\n' not in msg


def test_unknown_override_is_rejected():
    with pytest.raises(ParameterError, match="'mm': unknown parameter"):
        load('pmsm.yaml', mm=0.4)


def test_robot_arm_bad_parameters():
    with pytest.raises(ParameterError, match="'initial_state'"):
        build_loop(load('robot_arm.yaml', initial_state=[1.0, 1.0]))
    with pytest.raises(ParameterError, match="'disturbance_expressions'"):
        build_loop(
            load('robot_arm.yaml', disturbance_expressions=['1', '0', '0'])
        )  # channel 1 undisturbed
    with pytest.raises(ParameterError, match="'reference_expression'"):
        build_loop(load('robot_arm.yaml', reference_expression='sin(t) + q'))
    with pytest.raises(ParameterError, match="'baseline_gains'"):
        build_loop(load('robot_arm.yaml', controller_type='baseline', baseline_gains=[1.0, 2.0]))


def _cli(*args, cwd=ROOT):
    return subprocess.run(
        [sys.executable, '-m', 'nt_event_control.offline', *args],
        cwd=cwd,
        capture_output=True,
        text=True,
        timeout=300,
    )


def test_cli_bad_set_exits_2_with_one_line_and_writes_nothing(tmp_path):
    out = tmp_path / 'o'
    r = _cli(
        '--params-file', os.path.join(CONFIG, 'pmsm.yaml'), '--set', 'm=1.3', '--out', str(out)
    )
    assert r.returncode == 2
    assert r.stdout == ''
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1
    assert lines[0].startswith("error: parameter 'm_bar': must be > m when m > 0")
    assert not out.exists()


def test_cli_unknown_set_name(tmp_path):
    r = _cli(
        '--params-file',
        os.path.join(CONFIG, 'pmsm.yaml'),
        '--set',
        'nope=1',
        '--out',
        str(tmp_path / 'o'),
    )
    assert r.returncode == 2 and "'nope': unknown parameter" in r.stderr


def test_cli_short_run_writes_csv_plots_and_json_last_line(tmp_path):
    out = tmp_path / 'o'
    r = _cli(
        '--params-file',
        os.path.join(CONFIG, 'robot_arm.yaml'),
        '--duration',
        '2',
        '--out',
        str(out),
        '--csv',
        '--plots',
    )
    assert r.returncode == 0, r.stderr
    metrics = json.loads(r.stdout.strip().splitlines()[-1])
    for key in [
        'samples',
        'triggers',
        'min_inter_event_s',
        'mean_inter_event_s',
        'iae',
        'max_abs_error',
        'final_abs_error',
        'control_energy',
    ]:
        assert key in metrics
    assert metrics['samples'] == 2001
    assert (out / 'run.csv').stat().st_size > 0
    header = (out / 'run.csv').read_text().splitlines()[0].split(',')
    assert header[:3] == ['t_s', 'y', 'y_ref'] and 'fired' in header
    assert sorted(p.name for p in out.glob('*.png'))
