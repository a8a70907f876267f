# SPDX-FileCopyrightText: 2026 nt_event_control maintainers
# SPDX-License-Identifier: Apache-2.0

r"""
A simulated SimpleFOC motor board behind a pseudo-terminal, to test the bridge without hardware.

What it stands in for: a board running SimpleFOC firmware and a sketch (:mod:`.sim.sketch`; by
default the README's) -- ``Commander`` with ``commander.add('M', onMotor)`` (eol ``'\n'``) and,
with the sketch's watchdog, ``commander.add('W', onWatchdog)``, ``motor.monitor()`` in ``loop()``
-- driving the PMSM of
:class:`~nt_event_control.core.pmsm.PMSMPlant` (the params file's ``/**`` and ``/**/plant``
sections).  A client opens the pty's slave (published through the symlink ``link``) with pyserial
exactly as it would open ``/dev/ttyACM0``.

The behaviours live by job in :mod:`.sim`: the firmware's Commander (:mod:`.sim.commander`) and
motor object (:mod:`.sim.motor`), its boot (:mod:`.sim.boot`), the board's motor loop and driver
(:mod:`.sim.board`), the pty transport (:mod:`.sim.pty`); each module says which firmware file it
follows and what it does not model.  The Commander's line buffer survives an unplug (the board
does not reset); a reset (:meth:`SimulatedSimpleFOC.reset`, or opening the port with the sketch's
``reset_on_open``) keeps the port open, as a USB-UART board does, and runs the boot.

Run it in a thread (:class:`SimulatedSimpleFOC`) or as a process::

    python -m nt_event_control.simplefoc.sim_device --params-file config/simplefoc.yaml \
        --link /tmp/ttyFOC [--loop-rate-hz 20000] [--motor-letter M] [--log FILE] \
        [--set NAME=VALUE ...] [--sketch-preset readme|firmware_defaults] [--sketch NAME=VALUE ...]

whose stdin takes ``unplug``, ``plug``, ``reset`` (the MCU resets, the port stays open),
``fault`` (the driver shuts its outputs down), ``disable`` (the sketch calls
``motor.disable()``), ``gate <epoch> <k> <triggers>`` / ``gate off`` (the test gate of
:mod:`.sim.board`), ``summary`` (the JSON summary now, one line), ``quit`` (EOF: quit), which
answers ``plugged <slave>`` / ``unplugged`` / ``ok <word>`` on stdout, and which prints its JSON
summary as the last line on quit, SIGTERM or SIGINT.  Only a pipe, socket or file on stdin is
read so; from a terminal or ``/dev/null`` (started with ``&``) the board runs until SIGINT or
SIGTERM.
"""

from __future__ import annotations

import argparse
from collections import deque
from dataclasses import asdict
import json
import math
import os
import signal
import stat
import sys
import threading
import time
import traceback

from .sim.board import Board
from .sim.board import COAST
from .sim.commander import Commander
from .sim.motor import FOCMotor
from .sim.pty import PtyPort
from .sim.sketch import PRESETS
from .sim.sketch import README_SKETCH
from .sim.sketch import Sketch
from ..core.build import build_plant
from ..core.errors import ParameterError
from ..core.params import parse_set
from ..core.params import PLANT
from ..core.params import read_params_file
from ..core.params import resolve


WIRE_LOG_MAX = 100_000  # in-memory wire log entries kept (the log file keeps all)


class SimulatedSimpleFOC:
    """
    The simulated board.

    ``start()`` plugs it in and runs the loop in a thread; ``stop()`` ends both.

    ``params_file``: a parameters file (``/**`` and ``/**/plant`` are read); ``overrides``: {name:
    value} as ``--set`` gives them (``sample_rate_hz`` is the loop rate and may not be overridden);
    ``link``: where the symlink to the pty slave goes; ``log_path``: append every received line
    (and plug events) as JSON lines; ``sketch``: what runs on the board (:mod:`.sim.sketch`).
    Bad values raise :class:`ParameterError`.
    """

    def __init__(
        self,
        params_file: str,
        link: str,
        loop_rate_hz: float = 20000.0,
        motor_letter: str = 'M',
        overrides: dict | None = None,
        log_path: str | None = None,
        sketch: Sketch = README_SKETCH,
    ):
        if (
            isinstance(loop_rate_hz, bool)
            or not isinstance(loop_rate_hz, (int, float))
            or not math.isfinite(loop_rate_hz)
            or not loop_rate_hz > 0
        ):
            raise ParameterError(
                'loop_rate_hz',
                f"must be a finite number > 0 (the firmware's loop rate, Hz), "
                f'got {loop_rate_hz!r}',
            )
        if not (
            isinstance(motor_letter, str)
            and len(motor_letter) == 1
            and motor_letter.isascii()
            and motor_letter.isalpha()
        ):
            raise ParameterError(
                'motor_letter',
                f'must be one letter (the id given to commander.add), got {motor_letter!r}',
            )
        overrides = dict(overrides or {})
        if 'sample_rate_hz' in overrides:
            raise ParameterError(
                'sample_rate_hz',
                'the device steps at its loop rate: set loop_rate_hz (--loop-rate-hz) instead',
            )
        overrides['sample_rate_hz'] = float(loop_rate_hz)
        params = resolve(read_params_file(params_file), overrides, only_section=PLANT)
        if params['model'] != 'pmsm':
            raise ParameterError(
                'model',
                f"the simulated SimpleFOC device drives a PMSM: must be 'pmsm', "
                f"got {params['model']!r}",
            )
        self.port = PtyPort(link)
        self.link = self.port.link
        self.motor_letter = motor_letter
        self.log_path = log_path
        self._log = None
        if log_path is not None:
            try:
                self._log = open(log_path, 'a', encoding='utf-8')
            except OSError as exc:
                raise ParameterError('log', f'cannot open {log_path}: {exc.strerror}') from None
        if not isinstance(sketch, Sketch):
            raise ParameterError('sketch', f'must be a Sketch, got {sketch!r}')
        if sketch.watchdog_timeout_ms is not None and motor_letter == 'W':
            raise ParameterError(
                'motor_letter', "must not be 'W' with the sketch's watchdog (its command id)"
            )
        self.sketch = sketch
        self.motor = FOCMotor(sketch.version)
        self.board = Board(build_plant(params), self.motor, loop_rate_hz, sketch)
        self.plant = self.board.plant
        self.loop_rate_hz = self.board.loop_rate_hz
        self.dt = self.board.dt
        self.commander = Commander(self.motor, self.board, motor_letter, on_line=self._on_line)
        if sketch.watchdog_timeout_ms is not None:
            self.commander.add('W', self.board.watchdog_command)
        self.commander.add_target_listener(self._on_target)
        self.commander.add_target_listener(self.board.on_target)
        self.targets_by_session: dict[int, int] = {}
        self._rx_ring = b''  # what the UART kept while loop() did not run (boot)
        self.rx_overflow_bytes = 0
        self.wire_log = deque(maxlen=WIRE_LOG_MAX)  # (monotonic time, session, line text)
        self._lock = threading.RLock()
        self._stop = threading.Event()
        self._thread = None
        self._t_start = None
        self.error = None

    # ---- life cycle ---------------------------------------------------------------------
    def start(self) -> None:
        """Plug in (if not plugged) and start the loop thread."""
        if self._thread is not None:
            return
        self.plug()
        self._stop.clear()
        self._t_start = time.monotonic()
        self._thread = threading.Thread(target=self._run, name='simplefoc-sim', daemon=True)
        self._thread.start()

    def stop(self) -> None:
        """Stop the loop, unplug, close the log."""
        self._stop.set()
        if self._thread is not None:
            self._thread.join()
            self._thread = None
        self.unplug()
        with self._lock:
            if self._log is not None:
                self._log.close()
                self._log = None

    def __enter__(self):
        self.start()
        return self

    def __exit__(self, *exc):
        self.stop()

    def plug(self) -> str:
        """Plug in a fresh pty, published at ``link``; a new session.  Returns the slave path."""
        with self._lock:
            if self.port.plugged:
                return self.port.slave_path
            path = self.port.plug()
            self.targets_by_session.setdefault(self.session, 0)
            self._log_json(
                {'t': time.monotonic(), 'session': self.session, 'event': 'plugged', 'slave': path}
            )
            return path

    def unplug(self) -> None:
        """Remove the link and close the pty: a client's open port hangs up."""
        with self._lock:
            if self.port.unplug():
                self._log_json(
                    {'t': time.monotonic(), 'session': self.session, 'event': 'unplugged'}
                )

    def run_steps(self, n: int) -> None:
        """
        Run the received lines, then N loop periods now, without the wall clock.

        For tests and benchmarks that judge on the board's own timeline (not with start()).
        """
        with self._lock:
            self._read_input()
            self.board.step(int(n), self._emit)

    def reset(self) -> None:
        """Reset the MCU with the port open (watchdog, brown-out): power-up state, then boot."""
        with self._lock:
            self.board.reset()
            self.commander.reset()
            self._rx_ring = b''
            self._log_json({'t': time.monotonic(), 'session': self.session, 'event': 'reset'})

    def gate(self, epoch: int, k: int, triggers: int) -> None:
        """Open the test gate up to sample k + 4 of timeline ``epoch`` (see sim/board.py)."""
        with self._lock:
            self.board.set_gate(epoch, k, triggers)

    def gate_off(self) -> None:
        with self._lock:
            self.board.gate_on = False

    def driver_fault(self) -> None:
        """Shut the driver's outputs down, as its own protection does (latched until a reset)."""
        with self._lock:
            self.board.driver_fault()
            self._log_json({'t': time.monotonic(), 'session': self.session, 'event': 'fault'})

    def sketch_disable(self) -> None:
        """Disable the motor from the sketch (``motor.disable()``, its own protection, say)."""
        with self._lock:
            self.motor.set_enabled(False)
            self._log_json({'t': time.monotonic(), 'session': self.session, 'event': 'disable'})

    @property
    def plugged(self) -> bool:
        return self.port.plugged

    @property
    def session(self) -> int:
        return self.port.session

    @property
    def slave_path(self):
        return self.port.slave_path

    @property
    def steps(self) -> int:
        return self.board.steps

    def summary(self) -> dict:
        """Counters and state, JSON-serialisable."""
        with self._lock:
            p, b, m, c, port = self.plant, self.board, self.motor, self.commander, self.port
            return {
                'session': self.session,
                'plugged': self.plugged,
                'link': self.link,
                'slave': self.slave_path,
                'loop_rate_hz': self.loop_rate_hz,
                'steps': b.steps,
                'sim_time_s': b.steps * self.dt,
                'wall_time_s': 0.0 if self._t_start is None else time.monotonic() - self._t_start,
                'loop_cpu_s': b.cpu_s,
                'skipped_steps': b.skipped_steps,
                'lines_received': c.lines_received,
                'targets_received': c.targets_received,
                'targets_received_by_session': {
                    str(k): v for k, v in self.targets_by_session.items()
                },
                'lines_overrun': c.lines_overrun,
                'errors_replied': c.errors_replied,
                'monitor_lines_sent': b.monitor_lines_sent,
                'tx_bytes': port.tx_bytes,
                'rx_bytes': port.rx_bytes,
                'tx_dropped_lines': port.tx_dropped_lines,
                'verbose': c.verbose,
                'enabled': m.enabled,
                'target': m.target,
                'motion_control': m.controller,
                'torque_control': m.torque_controller,
                'monitor_variables': m.flags(),
                'monitor_downsample': m.monitor_downsample,
                'velocity_lpf_tf_s': m.vel_tf,
                'current_lpf_tf_s': m.cur_tf,
                'load_time_s': b.load_time_s,
                'speed_rad_s': p.speed,
                'i_q_a': p.i_q,
                'angle_rad': p.theta,
                'voltage_q_v': m.voltage_q,  # the firmware's voltage.q (stale while disabled)
                'applied_voltage_v': b.u_applied,  # what the plant got over the last step
                'drive': self._drive_state(),
                'voltage_limit_v': m.voltage_limit,
                'modulation': m.foc_modulation,
                'voltage_clipped': p.voltage_clipped,
                'tripped': p.tripped,
                'driver_fault': b.fault,
                'resets': b.resets,
                'watchdog_timeout_ms': b.wd_timeout_ms,
                'watchdog_tripped': b.wd_tripped,
                'watchdog_trips': b.wd_trips,
                'watchdog_trip_step': b.wd_trip_step,
                'watchdog_trip_monotonic': b.wd_trip_monotonic,
                'watchdog_trip_clock': b.wd_trip_clock,
                'watchdog_max_feed_gap_s': b.wd_max_feed_gap_steps * self.dt,
                'gate_holds': b.gate_holds,
                'gate_held_s': b.gate_held_s,
                'booting': b.booting,
                'opens': port.opens,
                'rx_overflow_bytes': self.rx_overflow_bytes,
                'sketch': asdict(self.sketch),
                'error': self.error,
            }

    def _drive_state(self) -> str:
        b = self.board
        if self.plant.tripped:
            return 'tripped'
        u = b._drive()
        return (
            'coasting'
            if u is COAST
            else 'booting'
            if b.booting
            else 'on'
            if b.motor.enabled
            else 'shorted'
        )

    # ---- the loop -----------------------------------------------------------------------
    def _run(self) -> None:
        try:
            self.board.run(self._stop, self._lock, self._read_input, self.port, self._emit)
        except Exception:  # a bug: keep it visible in the summary and on stderr
            self.error = traceback.format_exc()
            sys.stderr.write(self.error)

    def _emit(self, data: bytes) -> bool:
        return self.port.emit(data)

    def _flush(self, text: str) -> None:
        self.port.emit(text.encode('latin-1', 'replace'))

    def _read_input(self) -> None:
        if self.port.new_opens() and self.sketch.reset_on_open:
            self.reset()  # DTR asserted by the open: the auto-reset circuit fires
        data = self.port.read()
        if self.board.booting:  # loop() does not run: the UART's ring keeps what fits
            room = self.sketch.rx_buffer_bytes - len(self._rx_ring)
            if self.sketch.rx_buffer_bytes and len(data) > room:
                self.rx_overflow_bytes += len(data) - max(0, room)
                data = data[: max(0, room)]
            self._rx_ring += data
            return
        if self._rx_ring:
            data, self._rx_ring = self._rx_ring + data, b''
        if data:
            self.commander.feed(data.decode('latin-1'), self._flush)

    def _on_line(self, text: str) -> None:
        now = time.monotonic()
        self.wire_log.append((now, self.session, text))
        self._log_json({'t': now, 'session': self.session, 'rx': text, 'step': self.board.steps})

    def _on_target(self) -> None:
        self.targets_by_session[self.session] = self.targets_by_session.get(self.session, 0) + 1

    def _log_json(self, record: dict) -> None:
        if self._log is not None:
            self._log.write(json.dumps(record) + '\n')
            self._log.flush()


# ---- process form ---------------------------------------------------------------------------
class _Quit(Exception):
    pass


def _on_signal(signum, frame):
    raise _Quit()


def _control_channel() -> bool:
    """
    Return whether stdin is a control channel: a pipe, a socket or a file (a test, a script).

    A terminal is not (a board started in the background with ``&`` that read it would be
    stopped by SIGTTIN), nor is ``/dev/null`` (a background job of a script: end of file at
    once); the board then runs until SIGINT or SIGTERM.
    """
    try:
        mode = os.fstat(sys.stdin.fileno()).st_mode
    except (AttributeError, OSError, ValueError):
        return False
    return stat.S_ISFIFO(mode) or stat.S_ISSOCK(mode) or stat.S_ISREG(mode)


ACTIONS = {'reset': 'reset', 'fault': 'driver_fault', 'disable': 'sketch_disable'}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(
        prog='python -m nt_event_control.simplefoc.sim_device',
        description='A simulated SimpleFOC board on a pseudo-terminal (stdin: plug, '
        'unplug, quit).',
    )
    ap.add_argument(
        '--params-file', required=True, help='parameters file (/** and /**/plant are read)'
    )
    ap.add_argument('--link', required=True, help='symlink to create, pointing at the pty slave')
    ap.add_argument('--loop-rate-hz', default='20000', help='firmware loop rate (default 20000)')
    ap.add_argument('--motor-letter', default='M', help="the motor's command id (default M)")
    ap.add_argument('--log', default=None, help='append received lines as JSON lines to this file')
    ap.add_argument(
        '--set', action='append', default=[], metavar='NAME=VALUE', help='override a parameter'
    )
    ap.add_argument(
        '--sketch-preset',
        default='readme',
        help=f"what runs on the board: {', '.join(PRESETS)} (default readme)",
    )
    ap.add_argument(
        '--sketch',
        action='append',
        default=[],
        metavar='NAME=VALUE',
        help='change one sketch setting (see nt_event_control/simplefoc/sim/sketch.py)',
    )
    args = ap.parse_args(argv)
    try:
        try:
            rate = float(args.loop_rate_hz)
        except ValueError:
            raise ParameterError(
                'loop_rate_hz', f'must be a finite number > 0 (Hz), got {args.loop_rate_hz!r}'
            ) from None
        overrides = dict(parse_set(a) for a in args.set)
        if args.sketch_preset not in PRESETS:
            raise ParameterError(
                'sketch_preset', f"must be one of {', '.join(PRESETS)}, got {args.sketch_preset!r}"
            )
        changes = {k: None if v == 'null' else v for k, v in map(parse_set, args.sketch)}
        sketch = PRESETS[args.sketch_preset].with_values(**changes)  # null: e.g. no watchdog
        dev = SimulatedSimpleFOC(
            args.params_file, args.link, rate, args.motor_letter, overrides, args.log, sketch
        )
        dev.start()
    except ParameterError as exc:
        print(f'error: {exc}', file=sys.stderr, flush=True)
        return 2
    old = {s: signal.signal(s, _on_signal) for s in (signal.SIGTERM, signal.SIGINT)}
    try:
        print(f'plugged {dev.slave_path}', flush=True)
        if not _control_channel():  # a terminal or /dev/null: run until a stop signal
            while True:
                signal.pause()
        while True:
            line = sys.stdin.readline()
            word = line.strip()
            if not line or word == 'quit':
                break
            if word == 'unplug':
                dev.unplug()
                print('unplugged', flush=True)
            elif word == 'plug':
                print(f'plugged {dev.plug()}', flush=True)
            elif word in ACTIONS:
                getattr(dev, ACTIONS[word])()
                print(f'ok {word}', flush=True)
            elif word == 'summary':
                print(json.dumps(dev.summary()), flush=True)
            elif word == 'gate off':
                dev.gate_off()
                print('ok gate off', flush=True)
            elif word.startswith('gate '):  # gate <epoch> <k> <triggers>: no answer (2 kHz)
                try:
                    dev.gate(*(int(v) for v in word.split()[1:4]))
                except (TypeError, ValueError):
                    print(f'bad gate line {word!r}', file=sys.stderr, flush=True)
            elif word:
                print(
                    f'unknown control line {word!r} '
                    f"(plug, unplug, {', '.join(ACTIONS)}, gate, summary, quit)",
                    file=sys.stderr,
                    flush=True,
                )
    except _Quit:
        pass
    finally:
        for s in old:
            signal.signal(s, signal.SIG_IGN)
        dev.stop()
        try:
            print(json.dumps(dev.summary()), flush=True)
        except BrokenPipeError:
            pass
        for s, h in old.items():
            signal.signal(s, h)
    return 0


if __name__ == '__main__':
    sys.exit(main())
