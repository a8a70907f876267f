# SPDX-FileCopyrightText: 2026 nt_event_control maintainers
# SPDX-License-Identifier: Apache-2.0

"""
The event-triggered non-recursive controller: eqs. (9), (11) and (12) per sample.

One call of :meth:`EventTriggeredController.step` is one sample of the paper's
controller: steady-state estimates from the observer's estimates (eq. 9), the
candidate w (eq. 11), saturation to the actuator limit, and the trigger (eq. 12).
The ROS controller node and the offline simulator both call exactly this.
"""

from __future__ import annotations

from typing import NamedTuple

from .control_law import NonRecursiveLaw
from .steady_state import SteadyState
from .trigger import EventTrigger


class Decision(NamedTuple):
    """
    Outcome of one sample.

    fired: True when an actuation message must be sent (a trigger instant).
    u: held actuation after this sample, transmitted units (V for the PMSM).
    w: candidate of eq. (11) after saturation, transmitted units.
    saturated: the unsaturated candidate exceeded the actuator limit.
    """

    fired: bool
    u: float
    w: float
    saturated: bool


def saturate(w: float, limit: float | None) -> tuple[float, bool]:
    """Clip w to [-limit, limit]; returns (value, clipped)."""
    if limit is None:
        return w, False
    if w > limit:
        return limit, True
    if w < -limit:
        return -limit, True
    return w, False


class ActuatorStage:
    """
    Saturation then trigger: the last stage of every controller here.

    It counts clipped samples.
    """

    def __init__(self, trigger: EventTrigger, u_limit: float | None):
        self.trigger = trigger
        self.u_limit = u_limit
        self.saturation_count = 0

    def actuate(self, t: float, w_unsaturated: float) -> Decision:
        w, clipped = saturate(w_unsaturated, self.u_limit)
        if clipped:
            self.saturation_count += 1
        fired, u = self.trigger.update(t, w)
        return Decision(fired, u, w, clipped)

    @property
    def trigger_count(self) -> int:
        """Return the number of trigger instants (actuation messages) so far."""
        return self.trigger.count


class EventTriggeredController(ActuatorStage):
    """
    Steady state (9) + law (11) + saturation + trigger (12).

    The trigger compares the *saturated* candidate with the held value, so a
    command pinned at the limit does not fire on every sample.
    """

    def __init__(
        self,
        steady_state: SteadyState,
        law: NonRecursiveLaw,
        trigger: EventTrigger,
        u_limit: float | None = None,
    ):
        super().__init__(trigger, u_limit)
        self.steady_state = steady_state
        self.law = law
        self.last_xstar = None

    def reset(self) -> None:
        """Forget the held command; the next sample fires."""
        self.trigger.reset()
        self.saturation_count = 0

    def step(self, t: float, x, yr_derivs, estimates, exo=()) -> Decision:
        """One sample at time t [s] with state x and the observer's estimates."""
        xstar = self.steady_state.values(yr_derivs, estimates, exo)
        self.last_xstar = xstar
        return self.actuate(t, self.law.w(x, xstar))
