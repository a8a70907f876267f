# SPDX-FileCopyrightText: 2026 nt_event_control maintainers
# SPDX-License-Identifier: Apache-2.0

"""
The colcon install layout, end to end: plant, observer and controller as three OS processes.

Runs the *installed* console scripts (``lib/nt_event_control/{plant,observer,controller}``;
and again with observer and controller as the one ``composed`` process)
with the *installed* configuration (``share/nt_event_control/config/pmsm.yaml``) on a
private DDS domain, counts ``u_q_command`` with an independent subscriber in this
process, and checks that every trigger the controller counted reached the plant and
the counter exactly once.

The install prefix comes from ``NT_INSTALL_PREFIX`` (``scripts/run_tests.sh`` sets it
to ``.colcon/install`` after its colcon build) or, under ``colcon test``, from the workspace's
install of this package on the ament index (:func:`install_prefix`); without either the test is
skipped.
"""

import glob
import os
import re
import signal
import subprocess
import sys
import time

import domains
import pytest
import rclpy
from rclpy.duration import Duration
from rclpy.executors import SingleThreadedExecutor
from rclpy.qos import DurabilityPolicy
from rclpy.qos import HistoryPolicy
from rclpy.qos import LivelinessPolicy
from rclpy.qos import QoSProfile
from rclpy.qos import ReliabilityPolicy
from std_msgs.msg import Float64MultiArray


PKG = 'nt_event_control'
EXECUTABLES = ('plant', 'observer', 'controller', 'composed')
TOPIC_COMMAND = 'u_q_command'
# The topic contract's QoS for u_q_command, spelled out (checked against the package below).
QOS_COMMAND = QoSProfile(
    history=HistoryPolicy.KEEP_LAST,
    depth=1000,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.VOLATILE,
    liveliness=LivelinessPolicy.MANUAL_BY_TOPIC,
    liveliness_lease_duration=Duration(seconds=0.25),
)
DURATION_S = 0.1
EXPECTED_SAMPLES = 2001  # round(0.1 s * 20 kHz) + 1
TIMEOUT_S = 120.0


def install_prefix() -> str:
    """
    Return the colcon install base of this checkout, or skip.

    ``NT_INSTALL_PREFIX`` names it (``scripts/run_tests.sh``); else, under ``colcon test``, the
    workspace's install of this package is on the ament index (``AMENT_PREFIX_PATH``), in
    colcon's default isolated layout (``<base>/nt_event_control``), with this checkout's
    package.xml (not another install of the package).
    """
    prefix = os.environ.get('NT_INSTALL_PREFIX')
    if prefix:
        return prefix
    found = _indexed_install()
    if found is None:
        pytest.skip(
            'NT_INSTALL_PREFIX is not set (scripts/run_tests.sh sets it after its colcon build) '
            'and no colcon install of this checkout is on AMENT_PREFIX_PATH (colcon test puts '
            "the workspace's there)"
        )
    return found


def _indexed_install():
    root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    with open(os.path.join(root, 'package.xml'), 'rb') as fh:
        ours = fh.read()
    for path in os.environ.get('AMENT_PREFIX_PATH', '').split(os.pathsep):
        marker = os.path.join(path, 'share', 'ament_index', 'resource_index', 'packages', PKG)
        isolated = os.path.basename(os.path.normpath(path)) == PKG  # colcon's default layout
        if not path or not isolated or not os.path.isfile(marker):
            continue
        try:
            with open(os.path.join(path, 'share', PKG, 'package.xml'), 'rb') as fh:
                if fh.read() == ours:
                    return os.path.dirname(os.path.normpath(path))
        except OSError:
            continue
    return None


def installed_paths(prefix: str) -> tuple[dict, str, str]:
    """
    Return ({name: executable}, params file, site-packages) of the install.

    Fails if anything is missing.
    """
    pkg_prefix = os.path.join(prefix, PKG)
    exes = {name: os.path.join(pkg_prefix, 'lib', PKG, name) for name in EXECUTABLES}
    missing = [path for path in exes.values() if not os.access(path, os.X_OK)]
    params = os.path.join(pkg_prefix, 'share', PKG, 'config', 'pmsm.yaml')
    if not os.path.isfile(params):
        missing.append(params)
    site = glob.glob(os.path.join(pkg_prefix, 'lib', 'python3*', 'site-packages'))
    if not site:
        missing.append(os.path.join(pkg_prefix, 'lib', 'python3.*', 'site-packages'))
    if missing:
        pytest.fail(f'colcon install under {prefix} is incomplete, missing: ' + ', '.join(missing))
    return exes, params, site[0]


def child_env(domain_id: int, site_packages: str, pkg_prefix: str, log_dir: str) -> dict:
    """
    Environment of the node processes.

    Private domain, loopback discovery, the install on the paths.

    The console scripts' shebang is the venv python; its ros_wheels_bootstrapper re-execs it
    once with LD_LIBRARY_PATH set to *that* venv's ROS libraries unless the guard variable is
    set.  This (pytest) interpreter may come from another venv whose bootstrapper already set
    the guard and its own library path, so both are dropped here.
    """
    env = dict(os.environ)
    env.pop('_ROS_WHEELS_BOOTSTRAP_COMPLETE', None)
    own = os.path.realpath(sys.prefix) + os.sep
    ld = [
        p
        for p in env.get('LD_LIBRARY_PATH', '').split(os.pathsep)
        if p and not os.path.realpath(p).startswith(own)
    ]
    if ld:
        env['LD_LIBRARY_PATH'] = os.pathsep.join(ld)
    else:
        env.pop('LD_LIBRARY_PATH', None)
    env['PYTHONPATH'] = os.pathsep.join(
        [site_packages] + [p for p in [env.get('PYTHONPATH')] if p]
    )
    env['AMENT_PREFIX_PATH'] = os.pathsep.join(
        [pkg_prefix] + [p for p in [env.get('AMENT_PREFIX_PATH')] if p]
    )
    env.update(
        {
            'ROS_DOMAIN_ID': str(domain_id),
            'ROS_AUTOMATIC_DISCOVERY_RANGE': 'LOCALHOST',
            'ROS_LOG_DIR': log_dir,
            'PYTHONUNBUFFERED': '1',
        }
    )
    return env


class Proc:
    """One node process with its stdout/stderr captured to files."""

    def __init__(self, name, argv, env, workdir):
        self.name = name
        self.out_path = os.path.join(workdir, f'{name}.out')
        self.err_path = os.path.join(workdir, f'{name}.err')
        with open(self.out_path, 'wb') as out, open(self.err_path, 'wb') as err:
            self.popen = subprocess.Popen(
                argv, env=env, cwd=workdir, stdout=out, stderr=err, stdin=subprocess.DEVNULL
            )

    def output(self) -> str:
        """Stdout and stderr together (rclpy logs to stderr by default)."""
        text = []
        for path in (self.out_path, self.err_path):
            with open(path, errors='replace') as fh:
                text.append(fh.read())
        return '\n'.join(text)

    def kill(self) -> None:
        if self.popen.poll() is None:
            self.popen.kill()
            self.popen.wait(timeout=10)


class CommandCounter:
    """Independent u_q_command subscriber on its own rclpy Context in this process."""

    def __init__(self, domain_id: int):
        self.count = 0
        self.context = rclpy.Context()
        rclpy.init(args=['command_counter'], context=self.context, domain_id=domain_id)
        self.node = rclpy.create_node('independent_command_counter', context=self.context)
        self.sub = self.node.create_subscription(
            Float64MultiArray, TOPIC_COMMAND, self._on_command, QOS_COMMAND
        )
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)

    def _on_command(self, _msg) -> None:
        self.count += 1

    def spin_for(self, seconds: float) -> None:
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            self.executor.spin_once(timeout_sec=0.02)

    def close(self) -> None:
        self.executor.shutdown()
        self.node.destroy_node()
        rclpy.try_shutdown(context=self.context)


def spin_until(counter: CommandCounter, done, deadline: float, what: str) -> None:
    """Spin the counter until done() or the deadline (then fail naming what was awaited)."""
    while not done():
        if time.monotonic() > deadline:
            pytest.fail(f'timed out waiting for {what}')
        counter.spin_for(0.05)


def parse_plant_summary(text: str) -> dict:
    m = re.search(r'plant summary: (.*)', text)
    assert m, "the plant logged no 'plant summary:' line"
    return dict(item.split('=', 1) for item in m.group(1).strip().split(', '))


def parse_controller_summary(text: str) -> dict:
    m = re.search(r'controller summary: samples_total=(\d+), triggers=(\d+)', text)
    assert m, "the controller logged no 'controller summary: samples_total=..., triggers=...' line"
    return {'samples': int(m.group(1)), 'triggers': int(m.group(2))}


@pytest.mark.parametrize('composed', [False, True], ids=['three_processes', 'composed'])
def test_installed_nodes_as_three_processes_close_the_loop(composed, tmp_path, monkeypatch):
    prefix = install_prefix()
    exes, params, site = installed_paths(prefix)
    from nt_event_control.nodes import contract

    assert QOS_COMMAND == contract.QOS_COMMAND and TOPIC_COMMAND == contract.TOPIC_COMMAND

    domain_id = domains.installed()  # this xdist worker's slice of 100-200
    monkeypatch.setenv('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')  # read by rcl at init
    env = child_env(domain_id, site, os.path.join(prefix, PKG), str(tmp_path / 'ros_log'))
    base = ['--ros-args', '--params-file', params, '-p', f'duration_s:={DURATION_S}']
    sim_time = ['-p', 'use_sim_time:=true']
    deadline = time.monotonic() + TIMEOUT_S

    counter = CommandCounter(domain_id)
    procs = {}
    try:
        # a reference step at 50 ms fires a burst of consecutive triggers across the process
        # boundary
        burst = [
            '-p',
            'controller:reference_times_s:=[0.0,0.05]',
            '-p',
            'controller:reference_speed_rpm:=[500.0,1500.0]',
        ]
        # composed: one process, the nodes' own parameters as -p node:name:=value
        loop = ('composed',) if composed else ('observer', 'controller')
        for name in loop:
            procs[name] = Proc(
                name,
                [exes[name]] + base + sim_time + (burst if name != 'observer' else []),
                env,
                str(tmp_path),
            )
        # The counter must be matched before the first command: the topic is volatile.
        spin_until(
            counter,
            lambda: counter.sub.get_publisher_count() >= 1,
            deadline,
            "the controller's u_q_command publisher to match the counter",
        )
        procs['plant'] = Proc('plant', [exes['plant']] + base, env, str(tmp_path))
        plant = procs['plant'].popen
        spin_until(
            counter, lambda: plant.poll() is not None, deadline, 'the plant to finish its run'
        )
        # the counter takes the last commands (the plant has received them all before it ends)
        received = int(parse_plant_summary(procs['plant'].output())['commands_received'])
        spin_until(
            counter,
            lambda: counter.count >= received,
            deadline,
            f'the independent counter to see the {received} commands the plant received',
        )
        for name in loop:
            procs[name].popen.send_signal(signal.SIGINT)
        for name in loop:
            procs[name].popen.wait(timeout=max(1.0, deadline - time.monotonic()))

        assert plant.returncode == 0, f'plant exited with {plant.returncode}'
        for name in loop:
            assert procs[name].popen.returncode == 0, (
                f'{name} exited with {procs[name].popen.returncode} on SIGINT'
            )
        ps = parse_plant_summary(procs['plant'].output())
        cs = parse_controller_summary(procs[loop[-1]].output())
        assert int(ps['samples']) == EXPECTED_SAMPLES
        assert cs['samples'] == EXPECTED_SAMPLES
        triggers = cs['triggers']
        assert triggers > 0
        assert (
            int(ps['commands_received'])
            == int(ps['controller_triggers'])
            == triggers
            == counter.count
        ), f'plant {ps}, controller {cs}, independent counter {counter.count}'
    finally:
        for proc in procs.values():
            proc.kill()
        counter.close()
        for name, proc in procs.items():
            print(f'----- {name} (exit {proc.popen.returncode}) -----\n{proc.output()}')
