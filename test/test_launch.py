# SPDX-FileCopyrightText: 2026 nt_event_control maintainers
# SPDX-License-Identifier: Apache-2.0

"""
``ros2 launch nt_event_control nt_event_control.launch.py`` on an installed package.

Needs ``ros2 launch`` (ros2cli, ros2launch, launch, launch_ros) on PATH and the package on the
ament index, as on a ROS 2 install; ``launch`` and ``launch_ros`` have no PyPI wheels, so
``scripts/run_tests.sh`` here skips these tests (doc/ros_interface.md, says how they were
run: launch, launch_ros, ros2cli, ros2launch, ros2pkg built from their jazzy branches).

* a missing ``params_file`` is rejected before any process starts;
* a node of the loop that exits with an error (a bad parameter, status 2) shuts the launch
  down, instead of leaving the plant waiting;
* a run that ends (the plant finishes) stops observer and controller, each logs its summary
  and every process exits 0;
* two stop signals to each node (SIGINT to the whole process group, what ``timeout -s INT``
  does, or SIGTERM to each node, then SIGINT to ``ros2 launch``, which forwards it) stop every
  node once, with its summary and exit status 0.

Verdicts are exit statuses and log lines; the timeouts only catch a hang.
"""

import os
import re
import shutil
import signal
import subprocess

from fault_helpers import Domain
from fault_helpers import private_domain
from fault_helpers import Witness
import pytest
import yaml


PKG = 'nt_event_control'
LAUNCH = 'nt_event_control.launch.py'
HANG_S = 300.0  # a hang guard: exceeding it means the launch hung, not that it was slow

pytestmark = pytest.mark.skipif(
    shutil.which('ros2') is None, reason='ros2 launch is not installed (no PyPI wheels)'
)


def share_dir() -> str:
    from ament_index_python.packages import get_package_share_directory

    return get_package_share_directory(PKG)


def params_copy(tmp_path, changes: dict) -> str:
    """Write the installed pmsm.yaml with ``changes`` ({(section, name): value}) applied."""
    with open(os.path.join(share_dir(), 'config', 'pmsm.yaml')) as fh:
        doc = yaml.safe_load(fh)
    for (section, name), value in changes.items():
        doc[section]['ros__parameters'][name] = value
    path = tmp_path / 'params.yaml'
    path.write_text(yaml.safe_dump(doc))
    return str(path)


def launch(tmp_path, *arguments, domain_id=None) -> subprocess.Popen:
    env = dict(
        os.environ,
        ROS_DOMAIN_ID=str(private_domain() if domain_id is None else domain_id),
        ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST',
        ROS_LOG_DIR=str(tmp_path / 'ros_log'),
        PYTHONUNBUFFERED='1',
    )
    return subprocess.Popen(
        ['ros2', 'launch', PKG, LAUNCH, *arguments],
        cwd=str(tmp_path),  # not the source checkout: nothing may depend on it
        env=env,
        stdin=subprocess.DEVNULL,
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
        start_new_session=True,  # its own process group, as under a service manager
    )


def finish(proc) -> str:
    try:
        out, _ = proc.communicate(timeout=HANG_S)
    except subprocess.TimeoutExpired:
        os.killpg(proc.pid, signal.SIGKILL)
        out, _ = proc.communicate()
        pytest.fail('ros2 launch hung:\n' + out)
    return out


def exits(out: str) -> dict:
    """Return {node: 'cleanly' or exit status} from launch's 'process has finished/died' lines."""
    found = {}
    for name, how in re.findall(r'\[(\w+)-\d+\]: process has (finished cleanly|died)', out):
        found[name] = 'cleanly' if how == 'finished cleanly' else 'died'
    for name, code in re.findall(
        r'\[(\w+)-\d+\]: process has died \[pid \d+, exit code (-?\d+)', out
    ):
        found[name] = int(code)
    return found


def test_missing_params_file_is_rejected_before_anything_starts(tmp_path):
    out = finish(launch(tmp_path, 'params_file:=config/pmsm.yaml'))
    assert "params_file 'config/pmsm.yaml' not found" in out, out
    assert os.path.join(share_dir(), 'config') in out, out
    assert 'process started' not in out, out


def test_a_node_that_fails_at_start_shuts_the_launch_down(tmp_path):
    bad = params_copy(tmp_path, {('/**/controller', 'm_bar'): 0.1})  # m_bar must be > m
    proc = launch(tmp_path, f'params_file:={bad}')
    out = finish(proc)
    assert "error: parameter 'm_bar'" in out, out
    died = out.index('[controller-2]: process has died')
    assert died < out.index("sending signal 'SIGINT' to process[plant"), out  # launch stopped it
    assert exits(out) == {'controller': 2, 'observer': 'cleanly', 'plant': 'cleanly'}, out


def test_a_finished_run_stops_every_node_with_its_summary(tmp_path):
    short = params_copy(tmp_path, {('/**', 'duration_s'): 0.05})
    out = finish(launch(tmp_path, f'params_file:={short}'))
    assert exits(out) == {'controller': 'cleanly', 'observer': 'cleanly', 'plant': 'cleanly'}, out
    for name in ('plant', 'observer', 'controller'):
        assert out.count(f'{name} summary:') == 1, out
    finished = out.index('[plant-3]: process has finished cleanly')
    assert finished < out.index("sending signal 'SIGINT' to process[observer"), out


def children(pid: int) -> list:
    with open(f'/proc/{pid}/task/{pid}/children') as fh:
        return [int(p) for p in fh.read().split()]


@pytest.mark.parametrize('to_nodes', ['SIGINT to the group', 'SIGTERM to each node'])
def test_a_repeated_stop_signal_stops_every_node_once_with_its_summary(tmp_path, to_nodes):
    """
    Stop a running launch with two stop signals to each node.

    SIGINT to the process group (every node and ros2 launch), or SIGTERM to each node (a
    supervisor), and then SIGINT to ros2 launch, which forwards SIGINT to each node once more.
    (SIGTERM to ros2 launch itself makes launch exit at once and orphan its nodes, by design of
    launch, so it is not what a supervisor should send to launch.)
    """
    # the witness is a third joint_states subscriber: lockstep waits for all three to match
    long_run = params_copy(
        tmp_path, {('/**', 'duration_s'): 600.0, ('/**/plant', 'lockstep_peers'): 3}
    )
    dom = Domain({})
    try:
        witness = Witness(dom)
        proc = launch(tmp_path, f'params_file:={long_run}', domain_id=dom.domain_id)
        # all three spin: samples flow and commands arrive (a signal during the imports, before
        # a node's main has begun, would be Python's default KeyboardInterrupt)
        running = dom.spin_until(
            lambda: len(witness.applied) > 100 and len(witness.commands) > 0, timeout=HANG_S
        )
    finally:
        dom.close()
    if not running:
        os.killpg(proc.pid, signal.SIGKILL)
        pytest.fail('the loop did not start:\n' + proc.communicate()[0])
    if to_nodes == 'SIGINT to the group':
        os.killpg(proc.pid, signal.SIGINT)
    else:
        for pid in children(proc.pid):
            os.kill(pid, signal.SIGTERM)
    proc.send_signal(signal.SIGINT)
    out = finish(proc)
    assert exits(out) == {'controller': 'cleanly', 'observer': 'cleanly', 'plant': 'cleanly'}, out
    for name in ('plant', 'observer', 'controller'):
        assert out.count(f'{name} summary:') == 1, out
    assert 'Traceback' not in out and 'KeyboardInterrupt' not in out, out
