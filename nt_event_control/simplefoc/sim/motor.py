# SPDX-FileCopyrightText: 2026 nt_event_control maintainers
# SPDX-License-Identifier: Apache-2.0

r"""
The firmware's motor object: ``FOCMotor.cpp`` / ``BLDCMotor.cpp`` variables and monitoring.

What it keeps is what Commander reads and writes: ``enabled``, ``target``, ``controller``
(motion control), ``torque_controller``, ``motion_downsample``, ``monitor_variables``,
``monitor_downsample``, ``monitor_decimals`` and the time constants of ``LPF_velocity`` and
``LPF_current_q``.  Power-up values are the firmware's (FOCMotor.h, defaults.h) after the sketch's
``init()`` (which enables the motor): enabled with target 0, motion control 1 (velocity), torque
control 0 (voltage), monitor variables 0b1100011 (target, voltage_q, velocity, angle), monitor
downsample 100, 4 monitor decimals, both low-pass Tf 0.005 s.

:meth:`FOCMotor.monitor_line` is ``FOCMotor::monitor()``'s output: the selected variables in
firmware order, ``'\t'`` separated, ``\r\n`` ended (Arduino ``println``).
"""

from __future__ import annotations

from .arduino import print_float
from .arduino import PRINT_MAX


MOTION_TYPES = ('torque', 'vel', 'angle', 'vel open', 'angle open', 'angle nocascade', 'custom')
TORQUE_TYPES = ('volt', 'dc curr', 'foc curr', 'est. curr')
MONITOR_BITS = 7  # target, voltage_q, voltage_d, current_q, current_d, velocity, angle (bit 6..0)
MON_TARGET, MON_VOLT_Q, MON_VOLT_D, MON_CURR_Q, MON_CURR_D, MON_VEL, MON_ANGLE = (
    0x40,
    0x20,
    0x10,
    0x08,
    0x04,
    0x02,
    0x01,
)
LPF_RESET_S = 0.3  # LowPassFilter: a longer gap resets the output to the input


class FOCMotor:
    """The motor variables of the firmware, at their power-up values."""

    def __init__(self):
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
        self.monitor_cnt = 0
        self._on_enable = []

    # ---- enable / disable (BLDCMotor::enable, BLDCMotor::disable) ------------------------
    def add_enable_listener(self, fn) -> None:
        """Call ``fn()`` whenever the motor is enabled by a command."""
        self._on_enable.append(fn)

    def set_enabled(self, on: bool) -> None:
        self.enabled = 1 if on else 0
        if self.enabled:
            for fn in self._on_enable:
                fn()

    def applies_target_volts(self) -> bool:
        """Return whether the target is the q voltage: enabled, torque control, voltage mode."""
        return bool(self.enabled and self.controller == 0 and self.torque_controller == 0)

    # ---- monitoring (FOCMotor::monitor) ----------------------------------------------------
    def flags(self) -> str:
        mv = self.monitor_variables
        return ''.join(str((mv >> (6 - i)) & 1) for i in range(MONITOR_BITS))

    def monitor_line(self, values) -> bytes:
        """
        Return the monitoring line for ``values`` (target, Vq, Vd, Cq [A], Cd [A], vel, angle).

        Only the selected variables are printed; currents in mA.
        """
        mv = self.monitor_variables
        d = self.monitor_decimals
        vals = []
        if mv & MON_TARGET:
            vals.append(values[0])
        if mv & MON_VOLT_Q:
            vals.append(values[1])
        if mv & MON_VOLT_D:
            vals.append(values[2])
        if mv & MON_CURR_Q:
            vals.append(values[3] * 1000.0)
        if mv & MON_CURR_D:
            vals.append(values[4] * 1000.0)
        if mv & MON_VEL:
            vals.append(values[5])
        if mv & MON_ANGLE:
            vals.append(values[6])
        if all(-PRINT_MAX <= v <= PRINT_MAX for v in vals):  # the usual case, in one format
            text = '\t'.join([f'%.{d}f'] * len(vals)) % tuple(v + 0.0 for v in vals)
        else:
            text = '\t'.join(print_float(v, d) for v in vals)
        return (text + '\r\n').encode('ascii')
