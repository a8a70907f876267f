# SPDX-FileCopyrightText: 2026 nt_event_control maintainers
# SPDX-License-Identifier: Apache-2.0

r"""
The SimpleFOC Commander protocol as the bridge speaks it: encoding and parsing, no I/O.

SimpleFOC's ``Commander`` (docs.simplefoc.com: commander_interface, commander_motor,
commander_target, monitoring) reads ASCII lines ``<id><rest>`` ended by ``eol``; with
``commander.add('M', onMotor)`` every motor command starts with the motor letter ``M``:

======================  =========================================  ==============================
line sent               meaning                                    machine-readable reply (``@3``)
======================  =========================================  ==============================
``\n`` ``ME0`` ``M0``    flush a partial line, disable, zero        (not checked: any mode)
``@3``                  verbose mode: machine readable             ``@machine``
``ME0`` / ``ME1``       disable / enable the motor                 ``ME0`` / ``ME1``
``ME``                  enable state (status poll)                 ``ME0`` / ``ME1``
``MC0``                 motion control: torque                     ``MCtorque``
``MT0``                 torque control: voltage                    ``MTvolt``
``M0.000``              zero target                                ``M0.000``
``MWT1``                modulation: space vector PWM               ``MWTSVPWM``
``MLU``                 voltage limit [V] (read back)              ``MLU13.856``
``#6`` / ``#3``         reply decimals (to read Tf back exactly)   ``#6`` / ``#3``
``MVF0.000001``         velocity low-pass Tf [s]                   ``MVF0.000001``
``MQF0.000001``         q-current low-pass Tf [s]                  ``MQF0.000001``
``MM#3``                monitoring decimals                        ``MM3``
``MMS0101010``          monitored variables (7 flags, see below)   ``MMS0101010``
``MMD10``               monitoring downsample                      ``MMD10``
``M2.500``              the target: in torque/voltage mode u_q [V] ``M2.500``
``WT``                  the sketch's watchdog timeout [ms]         ``WT100`` (none: no watchdog)
``WS``                  did the watchdog disable the motor since   ``WS0`` / ``WS1``
                        the last ``ME1``?
``W``                   the watchdog's keep-alive                  ``W``
======================  =========================================  ==============================

The ``W`` lines are the shipped sketch's command watchdog (``commander.add('W', onWatchdog)``,
doc/board_watchdog.md): every line dispatched to ``M`` or ``W`` feeds it; when the motor is
enabled and nothing fed it for more than the timeout, the board zeroes the target, disables the
motor and prints ``WD:expired``.  A Commander without it answers ``WT`` with nothing at all.

(The docs' table lists ``E 0 - enable, 1 - disable``; the firmware does the opposite:
``Commander::motion`` calls ``enable()`` for a non-zero value.  The bridge follows the
firmware.)

Monitoring: ``motor.monitor()`` prints, every ``monitor_downsample`` loop calls, one line
of the selected variables in this fixed order, separated by ``\t`` and ended by ``\r\n``:
target, voltage.q [V], voltage.d [V], current.q [mA], current.d [mA], shaft velocity
[rad/s], shaft angle [rad].  A monitoring line holds numbers only, so it starts with a digit,
a sign or a point; a reply in machine-readable mode starts with the motor letter or ``@``
(an error reply ends in ``err``, e.g. ``MQFerr``), and anything else (``SimpleFOCDebug``
text, ``Warn: \r detected!``) starts with a letter too: the two never mix up.
Commander lines are limited to 20 bytes (MAX_COMMAND_LENGTH); the longest the bridge sends
is ``MVF0.000001`` (11).

Firmware text the bridge recognises (:func:`classify_text`): the boot messages of
``SimpleFOCDebug`` (``MOT: Init``, ``MOT:Ready.``, ``ERR-MOT:No current sense.``...), printed
only from ``setup()``, and the user-friendly replies of a Commander in its power-up verbose mode
(``Status: 1``, ``Target: 2.500``): while running, either means the board reset.

A low-pass Tf of exactly 0 is refused: ``alpha = Tf / (Tf + dt)`` is 0 / 0 = NaN when two filter
calls fall in the same microsecond, and the NaN then stays in the filter for good
(``lowpass_filter.cpp``); 1 us (:data:`MIN_LPF_TF_S`) filters nothing at a 50 us loop
(alpha = 0.02) and holds the last value when dt = 0.
"""

from __future__ import annotations

from dataclasses import dataclass
import math
import re

from ..core.errors import ParameterError


# Firmware order of the monitoring flags (motor.monitor_variables, bit 6 .. bit 0).
MONITOR_ORDER = ('target', 'voltage_q', 'voltage_d', 'current_q', 'current_d', 'velocity', 'angle')
MONITOR_UNITS = {
    'target': 'V',
    'voltage_q': 'V',
    'voltage_d': 'V',
    'current_q': 'mA',
    'current_d': 'mA',
    'velocity': 'rad/s',
    'angle': 'rad',
}
REQUIRED_VARIABLES = ('current_q', 'velocity')  # the paper's states x1 (speed) and x2 (i_q)
EOLS = {'\n': 'newline', '\r': 'carriage return'}

MIN_LPF_TF_S = 1e-6  # the smallest low-pass Tf the bridge sends (0 can make the filter NaN)
WATCHDOG_ID = 'W'  # the sketch's watchdog command (commander.add('W', onWatchdog))
WATCHDOG_EXPIRED = 'WD:expired'  # printed once by the board when its watchdog disabled the motor
BANNER_PREFIXES = ('MOT:', 'ERR-MOT:', 'WARN-MOT:')  # SimpleFOCDebug, printed by setup() only
USER_FRIENDLY_PREFIXES = ('Status: ', 'Target: ', 'Verb:', 'Monitor | ', 'Motion:', 'Torque: ')
BANNER, USER_FRIENDLY, ERROR_REPLY, OTHER = 'banner', 'user_friendly', 'error', 'other'

# Causes of a dropped input line (counted by the link, never published).
PARTIAL, MALFORMED, OUT_OF_RANGE = 'partial', 'malformed', 'out_of_range'

_NUMBER = re.compile(r'^[+-]?(\d+\.?\d*|\.\d+)([eE][+-]?\d+)?$')


@dataclass(frozen=True)
class CommanderConfig:
    """What the bridge tells the firmware and how it reads the answers.  Checked on creation."""

    motor_letter: str = 'M'
    eol: str = '\n'
    monitor_variables: tuple = ('voltage_q', 'current_q', 'velocity')
    monitor_downsample: int = 10
    monitor_decimals: int = 3
    target_decimals: int = 3
    velocity_lpf_tf_s: float = MIN_LPF_TF_S  # < 0: leave the firmware's value
    current_lpf_tf_s: float = MIN_LPF_TF_S  # < 0: leave the firmware's value
    # the firmware's motor.voltage_limit must read back as this (MLU); None: not checked
    voltage_limit_v: float | None = None
    voltage_limit_tolerance: float = 0.01  # relative
    # plausibility limits of monitored values; a line beyond them is dropped (out_of_range)
    max_abs_velocity_rad_s: float = 1500.0
    max_abs_current_a: float = 60.0
    max_abs_voltage_v: float = 60.0

    def __post_init__(self):
        letter = self.motor_letter
        if not (
            isinstance(letter, str) and len(letter) == 1 and letter.isalpha() and letter.isupper()
        ):
            raise ParameterError(
                'motor_letter',
                f'must be one upper-case letter (the id given to commander.add), got {letter!r}',
            )
        if letter == WATCHDOG_ID:
            raise ParameterError(
                'motor_letter', f"must not be {WATCHDOG_ID!r}: the sketch's watchdog command id"
            )
        if self.eol not in EOLS:
            raise ParameterError(
                'line_ending', f"must be '\\n' or '\\r' (the Commander's eol), got {self.eol!r}"
            )
        variables = tuple(self.monitor_variables)
        unknown = [v for v in variables if v not in MONITOR_ORDER]
        if unknown:
            raise ParameterError(
                'monitor_variables', f"unknown {unknown}; known: {', '.join(MONITOR_ORDER)}"
            )
        if len(set(variables)) != len(variables):
            raise ParameterError('monitor_variables', f'repeated entries in {list(variables)}')
        missing = [v for v in REQUIRED_VARIABLES if v not in variables]
        if missing:
            raise ParameterError(
                'monitor_variables',
                f"must include {', '.join(REQUIRED_VARIABLES)} (the "
                f'measured speed and i_q); missing {missing}',
            )
        # the firmware prints in its own order whatever order was asked for
        object.__setattr__(
            self, 'monitor_variables', tuple(v for v in MONITOR_ORDER if v in variables)
        )
        if (
            isinstance(self.monitor_downsample, bool)
            or not isinstance(self.monitor_downsample, int)
            or not 1 <= self.monitor_downsample <= 65535
        ):
            raise ParameterError(
                'monitor_downsample',
                f'must be an integer in 1..65535 (loop calls per '
                f'monitoring line), got {self.monitor_downsample!r}',
            )
        for name in ('target_decimals', 'monitor_decimals'):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int) or not 0 <= v <= 6:
                raise ParameterError(name, f'must be an integer in 0..6, got {v!r}')
        for name in ('velocity_lpf_tf_s', 'current_lpf_tf_s'):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v)) or 0 <= v < MIN_LPF_TF_S:
                raise ParameterError(
                    name,
                    f"must be >= {MIN_LPF_TF_S:g} s, or < 0 to leave the firmware's value; "
                    f'got {v!r} (0 can turn the firmware filter into NaN for good: '
                    f'lowpass_filter.cpp, 0 / 0 when two calls fall in the same microsecond)',
                )
            if v >= 0 and round(v, 6) != v:
                raise ParameterError(
                    name, f'must be a whole number of microseconds (sent as {v:.6f}), got {v!r}'
                )
        v = self.voltage_limit_v
        if v is not None and not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
            raise ParameterError('voltage_limit_v', f'must be > 0 V, got {v!r}')
        for name in ('max_abs_velocity_rad_s', 'max_abs_current_a', 'max_abs_voltage_v'):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
                raise ParameterError(name, f'must be > 0, got {v!r}')

    # ---- lines the bridge sends -------------------------------------------------------
    def line(self, body: str) -> bytes:
        return (body + self.eol).encode('ascii')

    def target(self, u_q_volts: float) -> bytes:
        r"""Return the target command for a q-axis voltage, e.g. ``b"M2.500\n"``."""
        if not math.isfinite(u_q_volts):
            raise ValueError(f'target must be finite, got {u_q_volts!r}')
        return self.line(
            f'{self.motor_letter}{self.sent_value(u_q_volts):.{self.target_decimals}f}'
        )

    def sent_value(self, u_q_volts: float) -> float:
        """Return the value the firmware receives: u_q rounded to ``target_decimals``."""
        v = round(float(u_q_volts), self.target_decimals)
        return 0.0 if v == 0 else v  # no "-0.000" on the wire

    def enable(self, on: bool) -> bytes:
        return self.line(f'{self.motor_letter}E{1 if on else 0}')

    @property
    def monitor_flags(self) -> str:
        return ''.join('1' if v in self.monitor_variables else '0' for v in MONITOR_ORDER)

    def flush_preamble(self) -> bytes:
        """
        Return the bytes written first on every (re)connection, before ``@3``.

        A bare end of line ends whatever partial line the Commander's buffer holds (a target cut
        by an unplug, say), so it cannot join the next command; ``ME0`` and ``M0`` follow at once,
        in the same ``command.run()``, so whatever that line set is never applied.  Replies are
        not checked (the board may not be in machine-readable mode yet).
        """
        return self.eol.encode('ascii') + self.enable(False) + self.target(0.0)

    def setup_sequence(self) -> list:
        """
        (line, expected reply) in the order the bridge configures the firmware, motor disabled.

        The reply is a regular expression the machine-readable answer must match in full;
        :meth:`check_reply` then checks the values that must be equal.
        """
        m = re.escape(self.motor_letter)
        ml = self.motor_letter
        num = r'[+-]?\d+(\.\d*)?'
        seq = [
            (self.line('@3'), r'@machine'),
            (self.enable(False), rf'{m}E0'),
            (self.line(f'{ml}C0'), rf'{m}Ctorque'),
            (self.line(f'{ml}T0'), rf'{m}Tvolt'),
            (self.target(0.0), rf'{m}{num}'),
            (self.line(f'{ml}WT1'), rf'{m}WTSVPWM'),
        ]
        if self.voltage_limit_v is not None:
            seq.append((self.line(f'{ml}LU'), rf'{m}LU{num}'))
        filters = [
            (f'{ml}{k}F{tf:.6f}', rf'{m}{k}F{tf:.6f}')
            for k, tf in (('V', self.velocity_lpf_tf_s), ('Q', self.current_lpf_tf_s))
            if tf >= 0
        ]
        if filters:  # 6 reply decimals to read the Tf back exactly, then the usual 3
            seq.append((self.line('#6'), r'#6'))
            seq += [(self.line(body), rx.replace('.', r'\.')) for body, rx in filters]
            seq.append((self.line('#3'), r'#3'))
        seq += [
            (self.line(f'{ml}M#{self.monitor_decimals}'), rf'{m}M{self.monitor_decimals}'),
            (self.line(f'{ml}MS{self.monitor_flags}'), rf'{m}MS{self.monitor_flags}'),
            (self.line(f'{ml}MD{self.monitor_downsample}'), rf'{m}MD{self.monitor_downsample}'),
        ]
        return seq

    def check_reply(self, line: bytes, text: str):
        """Return why a matching reply is still wrong (the voltage limit), or None."""
        if self.voltage_limit_v is None or line != self.line(f'{self.motor_letter}LU'):
            return None
        got = float(text[3:])
        want = self.voltage_limit_v
        if abs(got - want) > self.voltage_limit_tolerance * want:
            return (
                f"the firmware's voltage limit (motor.voltage_limit, MLU) is {got:g} V but "
                f'bus_voltage_v / sqrt(3) = {want:.3f} V is what the controller and its model '
                f'use: set driver.voltage_power_supply = driver.voltage_limit = bus voltage and '
                f'motor.voltage_limit = bus / sqrt(3) in the sketch (the defaults are 12 V: on a '
                f'24 V bus every commanded volt would be applied twice)'
            )
        return None

    def status_query(self) -> bytes:
        """Return ``ME``: the enable state, answered ``ME0`` / ``ME1`` in machine-readable mode."""
        return self.line(f'{self.motor_letter}E')

    def watchdog_keepalive(self) -> bytes:
        """Return the watchdog's keep-alive ``W``: it feeds the board's watchdog, nothing else."""
        return self.line(WATCHDOG_ID)

    def watchdog_timeout_query(self) -> bytes:
        """Return ``WT``: answered ``WT<timeout_ms>`` by a sketch with the watchdog."""
        return self.line(WATCHDOG_ID + 'T')

    def watchdog_state_query(self) -> bytes:
        """Return ``WS``: ``WS1`` if the watchdog disabled the motor since the last ``ME1``."""
        return self.line(WATCHDOG_ID + 'S')

    def enable_reply(self, text: str):
        """Return 0 or 1 for a machine-readable enable reply (``ME0``), else None."""
        if len(text) == 3 and text[0] == self.motor_letter and text[1] == 'E' and text[2] in '01':
            return int(text[2])
        return None

    def is_target_reply(self, text: str) -> bool:
        """Return whether ``text`` is a machine-readable echo of a target command (``M2.500``)."""
        return (
            len(text) > 1 and text[0] == self.motor_letter and _NUMBER.match(text[1:]) is not None
        )

    # ---- lines the firmware sends -----------------------------------------------------
    def parse_monitor(self, text: str):
        """
        Parse a monitoring line -> :class:`MonitorSample`, or raise :class:`DroppedLine`.

        The raised :class:`DroppedLine` carries its cause.
        """
        fields = text.split('\t')
        if len(fields) != len(self.monitor_variables):
            raise DroppedLine(
                PARTIAL,
                f'{len(fields)} fields, expected {len(self.monitor_variables)} '
                f"({', '.join(self.monitor_variables)})",
            )
        values = {}
        for name, f in zip(self.monitor_variables, fields):
            if _NUMBER.match(f) is None:
                raise DroppedLine(MALFORMED, f'{name} field {f!r} is not a number')
            values[name] = float(f)
        velocity = values['velocity']
        current_a = values['current_q'] / 1000.0
        if not all(math.isfinite(v) for v in values.values()):
            raise DroppedLine(OUT_OF_RANGE, f'non-finite value in {values}')
        if abs(velocity) > self.max_abs_velocity_rad_s:
            raise DroppedLine(
                OUT_OF_RANGE,
                f'|velocity| {abs(velocity):g} rad/s > {self.max_abs_velocity_rad_s:g}',
            )
        if abs(current_a) > self.max_abs_current_a:
            raise DroppedLine(
                OUT_OF_RANGE, f'|current_q| {abs(current_a):g} A > {self.max_abs_current_a:g}'
            )
        u_q = values.get('voltage_q')
        if u_q is not None and abs(u_q) > self.max_abs_voltage_v:
            raise DroppedLine(
                OUT_OF_RANGE, f'|voltage_q| {abs(u_q):g} V > {self.max_abs_voltage_v:g}'
            )
        return MonitorSample(
            velocity_rad_s=velocity,
            current_q_a=current_a,
            angle_rad=values.get('angle'),
            voltage_q_v=u_q,
        )

    def worst_case_line_bytes(self) -> int:
        """
        Return the longest monitoring line within the plausibility limits, CR LF included.

        Each field at its limit with a sign (current in mA); the angle grows without bound, so
        its field is as wide as Arduino's Print writes a float before it says ``ovf``.
        """
        d = self.monitor_decimals
        limits = {
            'target': self.max_abs_voltage_v,
            'voltage_q': self.max_abs_voltage_v,
            'voltage_d': self.max_abs_voltage_v,
            'current_q': 1000.0 * self.max_abs_current_a,
            'current_d': 1000.0 * self.max_abs_current_a,
            'velocity': self.max_abs_velocity_rad_s,
            'angle': 4294967040.0,
        }
        widths = [len(f'{-limits[v]:.{d}f}') for v in self.monitor_variables]
        return sum(widths) + len(widths) - 1 + 2

    def worst_case_echo_bytes(self) -> int:
        """Return the longest target echo (``M-13.856`` CR LF) at the voltage limit."""
        return len(self.target(-self.max_abs_voltage_v)) - len(self.eol) + 2

    def monitor_line(self, values: dict, decimals: int | None = None) -> bytes:
        """
        Return a monitoring line as the firmware prints it.

        Used by the simulated device and the bandwidth figures.  ``values`` in firmware units
        (current in mA).
        """
        d = self.monitor_decimals if decimals is None else decimals
        return ('\t'.join(f'{values[v]:.{d}f}' for v in self.monitor_variables) + '\r\n').encode(
            'ascii'
        )


class DroppedLine(ValueError):
    """An input line that is not published; ``cause`` is PARTIAL, MALFORMED or OUT_OF_RANGE."""

    def __init__(self, cause: str, reason: str):
        self.cause = cause
        super().__init__(reason)


@dataclass(frozen=True)
class MonitorSample:
    """One monitoring line in SI units; None where the variable is not monitored."""

    velocity_rad_s: float
    current_q_a: float
    angle_rad: float | None = None
    voltage_q_v: float | None = None


def classify_text(text: str, motor_letter: str = 'M') -> str:
    """
    Return what a non-numeric line from the board is: BANNER, USER_FRIENDLY, ERROR_REPLY, OTHER.

    BANNER: a boot message of SimpleFOCDebug (``MOT: Init``); USER_FRIENDLY: a reply of a
    Commander in its power-up verbose mode (``Status: 1``); ERROR_REPLY: ``err`` or ``MQFerr``.
    """
    if text.startswith(BANNER_PREFIXES):
        return BANNER
    if text.startswith(USER_FRIENDLY_PREFIXES):
        return USER_FRIENDLY
    if text.endswith('err'):
        return ERROR_REPLY
    return OTHER


def bits_per_second(bytes_per_second: float, bits_per_byte: int = 10) -> float:
    """Line rate of a UART stream: 8N1 framing puts 10 bits on the wire per byte."""
    return bytes_per_second * bits_per_byte
