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
``@3``                  verbose mode: machine readable             ``@machine``
``ME0`` / ``ME1``       disable / enable the motor                 ``ME0`` / ``ME1``
``MC0``                 motion control: torque                     ``MCtorque``
``MT0``                 torque control: voltage                    ``MTvolt``
``MVF0`` / ``MQF0``     velocity / q-current low-pass Tf [s]       ``MVF0.000`` / ``MQF0.000``
``MMS0101011``          monitored variables (7 flags, see below)   ``MMS0101011``
``MMD10``               monitoring downsample                      ``MMD10``
``M2.500``              the target: in torque/voltage mode u_q [V] ``M2.500``
======================  =========================================  ==============================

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
is ``MVF0.000000`` (11).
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

# Causes of a dropped input line (counted by the link, never published).
PARTIAL, MALFORMED, OUT_OF_RANGE = 'partial', 'malformed', 'out_of_range'

_NUMBER = re.compile(r'^[+-]?(\d+\.?\d*|\.\d+)([eE][+-]?\d+)?$')


@dataclass(frozen=True)
class CommanderConfig:
    """What the bridge tells the firmware and how it reads the answers.  Checked on creation."""

    motor_letter: str = 'M'
    eol: str = '\n'
    monitor_variables: tuple = ('voltage_q', 'current_q', 'velocity', 'angle')
    monitor_downsample: int = 10
    target_decimals: int = 3
    velocity_lpf_tf_s: float = 0.0  # < 0: leave the firmware's value
    current_lpf_tf_s: float = 0.0  # < 0: leave the firmware's value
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
        if self.eol not in EOLS:
            raise ParameterError(
                'line_ending', f"must be '\\n' or '\\r' (the Commander's eol), got {self.eol!r}"
            )
        variables = tuple(self.monitor_variables)
        unknown = [v for v in variables if v not in MONITOR_ORDER]
        if unknown:
            raise ParameterError(
                'monitor_variables', f'unknown {unknown}; known: {", ".join(MONITOR_ORDER)}'
            )
        if len(set(variables)) != len(variables):
            raise ParameterError('monitor_variables', f'repeated entries in {list(variables)}')
        missing = [v for v in REQUIRED_VARIABLES if v not in variables]
        if missing:
            raise ParameterError(
                'monitor_variables',
                f'must include {", ".join(REQUIRED_VARIABLES)} (the '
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
        if (
            isinstance(self.target_decimals, bool)
            or not isinstance(self.target_decimals, int)
            or not 0 <= self.target_decimals <= 6
        ):
            raise ParameterError(
                'target_decimals', f'must be an integer in 0..6, got {self.target_decimals!r}'
            )
        for name in ('velocity_lpf_tf_s', 'current_lpf_tf_s'):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v)):
                raise ParameterError(
                    name,
                    f"must be a finite number of seconds (< 0: leave the firmware's "
                    f'value), got {v!r}',
                )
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

    def setup_sequence(self) -> list:
        """
        (line, expected reply) in the order the bridge configures the firmware, motor disabled.

        The reply is a regular expression the machine-readable answer must match in full.
        """
        m = re.escape(self.motor_letter)
        num = r'[+-]?\d+(\.\d*)?'
        seq = [
            (self.line('@3'), r'@machine'),
            (self.enable(False), rf'{m}E0'),
            (self.line(f'{self.motor_letter}C0'), rf'{m}Ctorque'),
            (self.line(f'{self.motor_letter}T0'), rf'{m}Tvolt'),
            (self.target(0.0), rf'{m}{num}'),
        ]
        if self.velocity_lpf_tf_s >= 0:
            seq.append(
                (self.line(f'{self.motor_letter}VF{self.velocity_lpf_tf_s:.6f}'), rf'{m}VF{num}')
            )
        if self.current_lpf_tf_s >= 0:
            seq.append(
                (self.line(f'{self.motor_letter}QF{self.current_lpf_tf_s:.6f}'), rf'{m}QF{num}')
            )
        seq += [
            (
                self.line(f'{self.motor_letter}MS{self.monitor_flags}'),
                rf'{m}MS{self.monitor_flags}',
            ),
            (
                self.line(f'{self.motor_letter}MD{self.monitor_downsample}'),
                rf'{m}MD{self.monitor_downsample}',
            ),
        ]
        return seq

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
                f'({", ".join(self.monitor_variables)})',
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

    def monitor_line(self, values: dict, decimals: int = 4) -> bytes:
        """
        Return a monitoring line as the firmware prints it.

        Used by the simulated device and the bandwidth figures.  ``values`` in firmware units
        (current in mA).
        """
        return (
            '\t'.join(f'{values[v]:.{decimals}f}' for v in self.monitor_variables) + '\r\n'
        ).encode('ascii')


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


def bits_per_second(bytes_per_second: float, bits_per_byte: int = 10) -> float:
    """Line rate of a UART stream: 8N1 framing puts 10 bits on the wire per byte."""
    return bytes_per_second * bits_per_byte
