# SPDX-FileCopyrightText: 2026 nt_event_control maintainers
# SPDX-License-Identifier: Apache-2.0

"""
The simulated board and the bridge as processes, and one stop trial of the bridge.

:func:`board_process`, :func:`bridge_process`, :class:`BoardProcess`: shared by the tests that
run them.  The simulated board stands in for firmware on a microcontroller of its own, which no
load on the host can slow down; so it never runs in a thread of a test process (where it shared
the interpreter lock with rclpy's executor and the bridge's reader, and fell below its 2 kHz line
rate on a loaded machine: the bridge rightly refused it).  It runs as its own process at the
raised priority of a deployed control loop (``LOOP_NICE``, as the liveliness tests'
processes), and so does the bridge and any in-process reader thread of a test
(:func:`raise_thread_priority`).
:func:`stop_trial`: shared by ``test/test_bridge_shutdown.py`` (a few trials) and
``bench/bench_bridge_stop.py`` (many trials, counted).  In a trial, this process holds
a ``u_q_command`` publisher (with its liveliness) and publishes 1.5 V every 10 ms until the board
has received one; then the signals are sent, ``gap_s`` apart, and the bridge must exit.  What is
judged: the bridge's exit code, its log (summary, no traceback), and the board's own account --
its enable state and target at the end, and the lines it received after the last 1.5 V target
(status polls left out), which must be exactly one zero target and one ``ME0``.
"""

from dataclasses import fields
import json
import os
import re
import signal
import subprocess
import sys
import time

from nt_event_control.simplefoc.sim.sketch import README_SKETCH
import pytest
from ros_helpers import udp_only_env


ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
SIMPLEFOC_YAML = os.path.join(ROOT, 'config', 'simplefoc.yaml')
WAIT_S = 60.0  # liveness bound
TARGET = 'M1.500'
# nice value of the board, the bridge and a test's serial reader thread (root may raise it, as
# CI here; otherwise they stay at the caller's): see the module docstring and fault_helpers
LOOP_NICE = -10


def raise_thread_priority() -> int:
    """
    Set the calling thread's nice value to LOOP_NICE if allowed; return the old value.

    Linux keeps nice per thread: threads this one creates afterwards inherit it.
    """
    old = os.getpriority(os.PRIO_PROCESS, 0)
    try:
        os.setpriority(os.PRIO_PROCESS, 0, LOOP_NICE)
    except PermissionError:
        pass
    return old


def restore_thread_priority(old: int) -> None:
    os.setpriority(os.PRIO_PROCESS, 0, old)


def loop_priority() -> None:  # preexec_fn of the bridge and loop processes
    raise_thread_priority()


BOARD_FIFO_PRIORITY = 10


def board_priority() -> None:
    """
    Preexec_fn of the simulated board: real-time FIFO scheduling if allowed, else LOOP_NICE.

    The board stands in for a microcontroller that no host load slows down; at nice -10 it still
    fell to 60 % of its line rate at a load average of 15-20 on 2 cores.  It sleeps between its
    1 ms wake-ups (about 16 % of a core), and the kernel's real-time throttling bounds it anyway.
    """
    try:
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(BOARD_FIFO_PRIORITY))
    except (PermissionError, OSError, AttributeError):
        raise_thread_priority()


@pytest.fixture(autouse=True)
def at_loop_priority():
    """
    Run the test's thread at LOOP_NICE (autouse where imported into a test module).

    The test process plays the observer, controller or command source of a deployed loop; the
    threads and processes it starts (DDS, executor, board, bridge) inherit the priority.
    """
    old = raise_thread_priority()
    yield
    restore_thread_priority(old)


def _env():
    env = dict(os.environ)
    env['PYTHONUNBUFFERED'] = '1'
    env.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    env['PYTHONPATH'] = ROOT + os.pathsep + env.get('PYTHONPATH', '')
    return env


def _received(wire_log):
    try:
        with open(wire_log) as fh:
            return [json.loads(r)['rx'] for r in fh if '"rx"' in r]
    except (OSError, ValueError):
        return []


def wait_for(cond, timeout_s=WAIT_S, poll_s=0.01):
    """Return whether ``cond()`` came true within ``timeout_s`` (a liveness bound)."""
    end = time.monotonic() + timeout_s
    while time.monotonic() < end:
        if cond():
            return True
        time.sleep(poll_s)
    return False


# No load torque on the simulated board.  simplefoc.yaml's load step comes 10 s after the first
# ME1 (the bridge's current-sense test pulse is one) and turns a motor the bridge holds disabled:
# a test that judges the link, not the loop, would then wait on a pulse that needs it at rest.
NO_LOAD = ('--set', 'load_torque_nm=[0.0, 0.0]')


def board_process(link, wire_log, *extra, params_file=SIMPLEFOC_YAML) -> subprocess.Popen:
    """Start ``sim_device`` at ``link`` (stdin/stdout text pipes); return once it is plugged."""
    proc = subprocess.Popen(
        [
            sys.executable,
            '-m',
            'nt_event_control.simplefoc.sim_device',
            '--params-file',
            params_file,
            '--link',
            link,
            '--log',
            wire_log,
            *extra,
        ],
        stdin=subprocess.PIPE,
        stdout=subprocess.PIPE,
        stderr=subprocess.DEVNULL,
        text=True,
        env=_env(),
        preexec_fn=board_priority,
    )
    first = proc.stdout.readline()
    if not first.startswith('plugged '):
        proc.kill()
        raise AssertionError(f'the simulated board did not start: {first!r}')
    return proc


def bridge_process(link, log, *extra, udp_only=False) -> subprocess.Popen:
    """
    Start the bridge on ``link`` (config/simplefoc.yaml, autostart); output to ``log``.

    ``udp_only``: without Fast DDS's shared memory, as doc/faults_and_safety.md recommends for a
    bridge that shares its computer ("A stalled writer"; ``ros_helpers.udp_only_env``).
    """
    return subprocess.Popen(
        [
            sys.executable,
            '-m',
            'nt_event_control.nodes.bridge_node',
            '--ros-args',
            '--params-file',
            SIMPLEFOC_YAML,
            '-p',
            f'bridge:port:={link}',
            '-p',
            'bridge:autostart:=true',  # configure and activate at start (not the default)
            '-p',
            'bridge:configure_attempts:=100',  # a starved simulated board fails the rate check
            *extra,
        ],
        stdout=log,
        stderr=subprocess.STDOUT,
        env=udp_only_env(_env()) if udp_only else _env(),
        preexec_fn=loop_priority,
    )


def sketch_args(sketch) -> list:
    """Return ``--sketch NAME=VALUE`` arguments that make the README sketch into ``sketch``."""
    args = []
    for f in fields(sketch):
        value = getattr(sketch, f.name)
        if value != getattr(README_SKETCH, f.name):
            args += ['--sketch', f'{f.name}={json.dumps(value)}']
    return args


class BoardProcess:
    """
    The simulated board (sim_device) as its own process, with the surface the tests use.

    ``start()``, ``stop()``, ``summary()``, ``reset()``, ``driver_fault()``,
    ``sketch_disable()``, ``link``, ``received()`` (the lines it received, from its wire log).
    ``overrides``: plant parameters (``--set``); ``sketch``: a :class:`Sketch`.
    """

    def __init__(self, params_file, link, overrides=None, log_path=None, sketch=README_SKETCH):
        self.params_file = params_file
        self.link = os.path.abspath(link)
        self.log_path = log_path
        self.args = list(sketch_args(sketch))
        for name, value in (overrides or {}).items():
            self.args += ['--set', f'{name}={json.dumps(value)}']
        self.proc = None
        self.last_summary = None

    def start(self):
        if self.proc is None:
            log = self.log_path or os.devnull
            self.proc = board_process(self.link, log, *self.args, params_file=self.params_file)
        return self

    def _ask(self, word, answer):
        self.proc.stdin.write(word + '\n')
        self.proc.stdin.flush()
        line = self.proc.stdout.readline()  # blocks: the board answers every control line
        if not line.startswith(answer):
            raise AssertionError(f'the simulated board answered {word!r} with {line!r}')
        return line

    def summary(self) -> dict:
        return json.loads(self._ask('summary', '{'))

    def reset(self):
        self._ask('reset', 'ok reset')

    def driver_fault(self):
        self._ask('fault', 'ok fault')

    def sketch_disable(self):
        self._ask('disable', 'ok disable')

    def received(self) -> list:
        """Return the lines the board received, in order (its wire log)."""
        return _received(self.log_path)

    def stop(self):
        """Quit the board; return its last summary (None if it had to be killed)."""
        proc, self.proc = self.proc, None
        if proc is None:
            return self.last_summary
        try:
            stdout, _ = proc.communicate('quit\n', timeout=WAIT_S)
            self.last_summary = json.loads(stdout.strip().splitlines()[-1])
        finally:
            if proc.poll() is None:
                proc.kill()
                proc.wait(WAIT_S)
        return self.last_summary


def stop_trial(directory, signals, gap_s=0.005) -> dict:
    """Run one trial; ``signals``: e.g. ``('SIGINT', 'SIGINT')``.  Return what happened."""
    # ROS only here: the other functions of this module serve ROS-free tests too
    from nt_event_control.nodes.contract import create_command_publisher
    from nt_event_control.nodes.runner import make_executor
    import rclpy
    from std_msgs.msg import Float64MultiArray

    os.makedirs(directory, exist_ok=True)
    link = os.path.join(directory, 'ttyACM0')
    wire_log = os.path.join(directory, 'wire.jsonl')
    # the board's watchdog widened: a trial judges the bridge's own safe stop, which a watchdog
    # trip of a starved bridge (100 ms by default) would come before
    board = board_process(
        link,
        wire_log,
        '--set',
        'initial_speed_rpm=0.0',
        *NO_LOAD,
        '--sketch',
        'watchdog_timeout_ms=60000',
    )
    bridge = None
    out = {'signals': list(signals)}
    try:
        log_path = os.path.join(directory, 'bridge.log')
        with open(log_path, 'w') as log:
            bridge = bridge_process(
                link,
                log,
                '-p',
                'bridge:wait_for_subscribers:=0',
                '-p',
                'bridge:reply_timeout_s:=2.0',  # a starved simulated board answers late
                '-p',
                'bridge:sample_timeout_s:=10.0',
                '-p',
                'bridge:rate_tolerance:=0.5',  # not what a stop trial is about
            )
        context = rclpy.Context()
        rclpy.init(args=[], context=context)
        try:
            node = rclpy.create_node('driver', context=context)
            pub = create_command_publisher(node)
            ex = make_executor(context)
            ex.add_node(node)
            msg = Float64MultiArray()
            msg.data = [1.5]
            deadline = time.monotonic() + WAIT_S
            next_pub = 0.0
            driven = False
            while time.monotonic() < deadline and bridge.poll() is None:
                ex.spin_once(timeout_sec=0.005)
                if time.monotonic() >= next_pub:
                    pub.publish(msg)
                    next_pub = time.monotonic() + 0.01
                    rx = _received(wire_log)
                    enabled_at = rx.index('ME1') if 'ME1' in rx else len(rx)
                    driven = TARGET in rx[enabled_at:]
                    if driven:
                        break
            out['driven'] = driven
            for i, name in enumerate(signals):
                if i:
                    time.sleep(gap_s)
                if bridge.poll() is None:
                    bridge.send_signal(getattr(signal, name))
            # keep the command publisher alive (no liveliness loss) while the bridge stops
            end = time.monotonic() + WAIT_S
            while bridge.poll() is None and time.monotonic() < end:
                ex.spin_once(timeout_sec=0.01)
            node.destroy_node()
        finally:
            rclpy.shutdown(context=context)
        if bridge.poll() is None:
            bridge.kill()
        out['exit_code'] = bridge.wait(WAIT_S)
        text = open(log_path).read()
        found = re.search(r'bridge summary: (.*)', text)
        out['summary'] = (
            dict(kv.split('=', 1) for kv in found.group(1).split(', ')) if found else {}
        )
        out['traceback'] = 'Traceback' in text
        board.stdin.write('quit\n')
        board.stdin.flush()
        stdout, _ = board.communicate(timeout=WAIT_S)
        out['board'] = json.loads(stdout.strip().splitlines()[-1])
    finally:
        for proc in (bridge, board):
            if proc is not None and proc.poll() is None:
                proc.kill()
                proc.wait(WAIT_S)
    rx = _received(wire_log)
    last = max((i for i, ln in enumerate(rx) if ln == TARGET), default=-1)
    after = last + 1
    # no status polls, no keep-alives
    out['after_last_target'] = [ln for ln in rx[after:] if ln not in ('ME', 'W')]
    b = out['board']
    out['safe'] = bool(
        out['driven']
        and b['enabled'] == 0
        and b['target'] == 0.0
        and b['drive'] in ('coasting', 'shorted')
        and out['after_last_target'] == ['M0.000', 'ME0']
    )
    return out
