# SPDX-FileCopyrightText: 2026 nt_event_control maintainers
# SPDX-License-Identifier: Apache-2.0

r"""
The firmware's motor object: ``FOCMotor.cpp`` / ``BLDCMotor.cpp`` variables and monitoring.

What it keeps is what Commander reads and writes and what ``monitor()`` prints: ``enabled``,
``target``, ``controller`` (motion control), ``torque_controller``, ``voltage.q``,
``voltage_limit``, ``foc_modulation``, the monitoring settings and the low-pass filters
``LPF_velocity`` and ``LPF_current_q`` (``lowpass_filter.cpp``).  Constructor values are the
firmware's (FOCMotor.h, defaults.h); :meth:`FOCMotor.power_up` then applies what the sketch sets
before ``init()`` and what ``init()`` does to the limits.

Firmware behaviours this object reproduces, with their source:

* ``voltage.q`` is written only by ``loopFOC()`` while enabled, as the target clamped to
  ``voltage_limit`` (torque control, voltage mode).  After ``disable()`` it keeps its last value,
  and ``monitor()`` keeps printing it although the driver applies nothing (FOCMotor.cpp).
* ``init()`` clamps ``voltage_limit`` to the driver's limit; ``MLU`` (updateVoltageLimit) does
  not (BLDCMotor.cpp, FOCMotor.cpp).
* ``monitor()`` prints every ``monitor_downsample`` calls, and every ``monitor_downsample + 1``
  calls before v2.3.3 (``monitor_cnt++ < monitor_downsample``); current_q is the current sense's
  reading through ``LPF_current_q``, and exactly 0 without a current sense (``motor.current``,
  which voltage mode never updates).
* ``LowPassFilter``: ``alpha = Tf / (Tf + dt)`` with dt from ``micros()``; a gap over 0.3 s
  resets it; with Tf = 0 two calls in the same microsecond give 0 / 0 = NaN, and a NaN stays in
  the filter for good (``lowpass_filter.cpp``).

Not modelled: the velocity and angle loops (in any mode but torque/voltage the board applies 0
V), PID gains, sensor offsets and motor parameters (those commands reply ``err``), the sensor's
``min_elapsed_time`` (Sensor.cpp updates the velocity at most every 100 us; here it is the plant's
speed at every loop call), voltage_d and current_d (0).
"""

from __future__ import annotations

import math

from .arduino import f32
from .arduino import print_float
from .arduino import PRINT_MAX
from .sketch import DEF_POWER_SUPPLY_V


MOTION_TYPES = ('torque', 'vel', 'angle', 'vel open', 'angle open', 'angle nocascade', 'custom')
TORQUE_TYPES = ('volt', 'dc curr', 'foc curr', 'est. curr')
MODULATION_NAMES = {0: 'SinePWM', 1: 'SVPWM', 2: 'Trap 120', 3: 'Trap 150'}
SINE_PWM, SPACE_VECTOR_PWM = 0, 1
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
DEF_VEL_FILTER_TF_S = 0.005  # defaults.h
DEF_CURR_FILTER_TF_S = 0.005  # defaults.h (the AVR value; 1/(2 pi 300 Hz) elsewhere)
DEF_CURRENT_LIM_A = 2.0
DEF_VEL_LIM_RAD_S = 20.0
DEF_MON_DOWNSAMPLE = 100


def lpf_alpha(tf: float, dt: float) -> float:
    """Return ``Tf / (Tf + dt)`` as the firmware computes it (0 / 0 is NaN, not an error)."""
    s = tf + dt
    return tf / s if s != 0.0 else math.nan


class LowPassFilter:
    """``lowpass_filter.cpp`` with an adaptive sampling time (Ts not set), microsecond clock."""

    def __init__(self, tf: float, now_us: int = 0):
        self.tf = f32(tf)
        self.y_prev = 0.0
        self.timestamp_prev_us = now_us

    def __call__(self, x: float, now_us: int) -> float:
        dt = (now_us - self.timestamp_prev_us) * 1e-6
        if dt < 0.0:
            dt = 1e-3
        elif dt > LPF_RESET_S:
            self.y_prev = x
            self.timestamp_prev_us = now_us
            return x
        self.timestamp_prev_us = now_us
        a = lpf_alpha(self.tf, dt)
        y = a * self.y_prev + (1.0 - a) * x
        self.y_prev = y
        return y


class FOCMotor:
    """The motor variables of the firmware (constructor values until :meth:`power_up`)."""

    def __init__(self, version: tuple = (2, 4, 0)):
        self._on_enable = []
        self._construct(version)
        self.enabled = 1  # a board already booted: init() has enabled it

    def _construct(self, version: tuple) -> None:
        """FOCMotor::FOCMotor, BLDCMotor::BLDCMotor and the member initialisers."""
        self.version = tuple(version)
        self.enabled = 0
        self.target = 0.0
        self.controller = 1
        self.torque_controller = 0
        self.motion_downsample = 0
        self.monitor_variables = 0b1100011
        self.monitor_downsample = DEF_MON_DOWNSAMPLE
        self.monitor_decimals = 4
        self.monitor_cnt = 0
        self.voltage_q = 0.0
        self.voltage_limit = DEF_POWER_SUPPLY_V
        self.current_limit = DEF_CURRENT_LIM_A
        self.velocity_limit = DEF_VEL_LIM_RAD_S
        self.foc_modulation = SINE_PWM
        self.modulation_centered = 1
        self.lpf_velocity = LowPassFilter(DEF_VEL_FILTER_TF_S)
        self.lpf_current_q = LowPassFilter(DEF_CURR_FILTER_TF_S)
        self.current_sense = True
        self.driver_voltage_limit = DEF_POWER_SUPPLY_V

    def power_up(self, sketch, bus_voltage_v: float) -> None:
        """
        Construct, then apply what ``setup()`` sets and what ``init()`` does to the limits.

        ``enabled`` stays 0: the boot enables the motor (``init()``, "Enable driver.").
        """
        self._construct(sketch.version)
        if sketch.controller_torque_voltage:
            self.controller, self.torque_controller = 0, 0
        self.monitor_downsample = sketch.monitor_downsample
        self.current_sense = sketch.current_sense
        self.foc_modulation = MODULATIONS_BY_NAME[sketch.modulation]
        supply = _or(sketch.voltage_power_supply_v, bus_voltage_v)
        self.driver_voltage_limit = _or(sketch.driver_voltage_limit_v, supply)
        limit = _or(sketch.motor_voltage_limit_v, bus_voltage_v / math.sqrt(3.0))
        self.voltage_limit = f32(min(limit, self.driver_voltage_limit))  # BLDCMotor::init

    # ---- Commander-facing -----------------------------------------------------------------
    @property
    def vel_tf(self) -> float:
        return self.lpf_velocity.tf

    @vel_tf.setter
    def vel_tf(self, value: float) -> None:
        self.lpf_velocity.tf = f32(value)

    @property
    def cur_tf(self) -> float:
        return self.lpf_current_q.tf

    @cur_tf.setter
    def cur_tf(self, value: float) -> None:
        self.lpf_current_q.tf = f32(value)

    def add_enable_listener(self, fn) -> None:
        """Call ``fn()`` whenever the motor is enabled."""
        self._on_enable.append(fn)

    def set_enabled(self, on: bool) -> None:
        """BLDCMotor::enable / disable (the driver side is the board's)."""
        self.enabled = 1 if on else 0
        if self.enabled:
            for fn in self._on_enable:
                fn()

    # ---- the loop ---------------------------------------------------------------------------
    def loop_foc(self) -> None:
        """Set voltage.q as move() and loopFOC() do; nothing while disabled (it goes stale)."""
        if not self.enabled:
            return
        if self.controller == 0 and self.torque_controller == 0:
            lim = self.voltage_limit
            t = self.target
            self.voltage_q = lim if t > lim else -lim if t < -lim else t
        else:
            self.voltage_q = 0.0  # velocity/angle loops are not modelled

    def monitor_top(self) -> int:
        """Return the last value of monitor_cnt that does not print (the version's rule)."""
        ds = self.monitor_downsample
        return ds - 1 if self.version >= (2, 3, 3) else ds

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


MODULATIONS_BY_NAME = {'SinePWM': SINE_PWM, 'SpaceVectorPWM': SPACE_VECTOR_PWM}


def _or(value, default):
    return default if value is None else float(value)
