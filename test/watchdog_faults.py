# SPDX-FileCopyrightText: 2026 nt_event_control maintainers
# SPDX-License-Identifier: Apache-2.0

"""
One trial of a host-side fault against the board's command watchdog (test and bench share it).

A board (the simulated one as its own process, or the real Arduino-FOC firmware's host build,
:mod:`firmware_board`, when the vendor tarballs and a C++ compiler are there) and the bridge's
serial side as a process of its own (:mod:`link_process`).  The bridge configures the board,
enables it and sends 1.5 V; then the fault: ``sigstop`` (the bridge frozen 0.5 s, then
SIGCONT), ``sigkill``, ``gil`` (its main thread holds the interpreter lock 0.5 s in a C call),
``pty`` (the cable pulled for 0.5 s, then plugged back).  What is recorded: the time from the
fault to the board's own trip (its clock, placed on the host's monotonic clock), the board's
state after it (enable, target, applied volts),
and, once the bridge runs again, what it reports (state, fault reason, samples published as if
driven) and whether anything enabled the motor again.
"""

import json
import os
import signal
import subprocess
import sys
import threading
import time

from bridge_helpers import BoardProcess
from bridge_helpers import raise_thread_priority
from bridge_helpers import wait_for
from nt_event_control.simplefoc.sim.sketch import README_SKETCH


ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
SIMPLEFOC_YAML = os.path.join(ROOT, 'config', 'simplefoc.yaml')
FAULTS = ('sigstop', 'sigkill', 'gil', 'pty')
FAULT_S = 0.5  # how long the bridge is away (stopped, held, unplugged)
WAIT_S = 60.0  # liveness bound
TARGET_V = 1.5
# the bridge's timeouts that the faults are not about, widened for a busy host (the watchdog's
# 100 ms is the board's and stays)
LINK_FIFO_PRIORITY = 20  # the bridge as deployed on a shared host: realtime_priority


def link_priority() -> None:
    """Preexec_fn of the link process: SCHED_FIFO if allowed (a deployed bridge), else nice."""
    try:
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(LINK_FIFO_PRIORITY))
    except (PermissionError, OSError):
        raise_thread_priority()


# nor about the current-sense pulse at configure, which waits for the motor to be at rest: after
# a trial it coasts for seconds (J/B = 2.7 s)
LINK_SETS = (
    'reply_timeout_s=2.0',
    'sample_timeout_s=5.0',
    'rate_tolerance=0.5',
    'current_sense_test_a=0.0',
)


def real_board_unavailable():
    """Return why the real-firmware board cannot run (no tarballs, no compiler), or None."""
    from firmware_board import build

    return build.skip_reason()


# the real firmware's sketch with its alignment known (NTEC_ZERO_ELECTRIC_ANGLE): a 2 s boot
# instead of 7.3 s; the watchdog and the loop are the sketch's own
REAL_SKETCH = README_SKETCH.with_values(boot_time_scale=0.1)


def start_board(kind: str, directory: str, watchdog_timeout_ms=None):
    """
    Start the board: 'simulated' or 'real'; returns an object with the BoardProcess surface.

    ``watchdog_timeout_ms``: the sketch's timeout if not the default (WATCHDOG_TIMEOUT_MS).
    """
    link = os.path.join(directory, 'ttyACM0')
    log = os.path.join(directory, 'wire.jsonl')
    if kind == 'real':
        from firmware_board import RealBoardProcess

        why = real_board_unavailable()
        if why:
            raise RuntimeError(f'the real-firmware board is not available: {why}')
        # the motor at rest, no load (the host board applies none unless asked)
        board = RealBoardProcess(
            SIMPLEFOC_YAML,
            link,
            overrides={'initial_speed_rpm': 0.0},
            log_path=log,
            sketch=REAL_SKETCH,
            watchdog_timeout_ms=watchdog_timeout_ms,
        )
        return board.start()  # returns once setup() has returned (its boot trip may follow)
    if kind != 'simulated':
        raise ValueError(f"board must be 'simulated' or 'real', got {kind!r}")
    # no load step: between trials the motor coasts, and a load would spin it backwards
    plant = {'initial_speed_rpm': 0.0, 'load_torque_nm': [0.0, 0.0]}
    sketch = README_SKETCH
    if watchdog_timeout_ms is not None:
        sketch = sketch.with_values(watchdog_timeout_ms=watchdog_timeout_ms)
    return BoardProcess(SIMPLEFOC_YAML, link, overrides=plant, log_path=log, sketch=sketch).start()


def _skipped(summary: dict):
    """Board time a starved board lost: seconds (real host board) or loop periods (simulated)."""
    return summary.get('skipped_s', summary.get('skipped_steps'))


def _tx_dropped(summary: dict):
    """Board output lost because nobody read the port: lines (simulated) or bytes (real)."""
    if 'tx_dropped_lines' in summary:
        return {'tx_dropped_lines': summary['tx_dropped_lines']}
    return {'tx_dropped_bytes': summary['tx_dropped_bytes']}


class LinkProcess:
    """``link_process.py`` with its output read in a thread."""

    def __init__(self, port: str, *sets: str):
        self.proc = subprocess.Popen(
            [
                sys.executable,
                os.path.join(ROOT, 'test', 'link_process.py'),
                SIMPLEFOC_YAML,
                port,
                *LINK_SETS,
                *sets,
            ],
            stdin=subprocess.PIPE,
            stdout=subprocess.PIPE,
            stderr=subprocess.STDOUT,
            text=True,
            env={**os.environ, 'PYTHONPATH': ROOT, 'PYTHONUNBUFFERED': '1'},
            preexec_fn=link_priority,
        )
        self.lines = []
        self.states = []
        self.gil_t = None
        self._reader = threading.Thread(target=self._read, daemon=True)
        self._reader.start()

    def _read(self):
        for line in self.proc.stdout:
            line = line.rstrip('\n')
            self.lines.append(line)
            if line.startswith('state '):
                self.states.append(json.loads(line[6:]))
            elif line.startswith('gil '):
                self.gil_t = float(line[4:])

    def send(self, text: str) -> None:
        self.proc.stdin.write(text + '\n')
        self.proc.stdin.flush()

    def state(self) -> dict:
        n = len(self.states)
        self.send('state')
        if not wait_for(lambda: len(self.states) > n, WAIT_S, 0.002):
            raise AssertionError('the link process did not answer: ' + '\n'.join(self.lines[-20:]))
        return self.states[-1]

    def wait_state(self, pred, timeout_s=WAIT_S) -> bool:
        end = time.monotonic() + timeout_s
        while time.monotonic() < end:
            if pred(self.state()):
                return True
            time.sleep(0.05)
        return False

    def said(self, text: str) -> bool:
        return any(text in ln for ln in self.lines)

    def end(self) -> None:
        if self.proc.poll() is None:
            try:
                self.send('quit')
                self.proc.wait(WAIT_S)
            except (BrokenPipeError, subprocess.TimeoutExpired):
                self.proc.kill()
                self.proc.wait(WAIT_S)
        self._reader.join(WAIT_S)


def _last_unplug(board, default: float) -> float:
    try:
        with open(board.log_path) as fh:
            times = [json.loads(r)['t'] for r in fh if '"unplugged"' in r]
    except (OSError, ValueError, KeyError):
        return default
    return times[-1] if times else default


def _enables(board) -> int:
    return sum(1 for ln in board.received() if ln == 'ME1')


def fault_trial(board, fault: str, fault_s: float = FAULT_S) -> dict:
    """Run one trial on a running board; return what happened (asserts only that it ran)."""
    out = {'fault': fault}
    link = LinkProcess(board.link)
    try:
        assert link.wait_state(lambda s: s['state'] == 'running'), '\n'.join(link.lines[-30:])
        trips0 = board.summary()['watchdog_trips']
        link.send(f'target {TARGET_V}')

        def driven_or_tripped():
            s = board.summary()
            return s['watchdog_trips'] > trips0 or (s['target'] == TARGET_V and s['enabled'])

        assert wait_for(driven_or_tripped)
        time.sleep(0.2)  # running, fed
        before = board.summary()
        out['trips_before'] = before['watchdog_trips']
        # the host stood still longer than the timeout before any fault: its own stall
        out['tripped_before_fault'] = before['enabled'] != 1
        if out['tripped_before_fault']:
            return out
        out['enables_before'] = _enables(board)
        pid = link.proc.pid
        if fault == 'gil':
            link.send(f'gil {fault_s}')  # its time: printed once the lock is released
            t_fault = None
        else:
            t_fault = time.monotonic()
            if fault == 'sigstop':
                os.kill(pid, signal.SIGSTOP)
            elif fault == 'sigkill':
                os.kill(pid, signal.SIGKILL)
            else:
                board._ask('unplug', 'unplugged')
        tripped = wait_for(lambda: board.summary()['watchdog_trips'] > out['trips_before'])
        s = board.summary()
        if fault == 'pty':  # the instant the board pulled its cable (its wire log)
            t_fault = _last_unplug(board, t_fault)
        if fault == 'gil':
            assert wait_for(lambda: link.gil_t is not None)
            t_fault = link.gil_t
        out['tripped'] = tripped
        # on the board's own clock (a starved simulated board runs its loop late, an MCU not)
        clock = s.get('watchdog_trip_clock') or s['watchdog_trip_monotonic']
        out['fault_to_disabled_s'] = clock - t_fault if tripped else None
        out['fault_to_trip_run_s'] = s['watchdog_trip_monotonic'] - t_fault if tripped else None
        if (
            tripped and out['fault_to_disabled_s'] < 0
        ):  # it stalled between the check and the fault
            out['tripped_before_fault'] = True
        out['board_after'] = {
            **{k: s[k] for k in ('enabled', 'target', 'drive', 'applied_voltage_v')},
            **_tx_dropped(s),
        }
        # the board starved between the check and the trip (host board: its firmware's clock
        # did not see that time, so it tripped that much later; simulated: counted as run)
        out['board_skipped'] = _skipped(s) - _skipped(before)
        remaining = fault_s - (time.monotonic() - t_fault)
        if remaining > 0:
            time.sleep(remaining)
        if fault == 'sigstop':
            os.kill(pid, signal.SIGCONT)
        elif fault == 'pty':
            board._ask('plug', 'plugged')
        if fault == 'sigkill':
            link.proc.wait(WAIT_S)
            out['bridge'] = None
        else:
            out['reported'] = link.wait_state(lambda st: st['state'] == 'fault')
            time.sleep(0.3)  # the bridge runs again: nothing may enable the motor
            st = link.state()
            out['bridge'] = {
                k: st[k]
                for k in (
                    'state',
                    'fault_reason',
                    'watchdog_trips',
                    'drive_faults',
                    'driven_in_fault',
                    'write_gap_max_ms',
                    'keepalives_sent',
                )
            }
        end = board.summary()
        out['board_end'] = {'enabled': end['enabled'], 'target': end['target']}
        out['enables_after'] = _enables(board) - out['enables_before']
    finally:
        link.end()
    return out
