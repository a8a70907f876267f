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

A gain error of the drive (the sketch's ``driver.voltage_power_supply`` above the real bus: every
volt applied as supply/bus of a volt) keeps the residual small while the volts are small: at
``voltage_power_supply = 48`` on a 24 V bus a 4 V command leaves a 2 V residual, inside the bound.
So the drive's gain is also estimated, by least squares over ``gain_samples`` samples (0.2 s at
2 kHz): ``g = sum(m_k u_{k-1}) / sum(u_{k-1}^2)`` with ``m_k = R i_k + L di/dt + n_p psi_f
omega_k`` the volts the measured response needs.  Once the window held volts (rms >=
``tolerance_v``), ``|g - 1| > gain_tolerance`` is a fault.  It sees a supply setting off by more
than the tolerance either way (48 V on 24 V: g = 0.5; 12 V on 24 V: g = 2, clipped at the motor
limit), a wrong ``driver.voltage_limit`` that clips below the command, a phase lost; it cannot
see a gain error within the tolerance (30 V on 24 V: g = 0.8; the tolerance covers R_s 30 %
warmer at stall, where R_s i_q is all of the volts), errors the motor data share
(a wrong R_s or flux linkage in the params file looks the same), nor anything while the command
stays below ``tolerance_v`` rms.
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
        gain_tolerance: float = 0.3,
        gain_samples: int = 400,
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
        if not (isinstance(gain_tolerance, (int, float)) and 0 < gain_tolerance < 1):
            raise ParameterError(
                'follow_check_gain_tolerance', f'must be in (0, 1), got {gain_tolerance!r}'
            )
        if isinstance(gain_samples, bool) or not isinstance(gain_samples, int) or gain_samples < 2:
            raise ParameterError(
                'follow_check_gain_samples', f'must be an integer >= 2, got {gain_samples!r}'
            )
        self.gain_tolerance, self.gain_samples = float(gain_tolerance), gain_samples
        self.last_gain = None  # the last window's estimate
        self.r, self.l, self.kt = stator_resistance_ohm, stator_inductance_h, torque_constant
        self.fs = float(sample_rate_hz)
        self.tolerance_v, self.relative, self.samples = tolerance_v, relative, samples
        self.max_residual_v = 0.0  # largest |e| seen (a figure for the summary)
        self.reset()

    def reset(self) -> None:
        """Forget the history (the drive was disabled, or the timeline restarted)."""
        self._prev = None
        self.over = 0
        self._n = 0
        self._s_mu = self._s_uu = 0.0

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
        gain = self._gain(u_prev, ri + ldi + emf)
        if gain is not None:
            return gain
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

    def _gain(self, u_prev: float, needed: float):
        """Add a sample to the gain window; at its end, the reason if the gain is off."""
        self._n += 1
        self._s_mu += needed * u_prev
        self._s_uu += u_prev * u_prev
        if self._n < self.gain_samples:
            return None
        n, s_mu, s_uu = self._n, self._s_mu, self._s_uu
        self._n, self._s_mu, self._s_uu = 0, 0.0, 0.0
        if s_uu < n * self.tolerance_v**2:  # too few volts to tell
            return None
        g = self.last_gain = s_mu / s_uu
        if abs(g - 1.0) <= self.gain_tolerance:
            return None
        return (
            f'the drive applies {g:.2f} x the volts it reports (least squares over {n} samples, '
            f'rms {math.sqrt(s_uu / n):.2f} V; tolerance {self.gain_tolerance:g}): '
            f'driver.voltage_power_supply at about {1.0 / max(g, 1e-3):.2f} x the bus voltage '
            f'(the duty is computed on it), or the drive clips'
        )
