# SPDX-FileCopyrightText: 2026 nt_event_control maintainers
# SPDX-License-Identifier: Apache-2.0

r"""
The firmware's ``Commander`` (``src/communication/Commander.cpp``), one motor registered.

* Line assembly: bytes go into a 20-byte buffer (MAX_COMMAND_LENGTH) that ends at the eol or
  ``'\r'`` (isSentinel); a buffer that fills up without one is thrown away and assembly starts
  again from the next byte (so a body of 20+ characters is lost and its tail, if any, runs as a
  command of its own).  An empty line and an id nobody registered get no reply at all.
* Commands ``@<n>`` ``#<n>`` ``?`` and, after the motor letter, the target (``M2.5``), ``E`` ``C``
  (also ``CD``, ``CT``) ``T`` ``VF`` ``QF`` ``MS`` ``MD`` ``MC`` ``MG`` ``M#``; values are parsed
  as C ``atof``/``atoi`` do and stored as 32-bit floats; replies follow Commander::print: nothing
  in verbose 0, the value in 1, a human text in 2 (the power-up default, which also prints
  ``Warn: \r detected!`` for a ``'\r'``), the value prefixed by the command letters in 3;
  floats with ``#`` decimals (3), Arduino ``println`` ends (``\r\n``).
* Limits ``MLU`` ``MLC`` ``MLV`` (get/set; setting the voltage limit does not clamp it to the
  driver's, as updateVoltageLimit does not) and PWM modulation ``MWT`` ``MWC`` (the type's name,
  ``SVPWM`` for 1; a type beyond 3 prints nothing, not even a line end).
* PID, sensor, motor-parameter and FOC-parameter commands (``MVP1``, ``MSM0.1``, ``MR0.3``...)
  reply ``err``; a real board would answer them.
* Sketch commands besides the motor (:meth:`Commander.add`, e.g. the watchdog's ``W``): the
  Commander prints the id in machine-readable mode, then the sketch's callback prints what it
  prints (through ``Serial``, whatever the verbose mode).  Every line dispatched to a sketch
  command (the motor letter too) calls ``board.sketch_command()`` first: the sketch's
  ``onMotor`` / ``onWatchdog`` feed the watchdog there.
* A reset (:meth:`Commander.reset`) empties the line buffer and returns to user-friendly replies
  with 3 decimals.
"""

from __future__ import annotations

import math

from .arduino import atof
from .arduino import atoi
from .arduino import f32
from .arduino import print_float
from .arduino import to_uint
from .motor import MODULATION_NAMES
from .motor import MOTION_TYPES
from .motor import TORQUE_TYPES


MAX_COMMAND_LENGTH = 20  # Commander.h
EOL = '\n'  # Commander(Serial) default
NOTHING, ON_REQUEST, USER_FRIENDLY, MACHINE_READABLE = 0, 1, 2, 3
MONITOR_GET = ('target: ', 'Vq: ', 'Vd: ', 'Cq: ', 'Cd: ', 'vel: ', 'angle: ')


class Commander:
    """
    Commander.cpp with one motor registered under ``motor_letter``.

    ``motor`` is the :class:`~.motor.FOCMotor`; ``board`` answers what the motor object reads
    from the hardware (``measure_all()`` for ``MMG``, ``dt`` for the loop-time commands);
    ``on_line(text)`` is called with every line run (without its end of line); replies go to
    ``out`` (a list of str) until :meth:`take_output`.
    """

    def __init__(self, motor, board, motor_letter: str = 'M', on_line=None):
        self.motor = motor
        self.board = board
        self.motor_letter = motor_letter
        self.on_line = on_line or (lambda text: None)
        self._rx_buf: list[str] = []
        self.out: list[str] = []
        self.commands = {}  # id -> callback(rest) -> text the sketch prints
        self.reset()
        # records
        self.lines_received = 0
        self.targets_received = 0
        self.lines_overrun = 0
        self.errors_replied = 0
        self._on_target = []

    def reset(self) -> None:
        """Power-up state: user-friendly replies, 3 decimals, an empty line buffer."""
        self.verbose = USER_FRIENDLY
        self.decimal_places = 3
        self._rx_buf.clear()
        self.out.clear()

    def add(self, command_id: str, callback) -> None:
        """Register a sketch command (``commander.add``); ``callback(rest)`` returns its output."""
        self.commands[command_id] = callback

    def add_target_listener(self, fn) -> None:
        """Call ``fn()`` for every target command received."""
        self._on_target.append(fn)

    def take_output(self) -> str:
        text = ''.join(self.out)
        self.out.clear()
        return text

    # ---- Commander::print and friends: into self.out -----------------------------------
    def _p(self, s: str) -> None:
        if self.verbose != NOTHING:
            self.out.append(s)

    def _pl(self, s: str) -> None:
        if self.verbose != NOTHING:
            self.out.append(s + '\r\n')

    def _pv(self, s: str) -> None:
        if self.verbose == USER_FRIENDLY:
            self.out.append(s)

    def _pm(self, s: str) -> None:
        if self.verbose == MACHINE_READABLE:
            self.out.append(s)

    def _plf(self, x: float) -> None:
        self._pl(print_float(x, self.decimal_places))

    def _err(self) -> None:
        if self.verbose != NOTHING:
            self.errors_replied += 1
        self._pl('err')

    # ---- Commander::run(Stream&): line assembly -------------------------------------------
    def _sentinel(self, ch: str) -> bool:
        """Commander::isSentinel, with its warning in user-friendly mode."""
        if ch == EOL:
            return True
        if ch == '\r':
            self._pv('Warn: \\r detected! \n')
            return True
        return False

    def feed(self, text: str, flush) -> None:
        """Assemble and run lines from received characters; ``flush(str)`` after each one."""
        buf = self._rx_buf
        for ch in text:
            buf.append(ch)
            if self._sentinel(ch):
                line = ''.join(buf)
                buf.clear()
                self.run(line)
            if len(buf) >= MAX_COMMAND_LENGTH:
                buf.clear()
                self.lines_overrun += 1
            if self.out:
                flush(self.take_output())

    # ---- Commander::run(char*) ---------------------------------------------------------------
    def run(self, line: str) -> None:
        """Execute one received line (the char* overload); it holds its end of line."""
        if line[0] in (EOL, '\r'):
            return  # an empty line: no command has this id
        self.lines_received += 1
        self.on_line(line[:-1])
        self.board.command_ran()
        head, rest = line[0], line[1:]
        if head == '?':
            self._pm('?')
            self._p(self.motor_letter)
            self._p(':')
            self._pl('')
        elif head == '@':
            if not self._sentinel(rest[0]):
                self.verbose = atoi(rest) & 0xFF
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
                self.decimal_places = atoi(rest) & 0xFF
            self._pv('Decimal:')
            self._pm('#')
            self._pl(str(self.decimal_places))
        elif head == self.motor_letter:
            self.board.sketch_command()
            self._pm(head)
            self._motor(rest)
        elif head in self.commands:
            self.board.sketch_command()
            self._pm(head)
            self.out.append(self.commands[head](rest))

    def _motor(self, s: str) -> None:
        """Commander::motor (the subset this device models)."""
        motor = self.motor
        c0 = s[0]
        if '0' <= c0 <= '9' or c0 in '+-' or self._sentinel(c0):
            self._target(s)
            return
        cmd = c0
        sub = s[1] if len(s) > 1 else '\0'
        vi = 2 if ('A' <= sub <= 'Z' or sub == '#') else 1
        get = self._sentinel(s[vi] if len(s) > vi else '\0')
        value = atof(s[vi:])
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
                        motor.cur_tf = f32(value)
                    else:
                        motor.vel_tf = f32(value)
                self._plf(motor.cur_tf if cmd == 'Q' else motor.vel_tf)
            else:
                self._err()  # PID gains: not modelled
        elif cmd in 'CTE':
            self._motion(s)
        elif cmd == 'L':
            self._limits(sub, get, value)
        elif cmd == 'W':
            self._pwm_mod(sub, get, value)
        elif cmd == 'M':
            self._pv('Monitor | ')
            self._monitor_cmd(s, sub, vi, get, value)
        else:
            self._pv('unknown cmd ')
            self._err()

    def _motion(self, s: str) -> None:
        """Commander::motion: C (motion control), T (torque control), E (enable)."""
        motor = self.motor
        cmd = s[0]
        sub = s[1] if len(s) > 1 else '\0'
        vi = 2 if sub == 'D' else 1
        get = self._sentinel(s[vi] if len(s) > vi else '\0')
        value = atof(s[2:] if 'A' <= sub <= 'Z' else s[1:])
        if cmd == 'C':
            self._pv('Motion:')
            if sub == 'T':
                self._pv(' time: ')
                self._pl(str(int(self.board.dt * 1e6)))
            elif sub == 'D':
                self._pv(' downsample: ')
                if not get:
                    motor.motion_downsample = to_uint(value, 0xFFFFFFFF)
                self._pl(str(motor.motion_downsample))
            else:
                if not get and 0 <= value < len(MOTION_TYPES):  # (int)value < 7
                    motor.controller = int(value)
                self._pl(MOTION_TYPES[motor.controller])
        elif cmd == 'T':
            self._pv('Torque: ')
            if sub == 'T':
                self._pv(' time: ')
                self._pl(str(int(self.board.dt * 1e6)))
            else:
                v = max(-128, min(127, int(value))) if math.isfinite(value) else 0
                if not get and 0 <= v < len(TORQUE_TYPES):
                    motor.torque_controller = v
                self._pl(TORQUE_TYPES[motor.torque_controller])
        else:
            self._pv('Status: ')
            if not get:
                motor.set_enabled(value != 0)
            self._pl(str(motor.enabled))

    def _limits(self, sub: str, get: bool, value: float) -> None:
        """Limits: U (voltage, updateVoltageLimit), C (current), V (velocity)."""
        motor = self.motor
        self._pv('Limits| ')
        names = {'U': ('volt: ', 'voltage_limit'), 'C': ('curr: ', 'current_limit')}
        names['V'] = ('vel: ', 'velocity_limit')
        if sub not in names:
            self._err()
            return
        label, attr = names[sub]
        self._pv(label)
        if not get:
            setattr(motor, attr, f32(value))
        self._plf(getattr(motor, attr))

    def _pwm_mod(self, sub: str, get: bool, value: float) -> None:
        """PWM modulation: T (type), C (centered)."""
        motor = self.motor
        self._pv('PWM Mod | ')
        if sub == 'T':
            self._pv('type: ')
            if not get:
                motor.foc_modulation = int(value) if math.isfinite(value) else 0
            name = MODULATION_NAMES.get(motor.foc_modulation)
            if name is not None:  # the firmware's switch has no default case
                self._pl(name)
        elif sub == 'C':
            self._pv('center: ')
            if not get:
                motor.modulation_centered = 1 if value != 0 else 0
            self._pl(str(motor.modulation_centered))
        else:
            self._err()

    def _monitor_cmd(self, s: str, sub: str, vi: int, get: bool, value: float) -> None:
        motor = self.motor
        if sub == 'G':
            i = to_uint(value, 255)
            if i > 7:
                self._err()
                return
            now = self.board.measure_all()
            if i < 7:
                self._pv(MONITOR_GET[i])
                self._plf(now[i])
            else:
                self._pv('all: ')
                self._pl(';'.join(print_float(v, self.decimal_places) for v in now))
        elif sub == 'D':
            self._pv('downsample: ')
            if not get:
                motor.monitor_downsample = to_uint(value, 0xFFFFFFFF)
            self._pl(str(motor.monitor_downsample))
        elif sub == 'C':
            motor.monitor_variables = 0
            self._pl('clear')
        elif sub == '#':
            self._pv('decimal: ')
            motor.monitor_decimals = to_uint(value, 255)
            self._pl(str(motor.monitor_decimals))
        elif sub == 'S':
            if not get:
                mv = 0
                for i in range(7):
                    c = s[vi + i] if len(s) > vi + i else '\0'
                    if self._sentinel(c):
                        break
                    mv |= (ord(c) - 48) << (6 - i)
                motor.monitor_variables = mv & 0xFF
            self._p(motor.flags())
            self._pl('')
        else:
            self._err()

    def _target(self, s: str) -> None:
        """
        Commander::target.

        The first space-separated value is the target in every mode but custom.
        """
        motor = self.motor
        if self._sentinel(s[0]):
            if self.verbose == MACHINE_READABLE:
                self._plf(motor.target)
            return
        self.targets_received += 1
        for fn in self._on_target:
            fn()
        if motor.controller != 6:  # custom: the firmware has no case for it
            motor.target = f32(atof(s.lstrip(' ').split(' ', 1)[0]))
        self._pv('Target: ')
        self._plf(motor.target)
