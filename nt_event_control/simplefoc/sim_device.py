# SPDX-FileCopyrightText: 2026 nt_event_control maintainers
# SPDX-License-Identifier: Apache-2.0

r"""
A simulated SimpleFOC motor board behind a pseudo-terminal, to test the bridge without hardware.

What it stands in for: a board running stock SimpleFOC firmware -- ``Commander`` with
``commander.add('M', onMotor)`` (eol ``'\n'``), ``motor.monitor()`` in ``loop()`` -- driving the
PMSM of :class:`~nt_event_control.core.pmsm.PMSMPlant` (the params file's ``/**`` and ``/**/plant``
sections).  A client opens the pty's slave (published through the symlink ``link``) with pyserial
exactly as it would open ``/dev/ttyACM0``.

The behaviours live by job in :mod:`.sim`: the firmware's Commander (:mod:`.sim.commander`) and
motor object (:mod:`.sim.motor`), the board's motor loop (:mod:`.sim.board`), the pty transport
(:mod:`.sim.pty`); each module says which firmware file it follows and what it does not model.
The Commander's line buffer survives an unplug: the board does not reset.

Run it in a thread (:class:`SimulatedSimpleFOC`) or as a process::

    python -m nt_event_control.simplefoc.sim_device --params-file config/simplefoc.yaml \
        --link /tmp/simplefoc [--loop-rate-hz 20000] [--motor-letter M] [--log FILE] \
        [--set NAME=VALUE ...]

whose stdin takes ``unplug``, ``plug``, ``quit`` (EOF: quit), which answers ``plugged <slave>`` /
``unplugged`` on stdout, and which prints its JSON summary as the last line on quit, SIGTERM or
SIGINT.
"""

from __future__ import annotations

import argparse
from collections import deque
import json
import math
import signal
import sys
import threading
import time
import traceback

from .sim.board import Board
from .sim.commander import Commander
from .sim.motor import FOCMotor
from .sim.pty import PtyPort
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
    (and plug events) as JSON lines.  Bad values raise :class:`ParameterError`.
    """

    def __init__(
        self,
        params_file: str,
        link: str,
        loop_rate_hz: float = 20000.0,
        motor_letter: str = 'M',
        overrides: dict | None = None,
        log_path: str | None = None,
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
                f'got {params["model"]!r}',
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
        self.motor = FOCMotor()
        self.board = Board(build_plant(params), self.motor, loop_rate_hz)
        self.plant = self.board.plant
        self.loop_rate_hz = self.board.loop_rate_hz
        self.dt = self.board.dt
        self.commander = Commander(self.motor, self.board, motor_letter, on_line=self._on_line)
        self.commander.add_target_listener(self._on_target)
        self.targets_by_session: dict[int, int] = {}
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
                'voltage_q_v': b.u_applied,
                'voltage_clipped': p.voltage_clipped,
                'tripped': p.tripped,
                'error': self.error,
            }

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
        data = self.port.read()
        if data:
            self.commander.feed(data.decode('latin-1'), self._flush)

    def _on_line(self, text: str) -> None:
        now = time.monotonic()
        self.wire_log.append((now, self.session, text))
        self._log_json({'t': now, 'session': self.session, 'rx': text})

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
    args = ap.parse_args(argv)
    try:
        try:
            rate = float(args.loop_rate_hz)
        except ValueError:
            raise ParameterError(
                'loop_rate_hz', f'must be a finite number > 0 (Hz), got {args.loop_rate_hz!r}'
            ) from None
        overrides = dict(parse_set(a) for a in args.set)
        dev = SimulatedSimpleFOC(
            args.params_file, args.link, rate, args.motor_letter, overrides, args.log
        )
        dev.start()
    except ParameterError as exc:
        print(f'error: {exc}', file=sys.stderr, flush=True)
        return 2
    old = {s: signal.signal(s, _on_signal) for s in (signal.SIGTERM, signal.SIGINT)}
    try:
        print(f'plugged {dev.slave_path}', flush=True)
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
            elif word:
                print(
                    f'unknown control line {word!r} (plug, unplug, quit)',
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
