# SPDX-FileCopyrightText: 2026 nt_event_control maintainers
# SPDX-License-Identifier: Apache-2.0

r"""
Is the drive following its voltage?  The motor's q-axis voltage equation, checked per sample.

A drive that follows its command satisfies the q-axis equation of the PMSM (the paper's eq. 31
before the change of variables)::

    u_q = R_s i_q + L_s di_q/dt + n_p psi_f omega

with the voltage the board reports (voltage.q, applied over the last sample interval).  A drive
that stopped following breaks it, whatever the firmware believes:

* its outputs shut down (a driver IC's over-current or under-voltage trip, all switches off;
  the simulated plant's latched trip): i_q = 0, so the residual is u_q - n_p psi_f omega;
* its windings shorted (0 V: a disabled driver without an enable pin):
  R i + L di/dt = -n_p psi_f omega, so the residual is the whole u_q;
* volts that are not volts (a wrong ``voltage_power_supply``): the residual is the error.

The residual ``e_k = u_{k-1} - R i_k - L (i_k - i_{k-1}) f_s - n_p psi_f omega_k`` is compared
with ``tolerance_v + relative * (|R i_k| + |L di/dt| + |n_p psi_f omega_k|)``: the absolute part
covers what a real inverter adds (dead time, switch drops: about 1 V), the relative part the
motor data's error (R rises 30 % with the copper's temperature).  Only ``samples`` consecutive
samples over the bound are a fault, so the current's transient after a voltage step (the
electrical time constant L/R is 0.56 ms here, about one sample at 2 kHz) never is.  While the
drive applies u_q = back-EMF a dead drive cannot be told from a live one (no current either way);
the check fires once the command moves away from it, which the controller does as soon as the
speed drifts.
"""

from __future__ import annotations

import math

from ..core.errors import ParameterError


class DriveCheck:
    """The residual of the q-axis voltage equation over consecutive samples."""

    def __init__(
        self,
        stator_resistance_ohm: float,
        stator_inductance_h: float,
        torque_constant: float,
        sample_rate_hz: float,
        tolerance_v: float = 2.0,
        relative: float = 0.3,
        samples: int = 20,
    ):
        for name, value in (
            ('follow_check_tolerance_v', tolerance_v),
            ('follow_check_relative', relative),
        ):
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value >= 0):
                raise ParameterError(name, f'must be a finite number >= 0, got {value!r}')
        if isinstance(samples, bool) or not isinstance(samples, int) or samples < 1:
            raise ParameterError(
                'follow_check_samples', f'must be an integer >= 1, got {samples!r}'
            )
        self.r, self.l, self.kt = stator_resistance_ohm, stator_inductance_h, torque_constant
        self.fs = float(sample_rate_hz)
        self.tolerance_v, self.relative, self.samples = tolerance_v, relative, samples
        self.max_residual_v = 0.0  # largest |e| seen (a figure for the summary)
        self.reset()

    def reset(self) -> None:
        """Forget the history (the drive was disabled, or the timeline restarted)."""
        self._prev = None
        self.over = 0

    def update(self, u_q: float, i_q: float, omega: float):
        """Feed sample k (u_q as the board reports it); return why the drive is not following."""
        prev = self._prev
        self._prev = (u_q, i_q)
        if prev is None:
            return None
        u_prev, i_prev = prev
        ri = self.r * i_q
        ldi = self.l * (i_q - i_prev) * self.fs
        emf = self.kt * omega
        e = u_prev - ri - ldi - emf
        bound = self.tolerance_v + self.relative * (abs(ri) + abs(ldi) + abs(emf))
        self.max_residual_v = max(self.max_residual_v, abs(e))
        if abs(e) <= bound:
            self.over = 0
            return None
        self.over += 1
        if self.over < self.samples:
            return None
        return (
            f'the drive is not following its voltage: for {self.over} samples u_q = '
            f'{u_prev:.2f} V but R i_q + L di/dt + n_p psi_f omega = {ri + ldi + emf:.2f} V '
            f'(i_q {i_q:.2f} A, omega {omega:.1f} rad/s; tolerance {bound:.2f} V): tripped, '
            f'shut down, or volts that are not volts'
        )
