# SPDX-FileCopyrightText: 2026 nt_event_control maintainers
# SPDX-License-Identifier: Apache-2.0

"""
Every launch file of the package, run with the real ``ros2 launch`` (launch, launch_ros).

The tools come from test/ros_tools.py (a ROS 2 install, or the underlay built from the tools'
sources); without them these tests skip, saying how to get them.  Per launch file:

* a missing ``params_file`` is rejected before any process starts, and ``ros2 launch`` exits 1;
* a node that fails at start (a bad parameter: status 2) shuts the launch down and ``ros2
  launch`` exits 1 (the error line names the parameter's range);
* a run that starts, runs and is stopped (the plant finishes; Ctrl-C for the bridge launches)
  ends with every node exiting 0 after its summary, and ``ros2 launch`` exiting 0;
* every declared launch argument reaches the node, whatever the params file says
  (:data:`ARGUMENTS_TESTED` lists them; a new argument without a test fails
  ``test_every_declared_argument_is_tested``);
* two stop signals to every node (SIGINT to the process group, or SIGTERM to each node and
  SIGINT to ``ros2 launch``) stop each node once, with its summary and exit status 0.

Verdicts are exit statuses, log lines and what the simulated board received; the timeouts only
catch a hang.
"""

import os
import re
import signal
import subprocess

from bridge_helpers import board_process
from bridge_helpers import NO_LOAD
from bridge_helpers import wait_for
from fault_helpers import Domain
from fault_helpers import private_domain
from fault_helpers import Witness
import pytest
import ros_tools
import yaml


PKG = 'nt_event_control'
HANG_S = 300.0  # a hang guard: exceeding it means the launch hung, not that it was slow
CONFIG = os.path.join(ros_tools.ROOT, 'config')
# launch file -> the arguments these tests give a value other than the default
ARGUMENTS_TESTED = {
    'nt_event_control.launch.py': {'params_file', 'namespace'},
    'simplefoc_bridge.launch.py': {'params_file', 'port', 'activate', 'namespace'},
    'composed.launch.py': {'params_file', 'bridge', 'port', 'activate', 'namespace'},
}
# a bridge beside a simulated board on a loaded host: as in test/bridge_helpers.stop_trial
PATIENT_BRIDGE = {
    'wait_for_subscribers': 0,
    'reply_timeout_s': 2.0,
    'sample_timeout_s': 10.0,
    'rate_tolerance': 0.5,
}


@pytest.fixture(scope='module')
def env():
    return ros_tools.tools_env()


def params_copy(tmp_path, name: str, changes: dict, filename='params.yaml') -> str:
    """Write the shipped file ``name`` with ``changes`` ({(section, parameter): value})."""
    with open(os.path.join(CONFIG, name)) as fh:
        doc = yaml.safe_load(fh)
    for (section, parameter), value in changes.items():
        doc.setdefault(section, {'ros__parameters': {}})['ros__parameters'][parameter] = value
    path = tmp_path / filename
    path.write_text(yaml.safe_dump(doc))
    return str(path)


def launch(env, tmp_path, launch_file, *arguments, domain_id=None) -> subprocess.Popen:
    run_env = dict(
        env,
        ROS_DOMAIN_ID=str(private_domain() if domain_id is None else domain_id),
        ROS_LOG_DIR=str(tmp_path / 'ros_log'),
    )
    return subprocess.Popen(
        ['ros2', 'launch', PKG, launch_file, *arguments],
        cwd=str(tmp_path),  # not the source checkout: nothing may depend on it
        env=run_env,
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
    """Return {process: 'cleanly' or exit status} from launch's 'process has ...' lines."""
    found = {}
    for name, how in re.findall(r'\[([\w]+)-\d+\]: process has (finished cleanly|died)', out):
        found[name] = 'cleanly' if how == 'finished cleanly' else 'died'
    for name, code in re.findall(
        r'\[([\w]+)-\d+\]: process has died \[pid \d+, exit code (-?\d+)', out
    ):
        found[name] = int(code)
    return found


def children(pid: int) -> list:
    with open(f'/proc/{pid}/task/{pid}/children') as fh:
        return [int(p) for p in fh.read().split()]


# --- declared arguments -----------------------------------------------------------------------


@pytest.mark.parametrize('launch_file', sorted(ARGUMENTS_TESTED))
def test_every_declared_argument_is_tested(env, launch_file):
    out = subprocess.run(
        ['ros2', 'launch', '--show-args', PKG, launch_file],
        env=env,
        capture_output=True,
        text=True,
        timeout=HANG_S,
    )
    assert out.returncode == 0, out.stdout + out.stderr
    declared = set(re.findall(r"^\s+'(\w+)':", out.stdout, re.M))
    assert declared == ARGUMENTS_TESTED[launch_file], out.stdout


# --- a missing params file --------------------------------------------------------------------


@pytest.mark.parametrize('launch_file', sorted(ARGUMENTS_TESTED))
def test_a_missing_params_file_is_rejected_before_anything_starts(env, tmp_path, launch_file):
    proc = launch(env, tmp_path, launch_file, 'params_file:=config/pmsm.yaml')
    out = finish(proc)
    assert "params_file 'config/pmsm.yaml' not found" in out, out
    assert 'process started' not in out, out
    assert proc.returncode == 1, out


@pytest.mark.parametrize(
    'launch_file, argument',
    [
        ('simplefoc_bridge.launch.py', 'activate'),
        ('composed.launch.py', 'activate'),
        ('composed.launch.py', 'bridge'),
    ],
)
def test_a_true_false_argument_with_another_value_stops_the_launch(
    env, tmp_path, launch_file, argument
):
    proc = launch(env, tmp_path, launch_file, f'{argument}:=yes')
    out = finish(proc)
    # launch's own check of the declared choices: the argument and its value, named
    assert f'Argument "{argument}" provided value "yes" is not valid' in out, out
    assert 'process started' not in out, out
    assert proc.returncode == 1, out


# --- the simulated loop: three processes ------------------------------------------------------


def test_a_node_that_fails_at_start_makes_the_launch_exit_1(env, tmp_path):
    bad = params_copy(tmp_path, 'pmsm.yaml', {('/**/controller', 'm'): -0.1})
    proc = launch(env, tmp_path, 'nt_event_control.launch.py', f'params_file:={bad}')
    out = finish(proc)
    # the value is a double: the message says what is wrong with it, its range
    assert "error: parameter 'm': must be in [0.0, 1000.0]" in out, out
    died = out.index('[controller-2]: process has died')
    assert died < out.index("sending signal 'SIGINT' to process[plant"), out  # launch stopped it
    assert 'the controller failed (exit status 2)' in out, out
    assert exits(out) == {'controller': 2, 'observer': 'cleanly', 'plant': 'cleanly'}, out
    assert proc.returncode == 1, out


def test_a_finished_run_in_a_namespace_stops_every_node_with_its_summary(env, tmp_path):
    short = params_copy(tmp_path, 'pmsm.yaml', {('/**', 'duration_s'): 0.05})
    proc = launch(
        env, tmp_path, 'nt_event_control.launch.py', f'params_file:={short}', 'namespace:=motor1'
    )
    out = finish(proc)
    assert exits(out) == {'controller': 'cleanly', 'observer': 'cleanly', 'plant': 'cleanly'}, out
    for name in ('plant', 'observer', 'controller'):
        # the logger name carries the namespace: the argument reached every node
        assert len(re.findall(rf'\[motor1\.{name}\]: {name} summary:', out)) == 1, out
    finished = out.index('[plant-3]: process has finished cleanly')
    assert finished < out.index("sending signal 'SIGINT' to process[observer"), out
    assert proc.returncode == 0, out


@pytest.mark.parametrize('to_nodes', ['SIGINT to the group', 'SIGTERM to each node'])
def test_a_repeated_stop_signal_stops_every_node_once_with_its_summary(env, tmp_path, to_nodes):
    """
    Stop a running launch with two stop signals to each node.

    SIGINT to the process group (every node and ros2 launch, what ``timeout -s INT`` or a
    terminal's Ctrl-C does), or SIGTERM to each node (a supervisor), and then SIGINT to ros2
    launch, which forwards SIGINT to each node once more.  (SIGTERM to ros2 launch itself makes
    launch exit at once and orphan its nodes, by design of launch.)
    """
    # the witness is a third joint_states subscriber: lockstep waits for all three to match
    long_run = params_copy(
        tmp_path, 'pmsm.yaml', {('/**', 'duration_s'): 600.0, ('/**/plant', 'lockstep_peers'): 3}
    )
    dom = Domain({})
    try:
        witness = Witness(dom)
        proc = launch(
            env,
            tmp_path,
            'nt_event_control.launch.py',
            f'params_file:={long_run}',
            domain_id=dom.domain_id,
        )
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
    assert "sending signal 'SIGTERM'" not in out, out  # every node was done within the timeout
    assert proc.returncode == 0, out


# --- the SimpleFOC launches, against the simulated board on a pty -------------------------------


def board_lines(wire_log: str) -> list:
    import json

    try:
        with open(wire_log) as fh:
            return [json.loads(r)['rx'] for r in fh if '"rx"' in r]
    except (OSError, ValueError):
        return []


def run_bridge_launch(env, tmp_path, launch_file, *arguments):
    """
    Start ``launch_file`` beside a simulated board, wait until the board is driven, Ctrl-C.

    The params file says ``port: /dev/nt_no_such_port`` and ``autostart: false`` (and no
    current-sense pulse at configure, whose ``ME1`` is not the activation's): only the
    launch arguments ``port:=<the board's pty>`` and ``activate:=true`` can bring the board up.
    Return (launch output, launch exit code, the lines the board received, its summary).
    """
    link = str(tmp_path / 'ttyFOC')
    wire_log = str(tmp_path / 'wire.jsonl')
    board = board_process(link, wire_log, '--set', 'initial_speed_rpm=0.0', *NO_LOAD)
    changes = {('/**/bridge', k): v for k, v in PATIENT_BRIDGE.items()}
    changes[('/**/bridge', 'port')] = '/dev/nt_no_such_port'
    changes[('/**/bridge', 'autostart')] = False
    # the configure pulse off: its ME1 and test target would read as the activation's
    changes[('/**/bridge', 'current_sense_test_a')] = 0.0
    params = params_copy(tmp_path, 'simplefoc.yaml', changes)
    proc = None
    try:
        proc = launch(
            env,
            tmp_path,
            launch_file,
            f'params_file:={params}',
            f'port:={link}',
            'activate:=true',
            *arguments,
        )
        # active and driven by the controller: the enable, then targets
        driven = wait_for(
            lambda: (
                'ME1' in board_lines(wire_log)
                and any(
                    ln.startswith('M') and ln[1:2] in '-0123456789'
                    for ln in board_lines(wire_log)[board_lines(wire_log).index('ME1'):]
                )
                or proc.poll() is not None
            ),
            timeout_s=HANG_S,
        )
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGINT)  # Ctrl-C in the launch's terminal
        out = finish(proc)
        assert driven, out
    finally:
        if proc is not None and proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
        summary = board.communicate('summary\nquit\n', timeout=HANG_S)[0]
    import json

    summaries = [json.loads(ln) for ln in summary.splitlines() if ln.startswith('{')]
    return out, proc.returncode, board_lines(wire_log), summaries[-1] if summaries else {}


def assert_driven_then_stopped(out, rc, received, board):
    enabled_at = received.index('ME1')  # activate:=true reached the bridge
    assert 'ME1' not in received[enabled_at + 1:], received[-20:]
    after = [ln for ln in received[enabled_at:] if ln != 'ME']  # status polls left out
    assert after[-2:] == ['M0.000', 'ME0'], after[-20:]  # the stop: zero target, disabled
    assert board['enabled'] in (0, False) and float(board['target']) == 0.0, board
    assert 'Traceback' not in out and "sending signal 'SIGTERM'" not in out, out
    assert rc == 0, out


def test_the_bridge_launch_takes_port_activate_and_namespace_over_the_file(env, tmp_path):
    out, rc, received, board = run_bridge_launch(
        env, tmp_path, 'simplefoc_bridge.launch.py', 'namespace:=motor1'
    )
    assert_driven_then_stopped(out, rc, received, board)
    assert exits(out) == {'bridge': 'cleanly', 'observer': 'cleanly', 'controller': 'cleanly'}
    for name in ('bridge', 'observer', 'controller'):
        assert len(re.findall(rf'\[motor1\.{name}\]: {name} summary:', out)) == 1, out


def test_the_composed_launch_takes_port_activate_and_namespace_over_the_file(env, tmp_path):
    out, rc, received, board = run_bridge_launch(
        env, tmp_path, 'composed.launch.py', 'bridge:=true', 'namespace:=motor1'
    )
    assert_driven_then_stopped(out, rc, received, board)
    assert exits(out) == {'composed_bridge': 'cleanly'}, out
    for name in ('bridge', 'observer', 'controller'):
        assert len(re.findall(rf'\[motor1\.{name}\]: {name} summary:', out)) == 1, out


def test_the_bridge_launch_with_a_failing_controller_exits_1(env, tmp_path):
    bad = params_copy(tmp_path, 'simplefoc.yaml', {('/**/controller', 'm'): -0.1})
    proc = launch(env, tmp_path, 'simplefoc_bridge.launch.py', f'params_file:={bad}')
    out = finish(proc)
    assert exits(out) == {'controller': 2, 'observer': 'cleanly', 'bridge': 'cleanly'}, out
    assert 'the controller failed (exit status 2)' in out, out
    assert proc.returncode == 1, out


def test_the_composed_launch_without_the_bridge_exits_1_on_a_bad_parameter(env, tmp_path):
    bad = params_copy(tmp_path, 'pmsm.yaml', {('/**/controller', 'm'): -0.1})
    proc = launch(env, tmp_path, 'composed.launch.py', 'bridge:=false', f'params_file:={bad}')
    out = finish(proc)
    assert "parameter 'm': must be in [0.0, 1000.0]" in out, out
    assert exits(out) == {'composed': 2}, out  # composed, not composed_bridge: bridge:=false
    assert proc.returncode == 1, out
