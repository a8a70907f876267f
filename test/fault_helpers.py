# SPDX-FileCopyrightText: 2026 nt_event_control maintainers
# SPDX-License-Identifier: Apache-2.0

"""
Helpers for the plant-side fault tests.

A private DDS domain shared by in-process nodes and a controller running as a separate OS
process (``python -m ...controller_node``).
"""

import os
import re
import subprocess
import sys
import time

from conftest import ROOT
import domains
from nt_event_control.nodes.contract import QOS_COMMAND
from nt_event_control.nodes.contract import QOS_MEASUREMENT
from nt_event_control.nodes.contract import TOPIC_COMMAND
from nt_event_control.nodes.contract import TOPIC_MEASUREMENT
from nt_event_control.nodes.runner import make_executor
import rclpy
from ros_helpers import destroy_nodes_of
from ros_helpers import ros_args
from ros_helpers import udp_only_env
from ros_helpers import uses_shared_memory
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray


# The liveliness tests judge time (safe output within the lease), so their processes run at a
# raised priority, as a control loop is deployed: at nice 0 on a machine loaded with busy loops
# (and other jobs), their DDS and executor threads waited past the 0.5 s lease and a live
# controller was taken for a lost one.  Root (CI here) may raise it; otherwise it stays as is.
LOOP_NICE = -10


def raise_priority() -> int:
    """
    Set this thread's nice value to LOOP_NICE if allowed; return the old value.

    Linux keeps nice per thread: threads created afterwards (DDS, executor) inherit it.
    """
    old = os.getpriority(os.PRIO_PROCESS, 0)
    try:
        os.setpriority(os.PRIO_PROCESS, 0, LOOP_NICE)
    except PermissionError:
        pass
    return old


def restore_priority(old: int) -> None:
    os.setpriority(os.PRIO_PROCESS, 0, old)


def _child_priority() -> None:
    try:
        os.nice(LOOP_NICE - os.nice(0))
    except PermissionError:
        pass


def private_domain() -> int:
    """Return a domain id of its own (domains.PRIVATE, this xdist worker's slice, in turn)."""
    return domains.private()


class Domain:
    """
    An rclpy Context on ``domain_id`` initialised with --ros-args, with one executor.

    The --ros-args: ``overrides`` as in ros_helpers, plus raw ``extra`` arguments such as
    ``-p plant:bus_voltage_v:=12.0``.
    """

    def __init__(self, overrides=None, extra=(), domain_id=None):
        self.domain_id = private_domain() if domain_id is None else domain_id
        self.args = ros_args(overrides) + list(extra)
        self.context = rclpy.Context()
        rclpy.init(args=['test'] + self.args, context=self.context, domain_id=self.domain_id)
        self.executor = make_executor(context=self.context)
        self.nodes = []

    def add(self, node):
        self.nodes.append(node)
        self.executor.add_node(node)
        return node

    def spin_for(self, seconds: float) -> None:
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            self.executor.spin_once(timeout_sec=0.01)

    def spin_until(self, cond, timeout: float) -> bool:
        end = time.monotonic() + timeout
        while not cond() and time.monotonic() < end:
            self.executor.spin_once(timeout_sec=0.01)
        return cond()

    def close(self) -> None:
        self.executor.shutdown()
        for n in self.nodes:
            n.destroy_node()
        destroy_nodes_of(self.context)  # any other node made on it (ros_helpers.RosContext)
        rclpy.try_shutdown(context=self.context)


class Witness:
    """
    Independent observer of the loop in this process.

    It records every ``u_q_command`` (value and arrival time) and, per ``joint_states`` sample,
    the applied voltage (effort of entry 1) and arrival time.
    """

    def __init__(self, domain: Domain, fs: float = 20000.0):
        self.fs = fs
        self.node = domain.add(rclpy.create_node('fault_witness', context=domain.context))
        self.commands = []  # (time.monotonic(), u_q)
        self.applied = []  # (time.monotonic(), sample k, applied u_q)
        self.node.create_subscription(
            Float64MultiArray, TOPIC_COMMAND, self._on_command, QOS_COMMAND
        )
        self.node.create_subscription(
            JointState, TOPIC_MEASUREMENT, self._on_measurement, QOS_MEASUREMENT
        )

    def _on_command(self, msg) -> None:
        self.commands.append((time.monotonic(), msg.data[0] if len(msg.data) else float('nan')))

    def _on_measurement(self, msg) -> None:
        ns = msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec
        self.applied.append((time.monotonic(), int(round(ns * self.fs / 1e9)), msg.effort[1]))

    def first_applied_after(self, t0: float, value: float):
        """
        Find the first sample after t0 whose applied u_q == value.

        Return (arrival time, sample), or None.
        """
        for t, k, u in self.applied:
            if t > t0 and u == value:
                return t, k
        return None


class ControllerProcess:
    """
    ``python -m nt_event_control.nodes.controller_node`` from the repository root, on the domain.

    ``udp_only``: Fast DDS without its shared-memory transport (``ros_helpers.udp_only_env``:
    config/fastdds_udp_localhost.xml under ROS_AUTOMATIC_DISCOVERY_RANGE=SYSTEM_DEFAULT; under
    LOCALHOST rmw_fastrtps adds shared memory itself and ignores FASTDDS_BUILTIN_TRANSPORTS), so
    that the plant in this process reaches it over UDP only: a reliable writer's synchronous push
    into the shared-memory port of a frozen or killed process waited 1-3 s (Fast DDS's port health
    check) with the GIL held, and this whole process with it (doc/faults_and_safety.md, "A stalled
    writer"); a SIGKILL also leaves no segments behind in /dev/shm.  :meth:`uses_shared_memory`
    tells whether it took effect.  ``nice``: run it at LOOP_NICE.
    """

    def __init__(
        self, domain: Domain, workdir, name='controller', udp_only=False, script=None, nice=False
    ):
        env = dict(os.environ)
        env.update(
            {
                'ROS_DOMAIN_ID': str(domain.domain_id),
                'ROS_AUTOMATIC_DISCOVERY_RANGE': 'LOCALHOST',
                'ROS_LOG_DIR': os.path.join(str(workdir), 'ros_log'),
                'PYTHONUNBUFFERED': '1',
            }
        )
        if udp_only:
            env = udp_only_env(env)
        self.err_path = os.path.join(str(workdir), f'{name}.err')
        entry = [script] if script else ['-m', 'nt_event_control.nodes.controller_node']
        argv = [sys.executable] + entry + domain.args
        with open(self.err_path, 'wb') as err:
            self.popen = subprocess.Popen(
                argv,
                env=env,
                cwd=ROOT,
                stdout=err,
                stderr=subprocess.STDOUT,
                stdin=subprocess.DEVNULL,
                preexec_fn=_child_priority if nice else None,
            )
        self.pid = self.popen.pid

    def output(self) -> str:
        with open(self.err_path, errors='replace') as fh:
            return fh.read()

    def uses_shared_memory(self) -> bool:
        """Return whether the process has a Fast DDS shared-memory segment or port mapped."""
        return uses_shared_memory(self.pid)

    def triggers_in_summary(self) -> int:
        m = re.search(r'controller summary: .*?triggers=(\d+)', self.output())
        assert m, (
            "the controller logged no 'controller summary: ... triggers=N' line:\n" + self.output()
        )
        return int(m.group(1))

    def stop(self, timeout=10.0) -> int:
        """SIGINT and wait (the node logs its summary); SIGKILL if it does not exit."""
        import signal

        if self.popen.poll() is None:
            self.popen.send_signal(signal.SIGINT)
            try:
                self.popen.wait(timeout=timeout)
            except subprocess.TimeoutExpired:
                self.popen.kill()
                self.popen.wait(timeout=10)
        return self.popen.returncode

    def kill(self) -> None:
        if self.popen.poll() is None:
            self.popen.kill()
            self.popen.wait(timeout=10)
