# SPDX-FileCopyrightText: 2026 nt_event_control maintainers
# SPDX-License-Identifier: Apache-2.0

"""
What runs on the simulated board: the sketch's settings and the firmware version it was built with.

:data:`README_SKETCH` is the sketch of the README ("SimpleFOC hardware bridge"): a paced 20 kHz
loop, a current sense, the driver and the motor limits set from the bus voltage, space-vector
modulation, monitoring off until the bridge sends ``MMD``, the command watchdog
(``WATCHDOG_TIMEOUT_MS``, doc/board_watchdog.md).  :data:`FIRMWARE_DEFAULTS` is a sketch
that sets none of it, so the board runs with the firmware's own defaults (``defaults.h``,
``FOCMotor.h``: a 12 V supply and voltage limit, sine PWM, velocity control, monitoring of target,
voltage_q, velocity and angle every 100 calls), a free-running ``loop()`` and no watchdog (no
``W`` command registered: the Commander does not answer it).  Both are
:class:`Sketch` values; ``--sketch NAME=VALUE`` (process form) changes one field.
"""

from __future__ import annotations

from dataclasses import dataclass
from dataclasses import fields
from dataclasses import replace
import math

from ...core.errors import ParameterError


PACINGS = ('paced', 'free')
MODULATIONS = ('SinePWM', 'SpaceVectorPWM')
DEF_POWER_SUPPLY_V = 12.0  # defaults.h: DEF_POWER_SUPPLY, also FOCMotor's voltage_limit
WATCHDOG_TIMEOUT_MS = 100  # the shipped sketch's default (doc/board_watchdog.md: why 100 ms)


@dataclass(frozen=True)
class Sketch:
    """
    The sketch's settings (None: derived from the params file's motor data, see each field).

    * ``firmware_version``: Arduino-FOC release as ``'major.minor.patch'``.  Before 2.3.3,
      ``FOCMotor::monitor()`` prints every ``monitor_downsample + 1`` calls (FOCMotor.cpp).
    * ``pacing``: ``'paced'`` (the README sketch: one ``loop()`` every loop period on a
      ``micros()`` deadline) or ``'free'`` (``loop()`` as fast as it runs: an iteration that
      prints a monitoring line or runs a command takes two loop periods instead of one -- an
      illustrative cost, not a measured MCU's).
    * ``monitor_downsample``: what ``setup()`` leaves in ``motor.monitor_downsample`` (0: silent
      until the bridge sends ``MMD``; the firmware default is 100).
    * ``controller_torque_voltage``: ``setup()`` selects torque control in voltage mode (the
      firmware default is velocity control).
    * ``current_sense``: a current sense is linked.  Without one, voltage mode never updates
      ``motor.current``, so current_q is printed as exactly 0 (FOCMotor::monitor).
    * ``voltage_power_supply_v``, ``driver_voltage_limit_v``: the driver's settings (None: the
      bus voltage; the firmware default is 12 V).  The PWM duty is the firmware's volts over
      ``voltage_power_supply_v``, so a wrong value scales every volt applied (BLDCDriver).
    * ``motor_voltage_limit_v``: ``motor.voltage_limit`` before ``init()``, which clamps it to the
      driver's limit (None: bus / sqrt(3); the firmware default is 12 V).
    * ``modulation``: ``motor.foc_modulation``; sine PWM is linear up to half the driver's limit,
      space vector up to 1/sqrt(3) of it (BLDCMotor::setPhaseVoltage).
    * ``driver_enable_pin``: ``BLDCMotor::disable()`` pulls the driver's enable pin low, so the
      phases float and the motor coasts; without one only the PWM goes to 0 and the windings are
      shorted (0 V).
    * ``debug``: ``useMonitoring()`` enables SimpleFOCDebug, which prints the boot messages
      (``MOT: Init`` ...).
    * ``align_sensor``: ``initFOC()`` runs the sensor alignment (not skipped by a sketch that sets
      ``sensor_direction`` and ``zero_electric_angle``).
    * ``reset_on_open``: the board resets when its serial port is opened (the DTR-driven
      auto-reset of Arduino-style boards with a USB-UART; Linux asserts DTR on every open).
    * ``rx_buffer_bytes``: the UART's receive ring (64 on AVR and STM32duino); bytes that arrive
      while ``loop()`` does not run (boot) and find it full are lost.  0: no limit (native USB,
      whose host side waits).
    * ``extra_velocity_read``: the sketch calls ``motor.shaftVelocity()`` itself right after
      ``move()`` (to print or use it): a second ``LPF_velocity`` call in the same microsecond.
    * ``watchdog_timeout_ms``: the sketch's command watchdog, ``WATCHDOG_TIMEOUT_MS`` (None: no
      watchdog, no ``W`` command).  Every line the Commander dispatches to a sketch command
      (the motor letter, ``W``) feeds it; while the motor is enabled and no feed came for more
      than this, ``loop()`` sets the target to 0, calls ``motor.disable()`` and prints
      ``WD:expired`` once.  ``W`` is a keep-alive, ``WT`` replies the timeout (``WT100``),
      ``WS`` whether the watchdog disabled the motor since the last ``ME1`` (``WS1``).
    * ``boot_time_scale``: the boot delays are multiplied by this (1: the firmware's; tests use
      less).  Not a firmware setting.
    """

    firmware_version: str = '2.4.0'
    pacing: str = 'paced'
    monitor_downsample: int = 0
    controller_torque_voltage: bool = True
    current_sense: bool = True
    voltage_power_supply_v: float | None = None
    driver_voltage_limit_v: float | None = None
    motor_voltage_limit_v: float | None = None
    modulation: str = 'SpaceVectorPWM'
    driver_enable_pin: bool = True
    debug: bool = True
    align_sensor: bool = True
    reset_on_open: bool = False
    rx_buffer_bytes: int = 64
    extra_velocity_read: bool = False
    watchdog_timeout_ms: int | None = WATCHDOG_TIMEOUT_MS
    boot_time_scale: float = 1.0

    def __post_init__(self):
        parts = str(self.firmware_version).split('.')
        if len(parts) != 3 or not all(p.isdigit() for p in parts):
            raise ParameterError(
                'firmware_version', f"must be 'major.minor.patch', got {self.firmware_version!r}"
            )
        _choice('pacing', self.pacing, PACINGS)
        _choice('modulation', self.modulation, MODULATIONS)
        for name in ('monitor_downsample', 'rx_buffer_bytes'):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int) or v < 0:
                raise ParameterError(name, f'must be an integer >= 0, got {v!r}')
        w = self.watchdog_timeout_ms
        if w is not None and (isinstance(w, bool) or not isinstance(w, int) or w < 1):
            raise ParameterError(
                'watchdog_timeout_ms', f'must be an integer number of ms >= 1 (or null), got {w!r}'
            )
        for name in ('voltage_power_supply_v', 'driver_voltage_limit_v', 'motor_voltage_limit_v'):
            v = getattr(self, name)
            if v is not None and not _positive(v):
                raise ParameterError(name, f'must be a number of volts > 0 (or null), got {v!r}')
        if not _positive(self.boot_time_scale):
            raise ParameterError(
                'boot_time_scale', f'must be a number > 0, got {self.boot_time_scale!r}'
            )
        for f in fields(self):
            if f.type == 'bool' and not isinstance(getattr(self, f.name), bool):
                raise ParameterError(
                    f.name, f'must be true or false, got {getattr(self, f.name)!r}'
                )

    @property
    def version(self) -> tuple:
        return tuple(int(p) for p in self.firmware_version.split('.'))

    def with_values(self, **values) -> Sketch:
        """Return a copy with some fields changed; unknown names raise ParameterError."""
        known = {f.name for f in fields(self)}
        for name in values:
            if name not in known:
                raise ParameterError(
                    name, f"not a sketch setting; known: {', '.join(sorted(known))}"
                )
        return replace(self, **values)


def _choice(name, value, allowed):
    if value not in allowed:
        raise ParameterError(name, f"must be one of {', '.join(allowed)}, got {value!r}")


def _positive(v) -> bool:
    return not isinstance(v, bool) and isinstance(v, (int, float)) and math.isfinite(v) and v > 0


README_SKETCH = Sketch()
FIRMWARE_DEFAULTS = Sketch(
    pacing='free',
    monitor_downsample=100,
    controller_torque_voltage=False,
    voltage_power_supply_v=DEF_POWER_SUPPLY_V,
    driver_voltage_limit_v=DEF_POWER_SUPPLY_V,
    motor_voltage_limit_v=DEF_POWER_SUPPLY_V,
    modulation='SinePWM',
    watchdog_timeout_ms=None,
)
PRESETS = {'readme': README_SKETCH, 'firmware_defaults': FIRMWARE_DEFAULTS}
