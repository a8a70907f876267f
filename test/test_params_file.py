# SPDX-FileCopyrightText: 2026 nt_event_control maintainers
# SPDX-License-Identifier: Apache-2.0

"""
Parameter files from any directory: a missing one is one line naming it; none given, the default.

The installed-executable tests run ``lib/nt_event_control/<node>`` from a directory that is not
the checkout (skipped without an install: ``NT_INSTALL_PREFIX``, which ``scripts/run_tests.sh``
sets, or the workspace's under ``colcon test``).
"""

import os
import signal
import subprocess

from conftest import CONFIG
from nt_event_control.nodes.parameters import params_file_arguments
from nt_event_control.nodes.parameters import StartupError
import pytest
from test_installed_processes import install_prefix


def test_a_missing_params_file_is_one_line_naming_it_and_the_shipped_files(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    with pytest.raises(StartupError) as ei:
        params_file_arguments(['plant', '--ros-args', '--params-file', 'config/pmsm.yaml'], 'x')
    text = str(ei.value)
    assert "'config/pmsm.yaml' not found" in text and str(tmp_path) in text and '\n' not in text
    assert 'pmsm.yaml, pmsm_paper_literal.yaml, robot_arm.yaml, simplefoc.yaml' in text


def test_an_existing_params_file_is_passed_on_unchanged():
    argv = ['plant', '--ros-args', '--params-file', os.path.join(CONFIG, 'pmsm.yaml')]
    assert params_file_arguments(argv, 'pmsm.yaml') == (argv, '')


def test_without_a_params_file_the_shipped_default_is_used_and_said():
    argv, note = params_file_arguments(['plant', '--ros-args', '-p', 'm:=0.3'], 'simplefoc.yaml')
    assert argv[:3] == ['plant', '--ros-args', '--params-file'] and argv[4:] == ['-p', 'm:=0.3']
    assert argv[3].endswith('simplefoc.yaml') and os.path.isfile(argv[3])
    assert argv[3] in note and 'no --params-file given' in note


def test_with_the_default_file_the_command_line_values_still_win():
    from nt_event_control.nodes.plant_node import PlantNode
    import rclpy

    argv, _ = params_file_arguments(
        ['plant', '--ros-args', '-p', 'duration_s:=0.01', '-p', 'plant:time_mode:=paced'],
        'pmsm.yaml',
    )
    context = rclpy.Context()
    rclpy.init(args=argv, context=context)
    try:
        plant = PlantNode(context=context)
        assert plant.n_samples == 201 and not plant.lockstep  # 0.01 s at 20 kHz, + sample 0
        assert plant.params['rotor_inertia_kgm2'] > 0  # and the file's values are there
        plant.destroy_node()
    finally:
        rclpy.shutdown(context=context)


def test_params_file_after_a_double_dash_is_not_a_ros_argument():
    with pytest.raises(StartupError, match='needs a file name'):
        params_file_arguments(['plant', '--ros-args', '--params-file'], 'pmsm.yaml')
    argv, note = params_file_arguments(['plant', '--', '--params-file', 'nope'], 'pmsm.yaml')
    assert (
        note
        and argv[3].endswith('pmsm.yaml')
        and argv[4:] == ['--', '--', '--params-file', 'nope']
    )


def installed(name: str) -> tuple[str, dict]:
    from test_installed_processes import child_env
    from test_installed_processes import installed_paths

    prefix = install_prefix()
    exes, params, site = installed_paths(prefix)
    return exes[name], child_env(
        0, site, os.path.join(prefix, 'nt_event_control'), os.path.join(prefix, 'log')
    )


def test_installed_executable_names_a_missing_file_in_one_line_from_any_directory(tmp_path):
    exe, env = installed('controller')
    proc = subprocess.run(
        [exe, '--ros-args', '--params-file', 'config/pmsm.yaml'],
        cwd=tmp_path,
        env=env,
        capture_output=True,
        text=True,
        timeout=120,
    )
    share = os.path.join(install_prefix(), 'nt_event_control', 'share')
    assert proc.returncode == 2, proc.stdout + proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: parameters file 'config/pmsm.yaml'")
    assert os.path.join(share, 'nt_event_control', 'config') in lines[0]


def test_installed_executable_without_a_params_file_runs_the_shipped_default(tmp_path):
    exe, env = installed('observer')
    env['PYTHONUNBUFFERED'] = '1'
    proc = subprocess.Popen(
        [exe], cwd=tmp_path, env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True
    )
    try:
        first = proc.stdout.readline()  # printed before rcl is initialised
        proc.send_signal(signal.SIGINT)
        rest, _ = proc.communicate(timeout=120)
    finally:
        if proc.poll() is None:
            proc.kill()
    share = os.path.join(install_prefix(), 'nt_event_control', 'share')
    default = os.path.join(share, 'nt_event_control', 'config', 'pmsm.yaml')
    assert first.strip() == f'no --params-file given: using the shipped default {default}'
    assert proc.returncode == 0, first + rest
