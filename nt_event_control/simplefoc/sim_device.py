# SPDX-FileCopyrightText: 2026 nt_event_control maintainers
# SPDX-License-Identifier: Apache-2.0

r"""
A simulated SimpleFOC motor board behind a pseudo-terminal, to test the bridge without hardware.

What it stands in for: a board running stock SimpleFOC firmware -- ``Commander`` with
``commander.add('M', onMotor)`` (eol ``'\n'``), ``motor.monitor()`` in ``loop()`` -- driving the
PMSM of :class:`~nt_event_control.core.pmsm.PMSMPlant` (the params file's ``/**`` and ``/**/plant``
sections).  A client opens the pty's slave (published through the symlink ``link``) with pyserial
exactly as it would open ``/dev/ttyACM0``.

Faithful to the firmware (Commander.cpp, FOCMotor::monitor):

* Line assembly: bytes go into a 20-byte buffer (MAX_COMMAND_LENGTH) that ends at the eol or
  ``'\r'`` (isSentinel); a buffer that fills up without one is thrown away and assembly starts
  again from the next byte (so a body of 20+ characters is lost and its tail, if any, runs as a
  command of its own).  An empty line and an id nobody registered get no reply at all.  The
  buffer survives an unplug: the board does not reset.
* Commands ``@<n>`` ``#<n>`` ``?`` and, after the motor letter, the target (``M2.5``), ``E`` ``C``
  (also ``CD``, ``CT``) ``T`` ``VF`` ``QF`` ``MS`` ``MD`` ``MC`` ``MG`` ``M#``; values are parsed
  as C ``atof``/``atoi`` do and stored as 32-bit floats; replies follow Commander::print: nothing
  in verbose 0, the value in 1, a human text in 2 (the power-up default, which also prints
  ``Warn: \r detected!`` for a ``'\r'``), the value prefixed by the command letters in 3;
  floats with ``#`` decimals (3), Arduino ``println`` ends (``\r\n``).
* Power-up state: verbose 2, motor enabled with target 0, motion control 1 (velocity), torque
  control 0 (voltage), monitor variables 0b1100011 (target, voltage_q, velocity, angle), monitor
  downsample 100, 4 monitor decimals, both low-pass Tf 0.005 s.
* Monitoring every ``monitor_downsample`` loop steps, variables in firmware order, ``'\t'``
  separated: target, voltage_q [V], voltage_d [V], current_q [mA], current_d [mA], velocity
  [rad/s], angle [rad].  The velocity low-pass runs every loop step, the current low-pass only when
  a current is monitored (as the firmware does in voltage mode), both ``y = a y + (1-a) x`` with
  ``a = Tf / (Tf + dt)`` (``dt`` > 0.3 s resets the filter).
* No command watchdog: while unplugged the loop keeps running with the last target applied.

Not simulated:

* Physics only in torque control with voltage torque control (``MC0``, ``MT0``): u_q = target,
  clipped to the plant's V_dc / sqrt(3).  In every other mode, and while disabled, the device
  applies 0 V (the motor brakes through its shorted windings); a real board would run its
  velocity/angle loops, and a disabled real driver floats its phases so the motor coasts.
* PID, limit, sensor, modulation and FOC-parameter commands (``MVP1``, ``MLU12``, ``MSM0.1``...)
  reply ``err``; a real board would answer them.  ``MG3`` gives the filtered measured current [A]
  (the firmware reports its current variable, which voltage mode does not update).
* voltage_q is the applied u_q (0 V while disabled, in other modes or after the plant's
  over-current trip); voltage_d and current_d are 0.  A negative Tf filters as 0.
* The serial line itself: no baud rate, no USB frames.  Output that finds the pty buffer full
  (nobody reading) or the device unplugged is dropped and counted (``tx_dropped_lines``); lines
  written while no client has the port open stay in the pty's buffer until it is full (a client
  should ``reset_input_buffer()`` after opening, as it would with a real board).

The loop runs on its own clock: ``loop_rate_hz`` plant steps per wall-clock second
(time.monotonic), in batches at each wake-up (about every millisecond, or at once when input
arrives); a backlog over 0.05 s is skipped and counted (``skipped_steps``).  The load schedule of
the plant section runs on ``t_load``, the loop time since the first ``E`` command with a non-zero
value (0 before that).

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
import os
import re
import select
import signal
import struct
import sys
import threading
import time
import traceback
import tty

from ..core.build import build_plant
from ..core.errors import ParameterError
from ..core.params import parse_set
from ..core.params import PLANT
from ..core.params import read_params_file
from ..core.params import resolve


MAX_COMMAND_LENGTH = 20  # Commander.h
EOL = '\n'  # Commander(Serial) default
NOTHING, ON_REQUEST, USER_FRIENDLY, MACHINE_READABLE = 0, 1, 2, 3
MOTION_TYPES = ('torque', 'vel', 'angle', 'vel open', 'angle open', 'angle nocascade', 'custom')
TORQUE_TYPES = ('volt', 'dc curr', 'foc curr', 'est. curr')
MONITOR_GET = ('target: ', 'Vq: ', 'Vd: ', 'Cq: ', 'Cd: ', 'vel: ', 'angle: ')
BACKLOG_CAP_S = 0.05
WAKE_PERIOD_S = 0.001
LPF_RESET_S = 0.3  # LowPassFilter: a longer gap resets the output to the input
WIRE_LOG_MAX = 100_000  # in-memory wire log entries kept (the log file keeps all)

_ATOF = re.compile(r'[ \t\n\v\f\r]*([+-]?(?:\d+\.?\d*|\.\d+)(?:[eE][+-]?\d+)?)')
_ATOI = re.compile(r'[ \t\n\v\f\r]*([+-]?\d+)')


def _atof(s: str) -> float:
    m = _ATOF.match(s)
    return float(m.group(1)) if m else 0.0


def _atoi(s: str) -> int:
    m = _ATOI.match(s)
    return int(m.group(1)) if m else 0


def _f32(x: float) -> float:
    """Return the value as the firmware's 32-bit float holds it."""
    try:
        return struct.unpack('f', struct.pack('f', x))[0]
    except OverflowError:
        return math.copysign(math.inf, x)


def _uint(x: float, top: int) -> int:
    """Float -> unsigned conversion, saturating (ARM's vcvt)."""
    return 0 if not x > 0 else top if x >= top else int(x)


def _fmt(x: float, digits: int) -> str:
    """Arduino Print::print(float, digits)."""
    if x != x:
        return 'nan'
    if x in (math.inf, -math.inf):
        return 'inf'
    if not -4294967040.0 <= x <= 4294967040.0:
        return 'ovf'
    return f'{x + 0.0:.{digits}f}'  # + 0.0: Arduino prints -0.0 as 0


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
        self.plant = build_plant(params)
        self.loop_rate_hz = float(loop_rate_hz)
        self.dt = 1.0 / self.loop_rate_hz
        self.motor_letter = motor_letter
        self.link = os.path.abspath(link)
        self.log_path = log_path
        self._log = None
        if log_path is not None:
            try:
                self._log = open(log_path, 'a', encoding='utf-8')
            except OSError as exc:
                raise ParameterError('log', f'cannot open {log_path}: {exc.strerror}') from None

        # firmware state
        self.verbose = USER_FRIENDLY
        self.decimal_places = 3
        self.enabled = 1
        self.target = 0.0
        self.controller = 1
        self.torque_controller = 0
        self.motion_downsample = 0
        self.monitor_variables = 0b1100011
        self.monitor_downsample = 100
        self.monitor_decimals = 4
        self.vel_tf = 0.005
        self.cur_tf = 0.005
        self._monitor_cnt = 0
        self._rx_buf: list[str] = []
        self._out: list[str] = []

        # simulation state
        self.steps = 0
        self._load_start = None  # step of the first enable command
        self._u_applied = 0.0
        self._vel_y = self.plant.speed
        self._cur_y = self.plant.i_q
        self._i_meas = self.plant.i_q
        self._measured_at = -1  # step of the last measure()
        self._cur_lpf_step = None

        # port
        self.session = 0
        self.slave_path = None
        self._master = None
        self._slave = None
        self._pending = b''

        # records
        self.lines_received = 0
        self.targets_received = 0
        self.targets_by_session: dict[int, int] = {}
        self.lines_overrun = 0
        self.errors_replied = 0
        self.monitor_lines_sent = 0
        self.tx_bytes = 0
        self.rx_bytes = 0
        self.tx_dropped_lines = 0
        self.skipped_steps = 0
        self.wire_log = deque(maxlen=WIRE_LOG_MAX)  # (monotonic time, session, line text)

        self._lock = threading.RLock()
        self._stop = threading.Event()
        self._thread = None
        self._t_start = None
        self._cpu_s = 0.0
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
            if self._master is not None:
                return self.slave_path
            master, slave = os.openpty()
            try:
                tty.setraw(slave)
                os.set_blocking(master, False)
                path = os.ttyname(slave)
                tmp = f'{self.link}.{os.getpid()}.{self.session + 1}.tmp'
                if os.path.lexists(tmp):
                    os.unlink(tmp)
                os.symlink(path, tmp)
                os.replace(tmp, self.link)
            except OSError as exc:
                os.close(master)
                os.close(slave)
                raise ParameterError(
                    'link', f'cannot publish the pty at {self.link}: {exc.strerror}'
                ) from None
            self._master, self._slave, self.slave_path = master, slave, path
            self._pending = b''
            self.session += 1
            self.targets_by_session.setdefault(self.session, 0)
            self._log_json(
                {'t': time.monotonic(), 'session': self.session, 'event': 'plugged', 'slave': path}
            )
            return path

    def unplug(self) -> None:
        """Remove the link and close the pty: a client's open port hangs up."""
        with self._lock:
            if self._master is None:
                return
            try:
                os.unlink(self.link)
            except FileNotFoundError:
                pass
            os.close(self._master)
            os.close(self._slave)
            self._master = self._slave = None
            self._pending = b''
            self._log_json({'t': time.monotonic(), 'session': self.session, 'event': 'unplugged'})

    @property
    def plugged(self) -> bool:
        return self._master is not None

    def summary(self) -> dict:
        """Counters and state, JSON-serialisable."""
        with self._lock:
            p = self.plant
            return {
                'session': self.session,
                'plugged': self.plugged,
                'link': self.link,
                'slave': self.slave_path,
                'loop_rate_hz': self.loop_rate_hz,
                'steps': self.steps,
                'sim_time_s': self.steps * self.dt,
                'wall_time_s': 0.0 if self._t_start is None else time.monotonic() - self._t_start,
                'loop_cpu_s': self._cpu_s,
                'skipped_steps': self.skipped_steps,
                'lines_received': self.lines_received,
                'targets_received': self.targets_received,
                'targets_received_by_session': {
                    str(k): v for k, v in self.targets_by_session.items()
                },
                'lines_overrun': self.lines_overrun,
                'errors_replied': self.errors_replied,
                'monitor_lines_sent': self.monitor_lines_sent,
                'tx_bytes': self.tx_bytes,
                'rx_bytes': self.rx_bytes,
                'tx_dropped_lines': self.tx_dropped_lines,
                'verbose': self.verbose,
                'enabled': self.enabled,
                'target': self.target,
                'motion_control': self.controller,
                'torque_control': self.torque_controller,
                'monitor_variables': self._flags(),
                'monitor_downsample': self.monitor_downsample,
                'velocity_lpf_tf_s': self.vel_tf,
                'current_lpf_tf_s': self.cur_tf,
                'load_time_s': None
                if self._load_start is None
                else (self.steps - self._load_start) * self.dt,
                'speed_rad_s': p.speed,
                'i_q_a': p.i_q,
                'angle_rad': p.theta,
                'voltage_q_v': self._u_applied,
                'voltage_clipped': p.voltage_clipped,
                'tripped': p.tripped,
                'error': self.error,
            }

    # ---- the loop -----------------------------------------------------------------------
    def _run(self) -> None:
        try:
            self._loop()
        except Exception:  # a bug: keep it visible in the summary and on stderr
            self.error = traceback.format_exc()
            sys.stderr.write(self.error)

    def _loop(self) -> None:
        rate = self.loop_rate_hz
        chunk = max(1, int(rate * WAKE_PERIOD_S))
        cap = max(1, int(rate * BACKLOG_CAP_S))
        cpu0 = time.thread_time()
        t_base = time.monotonic()
        done = 0  # steps run or skipped since t_base
        while not self._stop.is_set():
            with self._lock:
                due = int((time.monotonic() - t_base) * rate) - done
                if due > cap:
                    self.skipped_steps += due - cap
                    done += due - cap
                    due = cap
                self._read_input()
                while due > 0:
                    n = min(due, chunk)
                    self._steps(n)
                    done += n
                    due -= n
                    if due:
                        self._read_input()
                fd = self._master
                self._cpu_s = time.thread_time() - cpu0
            if fd is None:
                self._stop.wait(WAKE_PERIOD_S)
            else:
                try:
                    select.select([fd], [], [], WAKE_PERIOD_S)
                except (OSError, ValueError):  # unplugged meanwhile
                    pass

    def _steps(self, n: int) -> None:
        """
        Run N loop iterations: loopFOC/move, then monitor().

        loopFOC/move is the plant step and the velocity filter.
        """
        plant = self.plant
        advance, measure = plant.advance, plant.measure
        dt = self.dt
        u_cmd = (
            self.target
            if (self.enabled and self.controller == 0 and self.torque_controller == 0)
            else 0.0
        )
        step = self.steps
        start = self._load_start
        vel_tf = self.vel_tf if self.vel_tf > 0 else 0.0
        a = vel_tf / (vel_tf + dt)
        b = 1.0 - a
        y = self._vel_y
        ds = self.monitor_downsample
        cnt = self._monitor_cnt
        u = self._u_applied
        for _ in range(n):
            u = advance(u_cmd, 0.0 if start is None else (step - start) * dt)[0]
            step += 1
            if vel_tf:
                w, self._i_meas = measure()
                y = a * y + b * w
                self._measured_at = step
            if ds:
                if cnt < ds - 1:
                    cnt += 1
                else:
                    cnt = 0
                    self.steps, self._u_applied, self._vel_y = step, u, y
                    self._monitor()
                    y = self._vel_y
        self.steps, self._u_applied, self._vel_y, self._monitor_cnt = step, u, y, cnt

    def _measure_now(self) -> None:
        """With Tf = 0 the velocity is only needed when it is printed: measure then."""
        if self._measured_at != self.steps:
            w, self._i_meas = self.plant.measure()
            self._measured_at = self.steps
            if not self.vel_tf > 0:
                self._vel_y = w

    def _current(self) -> float:
        """LPF_current_q at this call (the firmware filters the current only when it is read)."""
        x = self._i_meas
        tf = self.cur_tf if self.cur_tf > 0 else 0.0
        if self._cur_lpf_step is None or (self.steps - self._cur_lpf_step) * self.dt > LPF_RESET_S:
            y = x
        else:
            gap = (self.steps - self._cur_lpf_step) * self.dt
            a = tf / (tf + gap) if tf + gap > 0 else 0.0
            y = a * self._cur_y + (1.0 - a) * x
        self._cur_y, self._cur_lpf_step = y, self.steps
        return y

    def _monitor(self) -> None:
        mv = self.monitor_variables
        if not mv & 0x7F:
            return
        self._measure_now()
        d = self.monitor_decimals
        vals = []
        if mv & 0x40:
            vals.append(self.target)
        if mv & 0x20:
            vals.append(self._u_applied)
        if mv & 0x10:
            vals.append(0.0)
        if mv & 0x0C:
            c = self._current()
            if mv & 0x08:
                vals.append(c * 1000.0)
            if mv & 0x04:
                vals.append(0.0)
        if mv & 0x02:
            vals.append(self._vel_y)
        if mv & 0x01:
            vals.append(self.plant.theta)
        if all(-4294967040.0 <= v <= 4294967040.0 for v in vals):  # the usual case, in one format
            text = '\t'.join([f'%.{d}f'] * len(vals)) % tuple(v + 0.0 for v in vals)
        else:
            text = '\t'.join(_fmt(v, d) for v in vals)
        if self._emit((text + '\r\n').encode('ascii')):
            self.monitor_lines_sent += 1

    # ---- output ---------------------------------------------------------------------------
    def _emit(self, data: bytes) -> bool:
        """Write one line without blocking; False (and counted) if it had to be dropped."""
        fd = self._master
        if fd is not None and self._pending:  # finish a partly written line first
            try:
                n = os.write(fd, self._pending)
            except OSError:
                n = 0
            self.tx_bytes += n
            self._pending = self._pending[n:]
        if fd is None or self._pending:
            self.tx_dropped_lines += 1
            return False
        try:
            n = os.write(fd, data)
        except OSError:
            self.tx_dropped_lines += 1
            return False
        self.tx_bytes += n
        if n < len(data):
            self._pending = data[n:]
        return True

    def _flush(self) -> None:
        if self._out:
            text = ''.join(self._out)
            self._out.clear()
            self._emit(text.encode('latin-1', 'replace'))

    # Commander::print and friends: into self._out
    def _p(self, s: str) -> None:
        if self.verbose != NOTHING:
            self._out.append(s)

    def _pl(self, s: str) -> None:
        if self.verbose != NOTHING:
            self._out.append(s + '\r\n')

    def _pv(self, s: str) -> None:
        if self.verbose == USER_FRIENDLY:
            self._out.append(s)

    def _pm(self, s: str) -> None:
        if self.verbose == MACHINE_READABLE:
            self._out.append(s)

    def _plf(self, x: float) -> None:
        self._pl(_fmt(x, self.decimal_places))

    def _err(self) -> None:
        if self.verbose != NOTHING:
            self.errors_replied += 1
        self._pl('err')

    # ---- input ----------------------------------------------------------------------------
    def _read_input(self) -> None:
        fd = self._master
        while fd is not None:
            try:
                data = os.read(fd, 4096)
            except (BlockingIOError, InterruptedError):
                return
            except OSError:
                return
            if not data:
                return
            self.rx_bytes += len(data)
            self._feed(data.decode('latin-1'))

    def _sentinel(self, ch: str) -> bool:
        """Commander::isSentinel, with its warning in user-friendly mode."""
        if ch == EOL:
            return True
        if ch == '\r':
            self._pv('Warn: \\r detected! \n')
            return True
        return False

    def _feed(self, text: str) -> None:
        buf = self._rx_buf
        for ch in text:
            buf.append(ch)
            if self._sentinel(ch):
                line = ''.join(buf)
                buf.clear()
                self._execute(line)
            if len(buf) >= MAX_COMMAND_LENGTH:
                buf.clear()
                self.lines_overrun += 1
            self._flush()

    def _execute(self, line: str) -> None:
        """Commander::run(char*): ``line`` holds its end-of-line character."""
        if line[0] in (EOL, '\r'):
            return  # an empty line: no command has this id
        self.lines_received += 1
        now = time.monotonic()
        text = line[:-1]
        self.wire_log.append((now, self.session, text))
        self._log_json({'t': now, 'session': self.session, 'rx': text})
        head, rest = line[0], line[1:]
        if head == '?':
            self._pm('?')
            self._p(self.motor_letter)
            self._p(':')
            self._pl('')
        elif head == '@':
            if not self._sentinel(rest[0]):
                self.verbose = _atoi(rest) & 0xFF
            self._pv('Verb:')
            self._pm('@')
            if self.verbose == NOTHING:
                self._pl('off!')
            elif self.verbose in (ON_REQUEST, USER_FRIENDLY):
                self._pl('on!')
            elif self.verbose == MACHINE_READABLE:
                self._pl('machine')
        elif head == '#':
            if not self._sentinel(rest[0]):
                self.decimal_places = _atoi(rest) & 0xFF
            self._pv('Decimal:')
            self._pm('#')
            self._pl(str(self.decimal_places))
        elif head == self.motor_letter:
            self._pm(head)
            self._motor(rest)

    def _motor(self, s: str) -> None:
        """Commander::motor (the subset this device models)."""
        c0 = s[0]
        if '0' <= c0 <= '9' or c0 in '+-' or self._sentinel(c0):
            self._target(s)
            return
        cmd = c0
        sub = s[1] if len(s) > 1 else '\0'
        vi = 2 if ('A' <= sub <= 'Z' or sub == '#') else 1
        get = self._sentinel(s[vi] if len(s) > vi else '\0')
        value = _atof(s[vi:])
        self._pm(cmd)
        if 'A' <= sub <= 'Z':
            self._pm(sub)
        if cmd in 'QV':
            self._pv('PID curr q| ' if cmd == 'Q' else 'PID vel| ')
            if sub == 'F':  # Commander::lpf
                get = self._sentinel(s[2] if len(s) > 2 else '\0')
                self._pv('Tf: ')
                if not get:
                    if cmd == 'Q':
                        self.cur_tf = _f32(value)
                    else:
                        self.vel_tf = _f32(value)
                self._plf(self.cur_tf if cmd == 'Q' else self.vel_tf)
            else:
                self._err()  # PID gains: not modelled
        elif cmd in 'CTE':
            self._motion(s)
        elif cmd == 'M':
            self._pv('Monitor | ')
            self._monitor_cmd(s, sub, vi, get, value)
        else:
            self._pv('unknown cmd ')
            self._err()

    def _motion(self, s: str) -> None:
        """Commander::motion: C (motion control), T (torque control), E (enable)."""
        cmd = s[0]
        sub = s[1] if len(s) > 1 else '\0'
        vi = 2 if sub == 'D' else 1
        get = self._sentinel(s[vi] if len(s) > vi else '\0')
        value = _atof(s[2:] if 'A' <= sub <= 'Z' else s[1:])
        if cmd == 'C':
            self._pv('Motion:')
            if sub == 'T':
                self._pv(' time: ')
                self._pl(str(int(self.dt * 1e6)))
            elif sub == 'D':
                self._pv(' downsample: ')
                if not get:
                    self.motion_downsample = _uint(value, 0xFFFFFFFF)
                self._pl(str(self.motion_downsample))
            else:
                if not get and 0 <= value < len(MOTION_TYPES):  # (int)value < 7
                    self.controller = int(value)
                self._pl(MOTION_TYPES[self.controller])
        elif cmd == 'T':
            self._pv('Torque: ')
            if sub == 'T':
                self._pv(' time: ')
                self._pl(str(int(self.dt * 1e6)))
            else:
                v = max(-128, min(127, int(value))) if math.isfinite(value) else 0
                if not get and 0 <= v < len(TORQUE_TYPES):
                    self.torque_controller = v
                self._pl(TORQUE_TYPES[self.torque_controller])
        else:
            self._pv('Status: ')
            if not get:
                self.enabled = 1 if value != 0 else 0
                if self.enabled and self._load_start is None:
                    self._load_start = self.steps
            self._pl(str(self.enabled))

    def _monitor_cmd(self, s: str, sub: str, vi: int, get: bool, value: float) -> None:
        if sub == 'G':
            i = _uint(value, 255)
            if i > 7:
                self._err()
                return
            self._measure_now()
            now = [
                self.target,
                self._u_applied,
                0.0,
                self._current(),
                0.0,
                self._vel_y,
                self.plant.theta,
            ]
            if i < 7:
                self._pv(MONITOR_GET[i])
                self._plf(now[i])
            else:
                self._pv('all: ')
                self._pl(';'.join(_fmt(v, self.decimal_places) for v in now))
        elif sub == 'D':
            self._pv('downsample: ')
            if not get:
                self.monitor_downsample = _uint(value, 0xFFFFFFFF)
            self._pl(str(self.monitor_downsample))
        elif sub == 'C':
            self.monitor_variables = 0
            self._pl('clear')
        elif sub == '#':
            self._pv('decimal: ')
            self.monitor_decimals = _uint(value, 255)
            self._pl(str(self.monitor_decimals))
        elif sub == 'S':
            if not get:
                mv = 0
                for i in range(7):
                    c = s[vi + i] if len(s) > vi + i else '\0'
                    if self._sentinel(c):
                        break
                    mv |= (ord(c) - 48) << (6 - i)
                self.monitor_variables = mv & 0xFF
            self._p(self._flags())
            self._pl('')
        else:
            self._err()

    def _target(self, s: str) -> None:
        """
        Commander::target.

        The first space-separated value is the target in every mode but custom.
        """
        if self._sentinel(s[0]):
            if self.verbose == MACHINE_READABLE:
                self._plf(self.target)
            return
        self.targets_received += 1
        self.targets_by_session[self.session] = self.targets_by_session.get(self.session, 0) + 1
        if self.controller != 6:  # custom: the firmware has no case for it
            self.target = _f32(_atof(s.lstrip(' ').split(' ', 1)[0]))
        self._pv('Target: ')
        self._plf(self.target)

    def _flags(self) -> str:
        mv = self.monitor_variables
        return ''.join(str((mv >> (6 - i)) & 1) for i in range(7))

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
