# SPDX-FileCopyrightText: 2026 nt_event_control maintainers
# SPDX-License-Identifier: Apache-2.0

"""
The event-triggered non-recursive controller: eqs. (9), (11) and (12) per sample.

One call of :meth:`EventTriggeredController.step` is one sample of the paper's
controller: steady-state estimates from the observer's estimates (eq. 9), the
candidate w (eq. 11), saturation to the actuator limit, and the trigger (eq. 12).
The ROS controller node and the offline simulator both call exactly this.

By default the sample runs as one compiled call (:mod:`.codegen`: ``controller_step``);
``compiled=False`` runs the reference Python, which computes the same doubles.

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

from . import codegen
from . import jit
from . import kernels as K
from .control_law import NonRecursiveLaw
from .steady_state import SteadyState
from .trigger import EventTrigger
from .trigger import FixedThresholdTrigger
from .trigger import PeriodicTrigger
from .trigger import RelativeAbsoluteTrigger


COMPILED_TRIGGERS = (FixedThresholdTrigger, PeriodicTrigger, RelativeAbsoluteTrigger)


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


def saturate(w: float, limit: float | None) -> tuple[float, bool]:
    """
    Clip w to [-limit, limit]; returns (value, clipped).

    A NaN is no number to clip: it comes back as it is, never clipped to a limit that would
    look like a valid command.  :class:`ActuatorStage` rejects non-finite candidates before
    they get here, and the trigger never holds one (:meth:`.trigger.EventTrigger.update`).
    """
    if limit is None or w != w:
        return w, False
    if w > limit:
        return limit, True
    if w < -limit:
        return -limit, True
    return w, False


class ActuatorStage(jit.CompiledStep):
    """
    Non-finite guard, saturation, then trigger: the last stage of every controller here.

    It counts clipped samples and non-finite candidates.  The counters live in ``stage``
    (layout in :mod:`.kernels`), which the compiled step updates.
    """

    def __init__(self, trigger: EventTrigger, u_limit: float | None):
        self.trigger = trigger
        self.u_limit = u_limit
        self.stage = np.zeros(K.ST_SIZE)
        self.stage[K.ST_LIMIT] = math.inf if u_limit is None else float(u_limit)

    @property
    def saturation_count(self) -> int:
        """Return how many samples had their candidate clipped to the actuator limit."""
        return int(self.stage[K.ST_SATURATED])

    @saturation_count.setter
    def saturation_count(self, value: int) -> None:
        self.stage[K.ST_SATURATED] = value

    @property
    def non_finite_count(self) -> int:
        """Return how many candidates were NaN or infinite (never held, never sent)."""
        return int(self.stage[K.ST_NON_FINITE])

    def actuate(self, t: float, w_unsaturated: float) -> Decision:
        """Guard, saturate and trigger: the reference Python of :func:`.kernels.actuate`."""
        if not math.isfinite(w_unsaturated):
            self.stage[K.ST_NON_FINITE] += 1.0
            return Decision(False, self.trigger.u, w_unsaturated, False, True)
        w, clipped = saturate(w_unsaturated, self.u_limit)
        if clipped:
            self.stage[K.ST_SATURATED] += 1.0
        fired, u = self.trigger.update(t, w)
        return Decision(fired, u, w, clipped)

    @property
    def trigger_count(self) -> int:
        """Return the number of trigger instants (actuation messages) so far."""
        return self.trigger.count


def as_tuple(values) -> tuple:
    """Return ``values`` as a tuple (the compiled steps take tuples, never lists)."""
    return values if type(values) is tuple else tuple(values)


class EventTriggeredController(ActuatorStage):
    """
    Steady state (9) + law (11) + saturation + trigger (12).

    The trigger compares the *saturated* candidate with the held value, so a
    command pinned at the limit does not fire on every sample.  ``law`` and
    ``trigger.m`` may be replaced between samples (live tuning).
    """

    def __init__(
        self,
        steady_state: SteadyState,
        law: NonRecursiveLaw,
        trigger: EventTrigger,
        u_limit: float | None = None,
        compiled=None,
        warm_up=True,
    ):
        super().__init__(trigger, u_limit)
        self.steady_state = steady_state
        self.law = law
        self.last_xstar = None
        self._kernel = None
        if jit.wanted(compiled) and type(trigger) in COMPILED_TRIGGERS:
            jit.attempt(lambda: self._compile(warm_up), compiled, 'controller')
        elif compiled:
            raise jit.JitUnavailable(f'controller: no compiled rule for {type(trigger).__name__}')

    def _compile(self, warm_up: bool) -> None:
        gen = codegen.control_kernels(self.steady_state)
        n = self.law.n
        self._cc = gen.consts
        xstar = np.zeros(n + 1)
        step = gen.module.controller_step
        if warm_up:  # compile (or load from the cache) now, for the types of the nodes' calls
            est = (0.0,) * len(self.steady_state.estimate_symbols)
            exo = (0.0,) * len(self.steady_state.model.exogenous)
            step(
                self._cc,
                self._lc,
                self.stage.copy(),
                self.trigger.state.copy(),
                xstar.copy(),
                0.0,
                (0.0,) * n,
                (0.0,) * (n + 1),
                est,
                exo,
            )
        self.last_xstar = xstar
        self._kernel = step

    def use_reference(self) -> None:
        """Run the reference Python from now on (same state; e.g. when compiling failed)."""
        self._kernel = None
        if self.last_xstar is not None:
            self.last_xstar = list(self.last_xstar)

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
        xstar = self.steady_state.values(yr_derivs, estimates, exo)
        self.last_xstar = xstar
        return self.actuate(t, self._law.w(x, xstar))
