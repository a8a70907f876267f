# SPDX-FileCopyrightText: 2026 nt_event_control maintainers
# SPDX-License-Identifier: Apache-2.0

"""
Physical bounds on what the loop's inputs can be, derived from the motor's parameters.

Finiteness is not enough: +-1e308 is finite, overflows the observer's state and turns the law's
arithmetic into inf - inf = NaN.  The ROS nodes therefore check every input against the bounds
here (:mod:`..nodes.inputs`); the offline simulator has no transport and needs none.

* **speed**: |omega| <= ``speed_multiple`` x the rated speed (parameter
  ``input_speed_limit_multiple``, 2 by default: 8,214 rpm for Table 1, whose no-load speed at the
  voltage limit is 5,170 rpm);
* **applied u_q**: |u_q| <= V_dc / sqrt(3), plus ``VOLTAGE_TOLERANCE`` (1 %) for a drive's
  measurement and rounding (the plant and the controller never exceed the limit itself);
* **i_q**: |i_q| <= (V_dc / sqrt(3) + n_p psi_f omega_max) / R_s, the largest current the voltage
  limit can drive through the winding at the speed bound (99.6 A for Table 1).  This is an
  invariant of the q-axis equation L_s i_q' = -R_s i_q - n_p psi_f omega + u_q: a real motor never
  leaves it, so no real measurement is rejected, not even the one at which a drive trips;
* **disturbance estimates**: each estimate alone may ask for at most ``ESTIMATE_AUTHORITY``
  (100) x the voltage limit of steady-state input u* = x*_{n+1} / b (eq. 9).  The controller does
  not know the observer's gains, so the bound depends on the motor only.  :func:`observer_reach`
  bounds what an observer bank can output from measurements within the bounds above; for the
  shipped observers it is below these limits (``test_fuzz_inputs.py`` checks it), so every
  estimate a real observer can produce from plausible measurements passes.
"""

from __future__ import annotations

from dataclasses import dataclass
import math

import numpy as np

from .errors import ParameterError
from .pmsm import PMSMParameters
from .validation import check_finite


VOLTAGE_TOLERANCE = 0.01
ESTIMATE_AUTHORITY = 100.0


@dataclass(frozen=True)
class MeasurementLimits:
    """Largest plausible |values| of a ``joint_states`` sample."""

    speed_rad_s: float
    current_a: float
    voltage_v: float


def measurement_limits(pm: PMSMParameters, speed_multiple: float) -> MeasurementLimits:
    """Return the bounds for a motor; ``speed_multiple`` is ``input_speed_limit_multiple``."""
    m = check_finite('input_speed_limit_multiple', speed_multiple)
    if not m >= 1.0:
        raise ParameterError(
            'input_speed_limit_multiple',
            f'must be >= 1 (a multiple of rated_speed_rpm: below it the rated speed would be '
            f'rejected), got {m}',
        )
    speed = m * pm.rated_speed_rpm * math.pi / 30.0
    current = (pm.voltage_limit_v + pm.torque_constant * speed) / pm.stator_resistance_ohm
    return MeasurementLimits(speed, current, pm.voltage_limit_v * (1.0 + VOLTAGE_TOLERANCE))


def estimate_limits(steady_state, input_gain: float, u_limit: float) -> list[float]:
    """
    Return the largest plausible |estimate| per entry of the estimate vector (bank layout).

    The estimate alone, the others zero, at y_r = 0 and zero exogenous values, gives a
    steady-state input |x*_{n+1} / b| of at most ESTIMATE_AUTHORITY x ``u_limit``.
    (The steady state of the PMSM is affine in the estimates, so the slope is exact.)
    """
    model = steady_state.model
    n = model.n
    yr = (0.0,) * (n + 1)
    exo = (0.0,) * len(model.exogenous)
    size = len(steady_state.estimate_symbols)
    base = steady_state.values(yr, (0.0,) * size, exo)[n]
    out = []
    for j in range(size):
        e = [0.0] * size
        e[j] = 1.0
        slope = abs(steady_state.values(yr, e, exo)[n] - base) / abs(input_gain)
        out.append(ESTIMATE_AUTHORITY * u_limit / slope if slope > 0.0 else math.inf)
    return out


def observer_reach(bank, pm: PMSMParameters, limits: MeasurementLimits, max_steps=100_000):
    """
    Return a bound on each |estimate| the observer bank can output (bank layout).

    From any start the node uses (z^_1 = x_i, estimates 0) and any measurements within
    ``limits``: |z_k| <= sup_j |Ad^j e_1| |x_i|max + sum_j |Ad^j Bd| [|v|max, |x_i|max].
    The PMSM observer runs at omega_ref = 0 (x = (-omega, -n_p psi_f i_q / J)); its inputs are
    v_1 = x_2 + f_1(x), v_2 = b u + f_2(x).  inf for a channel whose sum has not converged
    within ``max_steps`` samples.
    """
    if bank.model.name != 'pmsm':
        raise ValueError(f'observer_reach: a PMSM observer bank, got {bank.model.name!r}')
    j, b_visc = pm.rotor_inertia_kgm2, pm.viscous_damping_nms_per_rad
    ls, rs, kt = pm.stator_inductance_h, pm.stator_resistance_ohm, pm.torque_constant
    x_max = (limits.speed_rad_s, kt * limits.current_a / j)
    v_max = (
        x_max[1] + b_visc / j * x_max[0],
        abs(pm.input_gain) * limits.voltage_v + (kt**2 * x_max[0] + rs * j * x_max[1]) / (j * ls),
    )
    out = []
    for o in bank.observers:
        i = o.channel - 1
        ad, bd = np.asarray(o.ad), np.asarray(o.bd)
        w = np.array([v_max[i], x_max[i]])
        power = np.eye(o.order)
        total = np.zeros(o.order)
        start = np.zeros(o.order)
        for _ in range(max_steps):
            total += np.abs(power @ bd) @ w
            start = np.maximum(start, np.abs(power[:, 0]) * x_max[i])
            power = ad @ power
            if np.abs(power).max() < 1e-17:
                break
        else:
            total[:] = math.inf
        out.extend((total + start)[1:].tolist())
    return out
