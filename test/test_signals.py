# SPDX-FileCopyrightText: 2026 nt_event_control maintainers
# SPDX-License-Identifier: Apache-2.0

"""
Stop signals: repeated SIGINT / SIGTERM never raise into a node and every node exits 0.

``ros2 launch`` without a terminal forwards SIGINT to each child that may already have received
it through its process group, so a node can get two (or more) stop signals in quick succession.
The runner (``nodes/runner.py``) turns each into a stop request; these tests check that

* with a probe node held inside one phase (being built, inside an executor callback, in
  ``on_exit``, in ``destroy_node``, after ``run_node`` returned), SIGINT+SIGINT or
  SIGTERM+SIGINT sent then raise nothing there, every later phase still runs once, and the
  process exits 0 (from ``on_exit`` on these are the second and third signal: a first SIGINT
  started the stop), and once ``run_node`` has returned the stop signals are ignored;
* the real observer, controller and plant processes, in a running loop, exit 0 with their
  one summary line and no traceback on SIGINT+SIGINT (delivered one by one, and back to back),
  SIGTERM+SIGINT, SIGTERM alone and three SIGINTs (a single SIGINT:
  ``test_installed_processes.py``).

Each signal is sent only after the previous one was delivered (``/proc/PID/status`` shows no
pending signal; two identical signals still pending would merge into one), except in the
``back_to_back`` cases, which send them without waiting, as a process group and a launcher do.
The verdicts are exit status and output; no duration is judged.
"""

import os
import queue
import signal
import subprocess
import sys
import threading
import time

from conftest import ROOT
from fault_helpers import Domain
from fault_helpers import Witness
import pytest


HERE = os.path.dirname(os.path.abspath(__file__))
PROBE = os.path.join(HERE, 'stop_probe.py')
PHASES = ('build', 'callback', 'on_exit', 'destroy', 'finalize')
WAIT_S = 180.0  # how long a test waits for a process to reach a state before it fails (a hang)


def wait_delivered(pid: int, sig: int) -> None:
    """Wait until ``sig`` is no longer pending for ``pid`` (its handler has been entered)."""
    bit = 1 << (sig - 1)
    deadline = time.monotonic() + WAIT_S
    while time.monotonic() < deadline:
        try:
            with open(f'/proc/{pid}/status') as fh:
                fields = dict(line.split(':', 1) for line in fh if ':' in line)
        except FileNotFoundError:
            return  # already gone
        pending = int(fields['ShdPnd'], 16) | int(fields['SigPnd'], 16)
        if not pending & bit:
            return
        time.sleep(0.005)
    pytest.fail(f'signal {sig} still pending for pid {pid} after {WAIT_S} s')


def send(proc, signals, back_to_back=False) -> None:
    for sig in signals:
        proc.send_signal(sig)
        if not back_to_back:
            wait_delivered(proc.pid, sig)


class Lines:
    """The probe's stdout, read by a thread, so that waiting for a line can time out."""

    def __init__(self, stream):
        self.seen = []
        self._queue = queue.Queue()
        threading.Thread(target=self._read, args=(stream,), daemon=True).start()

    def _read(self, stream) -> None:
        for line in stream:
            self._queue.put(line)
        self._queue.put(None)

    def until(self, marker: str) -> None:
        """Wait for the line ``marker``; fail if the probe ends or WAIT_S passes first."""
        deadline = time.monotonic() + WAIT_S
        while True:
            try:
                line = self._queue.get(timeout=max(0.0, deadline - time.monotonic()))
            except queue.Empty:
                pytest.fail(f'no {marker!r} within {WAIT_S} s:\n' + self.text())
            if line is None:
                pytest.fail(f'probe ended before {marker!r}:\n' + self.text())
            self.seen.append(line)
            if line.strip() == marker:
                return

    def rest(self) -> str:
        """Everything up to the end of the stream."""
        while True:
            line = self._queue.get(timeout=WAIT_S)
            if line is None:
                return self.text()
            self.seen.append(line)

    def text(self) -> str:
        return ''.join(self.seen)


SEQUENCES = {
    'SIGINT+SIGINT': (signal.SIGINT, signal.SIGINT),
    'SIGTERM+SIGINT': (signal.SIGTERM, signal.SIGINT),
}


@pytest.mark.parametrize('where', PHASES)
@pytest.mark.parametrize('sequence', list(SEQUENCES))
def test_signals_in_any_phase_raise_nothing_and_every_later_phase_runs_once(where, sequence):
    env = dict(os.environ, PYTHONUNBUFFERED='1', ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST')
    proc = subprocess.Popen(
        [sys.executable, PROBE, where],
        cwd=ROOT,
        env=env,
        stdin=subprocess.PIPE,
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
    )
    lines = Lines(proc.stdout)
    try:
        if where in ('on_exit', 'destroy', 'finalize'):
            lines.until('callback: done')  # spinning; a first SIGINT starts the stop
            send(proc, [signal.SIGINT])
        lines.until(f'{where}: blocked')
        send(proc, SEQUENCES[sequence])
        proc.stdin.write('go\n')
        proc.stdin.flush()
        proc.wait(timeout=WAIT_S)
        text = lines.rest()
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert proc.returncode == 0, f'exit {proc.returncode}:\n{text}'
    assert 'interrupted' not in text and 'Traceback' not in text, text
    assert f'{where}: done' in text
    # the stop is requested, not forced: every phase after the blocked one runs, once
    after = [name for i, name in enumerate(PHASES) if i > PHASES.index(where)]
    for name in after:
        if name == 'callback':
            continue  # stopped while being built: it never spins, so no callback runs
        assert text.count(f'{name}: done') == 1, text
    assert text.count('stop_probe summary:') == 1, text
    # from run_node's return on, a late stop signal cannot kill the process (finalization would
    # restore their default action to Python-set handlers)
    assert 'finalize: stop signals ignored: True' in text, text
    if where == 'build':
        assert 'ticks=0' in text and 'callback:' not in text


# ---- the real nodes in a running loop -----------------------------------------------------------

# never finishes during the test (it is stopped by the signals); the witness is a third subscriber
# of joint_states, and lockstep starts only when observer, controller and witness are all matched
# (with 2 the plant could start before the observer matched, which then missed sample 0: a stall)
LOOP = {'duration_s': 100.0, 'lockstep_peers': 3}
PACED = {'time_mode': 'paced', 'real_time_factor': 0.05}
# (signals, back to back, time mode): lockstep is the launch default, where a stop can fall
# between a command and its sample's lockstep/decided message
NODE_CASES = {
    'SIGINT+SIGINT back to back': ((signal.SIGINT, signal.SIGINT), True, {}),
    'SIGINT+SIGINT back to back, paced': ((signal.SIGINT, signal.SIGINT), True, PACED),
    'SIGINT+SIGINT': ((signal.SIGINT, signal.SIGINT), False, {}),
    'SIGTERM+SIGINT': ((signal.SIGTERM, signal.SIGINT), False, {}),
    'SIGTERM': ((signal.SIGTERM,), False, {}),
    'SIGINT x3': ((signal.SIGINT,) * 3, False, {}),
}


def start_node(name: str, dom: Domain, workdir) -> subprocess.Popen:
    env = dict(
        os.environ,
        ROS_DOMAIN_ID=str(dom.domain_id),
        ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST',
        ROS_LOG_DIR=os.path.join(str(workdir), 'ros_log'),
        PYTHONUNBUFFERED='1',
    )
    module = f'nt_event_control.nodes.{name}_node'
    err = open(os.path.join(str(workdir), f'{name}.log'), 'wb')
    with err:
        return subprocess.Popen(
            [sys.executable, '-m', module] + dom.args,
            cwd=ROOT,
            env=env,
            stdout=err,
            stderr=subprocess.STDOUT,
            stdin=subprocess.DEVNULL,
        )


@pytest.mark.parametrize('case', list(NODE_CASES))
def test_loop_nodes_exit_0_with_their_summary_on_repeated_stop_signals(case, tmp_path):
    signals, back_to_back, mode = NODE_CASES[case]
    dom = Domain(dict(LOOP, **mode))
    witness = Witness(dom)
    procs = {}
    try:
        for name in ('observer', 'controller', 'plant'):
            procs[name] = start_node(name, dom, tmp_path)
        # running: samples flow and the controller has sent commands (the loop is closed)
        if not dom.spin_until(
            lambda: len(witness.applied) > 100 and len(witness.commands) > 0, timeout=WAIT_S
        ):
            logs = {n: (tmp_path / f'{n}.log').read_text(errors='replace') for n in procs}
            codes = {n: p.poll() for n, p in procs.items()}
            pytest.fail(
                f'the loop did not start within {WAIT_S} s (samples seen '
                f'{len(witness.applied)}, commands {len(witness.commands)}, exit codes '
                f'{codes}):\n' + '\n'.join(f'--- {n}\n{text}' for n, text in logs.items())
            )
        for proc in procs.values():  # the same sequence to each, as a launcher does
            send(proc, signals, back_to_back)
        for proc in procs.values():
            proc.wait(timeout=WAIT_S)
    finally:
        for proc in procs.values():
            if proc.poll() is None:
                proc.kill()
                proc.wait()
        dom.close()
    for name, proc in procs.items():
        with open(tmp_path / f'{name}.log', errors='replace') as fh:
            text = fh.read()
        assert proc.returncode == 0, f'{name} exited {proc.returncode} on {case}:\n{text}'
        assert text.count(f'{name} summary:') == 1, f'{name}: no single summary line:\n{text}'
        for bad in ('Traceback', 'KeyboardInterrupt', 'Exception', 'FATAL'):
            assert bad not in text, f'{name} on {case}:\n{text}'


@pytest.mark.parametrize('name', ['plant', 'observer', 'controller'])
def test_a_stop_signal_while_the_executable_imports_is_a_request(name, tmp_path):
    """
    The console script's entry point (nodes/entry.py), SIGINT between its handler and the import.

    As when a launch is stopped while its nodes start: the node is built, stopped at once, and
    exits 0 with its summary (before, the import raised KeyboardInterrupt: -2, no summary).
    """
    code = (
        'import os, signal\n'
        'from nt_event_control.nodes import entry\n'
        'entry.before_import = lambda: os.kill(os.getpid(), signal.SIGINT)\n'
        f'raise SystemExit(entry.{name}())\n'
    )
    params = os.path.join(ROOT, 'config', 'pmsm.yaml')
    env = dict(os.environ, PYTHONPATH=ROOT + os.pathsep + os.environ.get('PYTHONPATH', ''))
    proc = subprocess.run(
        [sys.executable, '-c', code, '--ros-args', '--params-file', params],
        env=env,
        capture_output=True,
        text=True,
        timeout=WAIT_S * 6,  # a hang guard only
    )
    text = proc.stdout + proc.stderr
    assert proc.returncode == 0, text
    assert text.count(f'{name} summary:') == 1, text
    assert 'KeyboardInterrupt' not in text and 'Traceback' not in text, text


TEARDOWN_HANG = r"""
import ctypes, sys
from nt_event_control.nodes import runner
print('summary', flush=True)
runner._exit_if_teardown_hangs(0)
# a native call that blocks holding the interpreter lock (PyDLL does not release it): the
# runner's Python timer cannot run, as when rclpy's teardown stood still in Fast DDS
ctypes.PyDLL(None).sleep(60)
print('not reached', flush=True)
"""


def test_a_teardown_blocked_in_native_code_still_ends_the_process_with_its_stack():
    from nt_event_control.nodes import runner

    proc = subprocess.run(
        [sys.executable, '-c', TEARDOWN_HANG],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=WAIT_S,  # a hang guard; without the backstop the process sleeps 60 s
        env=dict(os.environ, PYTHONPATH=ROOT + os.pathsep + os.environ.get('PYTHONPATH', '')),
    )
    # faulthandler's native watchdog: every thread's stack on stderr, exit status 1, and the
    # Python timer's line never printed (it could not run)
    assert proc.returncode == 1, (proc.returncode, proc.stderr)
    assert 'not reached' not in proc.stdout
    assert 'Timeout (0:00:0' in proc.stderr and 'File "<string>"' in proc.stderr, proc.stderr
    assert 'teardown took more than' not in proc.stderr
    assert runner.TEARDOWN_S + runner.TEARDOWN_BACKSTOP_S < 5.0  # inside launch's sigterm_timeout
