# SPDX-FileCopyrightText: 2026 nt_event_control maintainers
# SPDX-License-Identifier: Apache-2.0

"""
Real-time options (nodes/realtime.py): checked parameters, applied in a node process, refusals.

The process tests run the ``observer`` executable (``python -m ...observer_node``; it spins
waiting for joint_states) and read its threads from /proc: the policy, priority and CPUs of every
thread, the locked memory.  A refusal is a real one from the kernel: the same node started
without CAP_SYS_NICE and CAP_IPC_LOCK (``setpriv``, as root; a non-root user has neither, and
RLIMIT_RTPRIO is usually 0).
"""

import os
import re
import shutil
import signal
import subprocess
import sys
import time

from conftest import ROOT
import domains
from nt_event_control.nodes.parameters import StartupError
from nt_event_control.nodes.plant_node import PlantNode
from nt_event_control.nodes.realtime import AFFINITY
from nt_event_control.nodes.realtime import check
from nt_event_control.nodes.realtime import LOCK_MEMORY
from nt_event_control.nodes.realtime import merged
from nt_event_control.nodes.realtime import PRIORITY
from nt_event_control.nodes.realtime import RealtimeSettings
import pytest
from ros_helpers import RosContext


START_S = 120.0  # hang guard: the node's start (a busy machine, cold caches)
PRIO = 11
DROP_CAPS = ['--inh-caps=-sys_nice,-ipc_lock', '--bounding-set=-sys_nice,-ipc_lock']


# ---- parameters ----------------------------------------------------------------------------
@pytest.mark.parametrize(
    'args,name',
    [
        ((100, [], False), PRIORITY),
        ((-1, [], False), PRIORITY),
        (('80', [], False), PRIORITY),
        ((True, [], False), PRIORITY),
        ((0, [-1], False), AFFINITY),
        ((0, [0, 0], False), AFFINITY),
        ((0, [1.0], False), AFFINITY),
        ((0, [4096], False), AFFINITY),
        ((0, [], 'yes'), LOCK_MEMORY),
    ],
)
def test_bad_values_name_their_parameter(args, name):
    with pytest.raises(StartupError) as ei:
        check(*args)
    assert str(ei.value).startswith(f"parameter '{name}'") and '\n' not in str(ei.value)


def test_good_values_and_off():
    s = check(80, [1, 0], True)
    assert s == RealtimeSettings(80, (0, 1), True) and not s.off
    assert check(0, [], False).off


@pytest.mark.parametrize(
    'extra,name',
    [
        (['-p', 'plant:realtime_priority:=120'], PRIORITY),
        (['-p', 'plant:realtime_priority:=fast'], PRIORITY),
        (['-p', 'plant:cpu_affinity:=[-1]'], AFFINITY),
        (['-p', "plant:cpu_affinity:=['a']"], AFFINITY),
        (['-p', 'plant:lock_memory:=3'], LOCK_MEMORY),
    ],
)
def test_a_node_refuses_a_bad_value_at_start_naming_it(extra, name):
    ctx_args = RosContext({'duration_s': 0.01})
    ctx_args.args += extra
    with ctx_args as ctx:
        with pytest.raises(StartupError) as ei:
            PlantNode(context=ctx)
    assert str(ei.value).startswith(f"parameter '{name}'") and '\n' not in str(ei.value)


def test_a_node_declares_them_read_only_and_off_by_default():
    with RosContext({'duration_s': 0.01}) as ctx:
        plant = PlantNode(context=ctx)
        assert plant.realtime.off
        for name in (PRIORITY, AFFINITY, LOCK_MEMORY):
            assert plant.describe_parameter(name).read_only, name
        plant.destroy_node()


def test_a_composed_process_takes_the_highest_priority_first_cpus_any_lock():
    got = merged(
        [RealtimeSettings(), RealtimeSettings(20, (1,), False), RealtimeSettings(50, (0,), True)]
    )
    assert got == RealtimeSettings(50, (1,), True)
    assert merged([None, RealtimeSettings()]).off


# ---- a node process ------------------------------------------------------------------------
def _fifo_permitted() -> bool:
    code = 'import os; os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(%d))' % PRIO
    return subprocess.run([sys.executable, '-c', code], capture_output=True).returncode == 0


class ObserverProcess:
    """The observer executable (or ``module``) with ``-p`` options, its log in ``tmp_path``."""

    def __init__(self, tmp_path, extra, prefix=(), module='observer_node'):
        env = dict(os.environ)
        env.update(
            {
                'ROS_DOMAIN_ID': str(domains.private()),  # this xdist worker's own
                'ROS_AUTOMATIC_DISCOVERY_RANGE': 'LOCALHOST',
                'ROS_LOG_DIR': str(tmp_path / 'ros_log'),
                'PYTHONUNBUFFERED': '1',
            }
        )
        self.log = tmp_path / 'observer.log'
        argv = list(prefix) + [sys.executable, '-m', f'nt_event_control.nodes.{module}']
        with open(self.log, 'wb') as out:
            self.popen = subprocess.Popen(
                argv + ['--ros-args'] + list(extra),
                env=env,
                cwd=ROOT,
                stdout=out,
                stderr=subprocess.STDOUT,
                stdin=subprocess.DEVNULL,
            )

    def text(self) -> str:
        return self.log.read_text(errors='replace')

    def wait_for(self, pattern: str) -> bool:
        end = time.monotonic() + START_S  # a hang guard only
        while time.monotonic() < end and self.popen.poll() is None:
            if re.search(pattern, self.text()):
                return True
            time.sleep(0.1)
        return bool(re.search(pattern, self.text()))

    def threads(self) -> list:
        return [int(t) for t in os.listdir(f'/proc/{self.popen.pid}/task')]

    def status(self, key: str) -> int:
        with open(f'/proc/{self.popen.pid}/status') as f:
            for line in f:
                if line.startswith(key + ':'):
                    return int(line.split()[1])
        raise KeyError(key)

    def stop(self) -> int:
        if self.popen.poll() is None:
            self.popen.send_signal(signal.SIGINT)
            try:
                self.popen.wait(timeout=30)
            except subprocess.TimeoutExpired:
                self.popen.kill()
                self.popen.wait(timeout=10)
        return self.popen.returncode


RT_ARGS = [
    '-p',
    f'realtime_priority:={PRIO}',
    '-p',
    'cpu_affinity:=[0]',
    '-p',
    'lock_memory:=true',
]


@pytest.mark.skipif(not sys.platform.startswith('linux'), reason='SCHED_FIFO: Linux')
@pytest.mark.parametrize('module', ['observer_node', 'composed'])
def test_the_options_are_applied_to_every_thread_of_a_node_process(tmp_path, module):
    if not _fifo_permitted():
        pytest.skip('SCHED_FIFO is not permitted to this user here (the refusal test covers it)')
    proc = ObserverProcess(tmp_path, RT_ARGS, module=module)
    try:
        assert proc.wait_for(r'real-time options: SCHED_FIFO priority'), proc.text()
        tids = proc.threads()
        assert len(tids) > 3  # the executor's and Fast DDS's threads
        for tid in tids:
            assert os.sched_getscheduler(tid) == os.SCHED_FIFO, tid
            assert os.sched_getparam(tid).sched_priority == PRIO, tid
            assert os.sched_getaffinity(tid) == {0}, tid
        assert proc.status('VmLck') > 0
        assert 'WARN' not in proc.text()
    finally:
        rc = proc.stop()
    assert rc == 0, proc.text()


def _refusing_prefix():
    """Return a command prefix under which SCHED_FIFO and mlockall are refused, or None."""
    if os.geteuid() == 0:
        return ['setpriv'] + DROP_CAPS if shutil.which('setpriv') else None
    return [] if not _fifo_permitted() else None


@pytest.mark.skipif(not sys.platform.startswith('linux'), reason='SCHED_FIFO: Linux')
def test_a_refusal_is_one_warning_naming_the_parameter_not_a_failure(tmp_path):
    prefix = _refusing_prefix()
    if prefix is None:
        pytest.skip('no way to be refused here (root without setpriv, or a permitted user)')
    extra = RT_ARGS[:2] + ['-p', 'cpu_affinity:=[0,1023]'] + RT_ARGS[4:]
    proc = ObserverProcess(tmp_path, extra, prefix)
    try:
        assert proc.wait_for(r"parameter 'lock_memory'"), proc.text()
        text = proc.text()
        warnings = [line for line in text.splitlines() if 'WARN' in line]
        assert len(warnings) == 3, text
        assert "parameter 'cpu_affinity': CPU(s) [1023] not available" in warnings[0]
        assert "parameter 'realtime_priority': SCHED_FIFO priority 11 not permitted" in warnings[1]
        assert 'EPERM' in warnings[1] and 'normal policy' in warnings[1]
        assert "parameter 'lock_memory': not locked" in warnings[2]
        assert 'real-time options' not in text  # nothing was applied
        for tid in proc.threads():
            assert os.sched_getscheduler(tid) == os.SCHED_OTHER, tid
        assert proc.status('VmLck') == 0
        assert proc.popen.poll() is None  # it runs on
    finally:
        rc = proc.stop()
    assert rc == 0, proc.text()
