# SPDX-FileCopyrightText: 2026 nt_event_control maintainers
# SPDX-License-Identifier: Apache-2.0

"""
The event-triggered non-recursive controller: eqs. (9), (11) and (12) per sample.

One call of :meth:`EventTriggeredController.step` is one sample of the paper's
controller: steady-state estimates from the observer's estimates (eq. 9), the
candidate w (eq. 11), saturation to the actuator limit, and the trigger (eq. 12).
The ROS controller node and the offline simulator both call exactly this.

The steps are the functions of :mod:`.kernels` (the law :func:`.kernels.law_w`, the actuator
stage :func:`.kernels.actuate_limited`, the trigger), called as plain Python; built through
:mod:`.build`, the whole sample is one compiled call of them instead (``controller_step``,
attached by :mod:`.compiled.attach`).

A motor model (the PMSM) has a current limit: see :class:`EventTriggeredController`.

**Non-finite candidates are a fault.**  A NaN or infinite w (e.g. from estimates of
+-1e308) is never held and never sent: the sample does not fire, the last good command
stays in force (0 before the first one, and then the next good sample fires), and
:attr:`ActuatorStage.non_finite_count` counts it.  A controller with internal state
(the baseline's filters) also resets that state.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from . import kernels as K
from . import layouts as L
from .control_law import NonRecursiveLaw
from .steady_state import SteadyState
from .trigger import EventTrigger


class Decision(NamedTuple):
    """
    Outcome of one sample.

    fired: True when an actuation message must be sent (a trigger instant).
    u: held actuation after this sample, transmitted units (V for the PMSM).
    w: candidate of eq. (11) after saturation, transmitted units (as computed when not finite).
    saturated: the unsaturated candidate exceeded the actuator limit.
    non_finite: the candidate was NaN or infinite: a fault, nothing fired or changed.
    """

    fired: bool
    u: float
    w: float
    saturated: bool
    non_finite: bool = False


_new_decision = tuple.__new__


class ActuatorStage:
    """
    Non-finite guard, current limit, saturation, then trigger: the last stage of every controller.

    It counts clipped samples, current-limited samples and non-finite candidates.  The counters
    live in ``stage`` (layout in :mod:`.layouts`), which the step updates.
    ``current_band``: R I_max in transmitted units (None: no current limit; see
    :class:`EventTriggeredController`).
    """

    def __init__(
        self,
        trigger: EventTrigger,
        u_limit: float | None,
        current_band: float | None = None,
        sample_period_s: float = 0.0,
    ):
        self.trigger = trigger
        self.u_limit = u_limit
        self.stage = np.zeros(L.ST_SIZE)
        self.stage[L.ST_LIMIT] = math.inf if u_limit is None else float(u_limit)
        self.stage[L.ST_BAND] = math.inf if current_band is None else float(current_band)
        self.stage[L.ST_LEAD] = 0.5 * float(sample_period_s)
        self.stage[L.ST_EMF_PREV] = math.nan

    _kernel = None  # the compiled step, once attached (compiled.attach)

    @property
    def compiled(self) -> bool:
        """Return whether the compiled step runs (else the same functions as plain Python)."""
        return self._kernel is not None

    def use_python(self) -> None:
        """Run the same functions as plain Python from now on (the state is kept)."""
        self._kernel = None

    @property
    def current_band(self) -> float | None:
        """Return R I_max of the current limit (transmitted units), or None (no limit)."""
        v = float(self.stage[L.ST_BAND])
        return None if v == math.inf else v

    @property
    def current_limited_count(self) -> int:
        """Return how many samples had their candidate moved by the current limit."""
        return int(self.stage[L.ST_LIMITED])

    @property
    def saturation_count(self) -> int:
        """Return how many samples had their candidate clipped to the actuator limit."""
        return int(self.stage[L.ST_SATURATED])

    @saturation_count.setter
    def saturation_count(self, value: int) -> None:
        self.stage[L.ST_SATURATED] = value

    @property
    def non_finite_count(self) -> int:
        """Return how many candidates were NaN or infinite (never held, never sent)."""
        return int(self.stage[L.ST_NON_FINITE])

    def actuate(self, t: float, w_unsaturated: float, back_emf: float | None = None) -> Decision:
        """
        Guard, limit, saturate and trigger (:func:`.kernels.actuate_limited`).

        ``back_emf``: the motor's at t, for the current limit (None: no limit applied).
        """
        st, tr = self.stage, self.trigger.state
        if back_emf is None:
            return _new_decision(Decision, K.actuate(st, tr, t, w_unsaturated))
        return _new_decision(Decision, K.actuate_limited(st, tr, t, w_unsaturated, back_emf))

    @property
    def trigger_count(self) -> int:
        """Return the number of trigger instants (actuation messages) so far."""
        return self.trigger.count


def as_tuple(values) -> tuple:
    """Return ``values`` as a tuple (the compiled steps take tuples, never lists)."""
    return values if type(values) is tuple else tuple(values)


class EventTriggeredController(ActuatorStage):
    """
    Steady state (9) + law (11) + current limit + saturation + trigger (12).

    The trigger compares the *limited and saturated* candidate with the held value, so a
    command pinned at a limit does not fire on every sample.  ``law`` and
    ``trigger.m`` may be replaced between samples (live tuning).

    **Current limit** (a motor model, ``current_band`` = R I_max given; the PMSM: R_s
    ``current_limit_a``).  The q-axis equation L i' = -R i + (u - e), e = n_p psi_f omega
    the back-EMF, makes i a first-order lag (L / R = 0.56 ms) of (u - e) / R.  So if
    |u(t) - e(t)| <= R I_max at every instant and |i| <= I_max at the start, |i| <= I_max
    for ever: no steady-state approximation is involved, and no L di/dt term is needed (the
    lag only makes the current approach the limit more slowly).  Per sample the candidate w
    of eq. (11) is clamped to

        |w - e^_k| <= R I_max - m

    where e^_k is the back-EMF of the measured speed extrapolated half a sample ahead (the
    slope from the previous sample decided; :func:`.kernels.back_emf_ahead`), so that the
    held u meets the band on average over the coming sample while the speed changes.  The
    trigger then compares the clamped candidate with the held u.  Between two triggers the
    held u differs from the clamped candidate by at most m (eq. 12), so |u - e^_k| <= R I_max
    at every sample: the band is narrowed by m so that the held value, not just the candidate,
    stays within the limit (with the full band R I_max the current could overshoot by m / R).
    A trigger fires when the band moves away from the held value by more than m -- when the
    speed changes by m / (n_p psi_f), 7.8 rad/s at m = 0.2 V.  The price: while the limit
    acts the held value may sit up to 2 m inside the band edge (narrowed by m, lagging by up
    to m), so the current available is between I_max - 2 m / R and I_max.

    Eq. (11) itself is unchanged: the clamp is an actuator limit, like the voltage limit, and
    while it acts the loop is open (no tracking guarantee; the speed error grows until the
    demand falls within the band again).  The clamp comes before the voltage limit: where the
    two bands meet the result is the same as clipping to the voltage first, and where they do
    not (|e| > V_dc/sqrt(3) + R I_max - m, above the rated speed, or a load spinning the motor
    faster) the voltage limit wins and nothing can hold the current.  Not covered: a change of
    the speed's slope within a sample (a load step), sensor noise on omega, wrong motor data.
    """

    def __init__(
        self,
        steady_state: SteadyState,
        law: NonRecursiveLaw,
        trigger: EventTrigger,
        u_limit: float | None = None,
        current_band: float | None = None,
        sample_period_s: float = 0.0,
    ):
        self._emf = steady_state.model.back_emf_function()
        if current_band is not None and self._emf is None:
            raise ValueError(f'{steady_state.model.name}: no back-EMF, no current limit')
        super().__init__(trigger, u_limit, current_band, sample_period_s)
        self.steady_state = steady_state
        self.law = law
        self.last_xstar = np.zeros(self.law.n + 1)

    @property
    def law(self) -> NonRecursiveLaw:
        """Return the control law of eq. (11); a new one assigned applies from the next sample."""
        return self._law

    @law.setter
    def law(self, law: NonRecursiveLaw) -> None:
        self._law = law
        self._lc = law.coefficients

    def reset(self) -> None:
        """Forget the held command; the next sample fires (saturation count restarts)."""
        self.trigger.reset()
        self.saturation_count = 0
        self.stage[L.ST_EMF_PREV] = math.nan  # no back-EMF slope across a restart

    def step(self, t: float, x, yr_derivs, estimates, exo=()) -> Decision:
        """One sample at time t [s] with state x and the observer's estimates."""
        k = self._kernel
        if k is not None:
            return _new_decision(
                Decision,
                k(
                    self._cc,
                    self._lc,
                    self.stage,
                    self.trigger.state,
                    self.last_xstar,
                    t,
                    x if type(x) is tuple else tuple(x),
                    yr_derivs if type(yr_derivs) is tuple else tuple(yr_derivs),
                    estimates if type(estimates) is tuple else tuple(estimates),
                    exo if type(exo) is tuple else tuple(exo),
                ),
            )
        xstar = self.last_xstar
        with np.errstate(all='ignore'):  # IEEE results, silently (numba's error model)
            xstar[:] = self.steady_state.values(yr_derivs, estimates, exo)
            w = K.law_w(self._lc, x, xstar, self._law.n)
            emf = self._emf
            if emf is None:
                return self.actuate(t, w)
            return self.actuate(t, w, emf(*x, *exo))
