# SPDX-FileCopyrightText: 2026 nt_event_control maintainers
# SPDX-License-Identifier: Apache-2.0

"""
Event-trigger rules.  Each owns the held actuation value (zero-order hold).

All rules work in the units of the *transmitted* signal (volts for the PMSM):

* :class:`FixedThresholdTrigger` -- eq. (12): u(t) = w(t_k) on [t_k, t_{k+1}),
  t_{k+1} = inf{t > t_k : |w(t) - u(t)| > m}.  m = 0 is periodic (every sample).
* :class:`PeriodicTrigger` -- every sample (the plain non-recursive controller).
* :class:`RelativeAbsoluteTrigger` -- the baseline's rule (paper eq. 29, ref. [17]):
  update when |v - u| >= gamma |u| + sigma, or when t - t_k >= t_max.

Sampled form: the condition is checked once per sample; the first sample always
fires (t_1 = 0), unless its candidate is not finite: a NaN or infinite candidate never
fires and is never held.  ``update`` returns (fired, u) where u is the value held after
this sample.

The state (kind, parameters, held u, t_k, count) lives in one float64 array, ``state``
(layout in :mod:`.layouts`), which the controller's step reads and writes directly; the
attributes below are views of it.  The rules themselves are :func:`.kernels.trigger_update`
(and :func:`.kernels.trigger_should_fire`).
"""

from __future__ import annotations

import numpy as np

from . import kernels as K
from . import layouts as L
from .validation import check_nonnegative
from .validation import check_positive


class EventTrigger:
    """Base: holds u between triggers, counts triggers, remembers t_k."""

    kind = L.KIND_PERIODIC

    def __init__(self):
        self.state = np.zeros(L.TR_SIZE)
        self.state[L.TR_KIND] = self.kind
        self._set_parameters()
        self.reset()

    def _set_parameters(self) -> None:
        """Write the rule's parameters into ``state`` (subclasses)."""

    def reset(self) -> None:
        """Forget the held value: the next sample fires."""
        st = self.state
        st[L.TR_U] = 0.0
        st[L.TR_STARTED] = 0.0
        st[L.TR_T_LAST] = 0.0
        st[L.TR_COUNT] = 0.0

    def rearm(self) -> None:
        """Make the next sample fire (the held value is no longer applied); the count goes on."""
        self.state[L.TR_STARTED] = 0.0

    @property
    def u(self) -> float:
        """Held value (transmitted units)."""
        return float(self.state[L.TR_U])

    @property
    def t_last(self) -> float | None:
        """t_k of the last trigger instant [s] (None before the first)."""
        return float(self.state[L.TR_T_LAST]) if self.state[L.TR_STARTED] else None

    @property
    def count(self) -> int:
        """Trigger instants so far."""
        return int(self.state[L.TR_COUNT])

    def should_fire(self, t: float, w: float) -> bool:
        """Return whether the rule fires on candidate w at t (once started: eq. 12 or 29)."""
        return bool(K.trigger_should_fire(self.state, t, w))

    def update(self, t: float, w: float) -> tuple[bool, float]:
        """
        Decide on sample at time t with candidate w; returns (fired, held u).

        A NaN or infinite w never fires and is never held (the last good value stays): the
        actuator stage counts such candidates before they get here, and this rule keeps any
        other caller from holding one (``|w - u| > m`` would never be true again).
        """
        fired = bool(K.trigger_update(self.state, t, w))
        return fired, self.u


class FixedThresholdTrigger(EventTrigger):
    """Eq. (12) with threshold m (transmitted units); m = 0 fires on every sample."""

    kind = L.KIND_FIXED

    def __init__(self, m: float):
        self._m = check_nonnegative('m', m)
        super().__init__()

    def _set_parameters(self) -> None:
        self.state[L.TR_P1] = self._m

    @property
    def m(self) -> float:
        """Threshold of eq. (12) (transmitted units); may change between samples."""
        return self._m

    @m.setter
    def m(self, value: float) -> None:
        self._m = check_nonnegative('m', value)
        self._set_parameters()


class PeriodicTrigger(EventTrigger):
    """Fires on every sample."""

    kind = L.KIND_PERIODIC


class RelativeAbsoluteTrigger(EventTrigger):
    """|w - u| >= gamma |u| + sigma, or t - t_k >= t_max (baseline, eq. 29)."""

    kind = L.KIND_RELATIVE_ABSOLUTE

    def __init__(self, gamma: float, sigma: float, t_max: float):
        self.gamma = check_nonnegative('baseline_gamma', gamma)
        self.sigma = check_nonnegative('baseline_sigma', sigma)
        self.t_max = check_positive('baseline_t_max_s', t_max)
        super().__init__()

    def _set_parameters(self) -> None:
        self.state[L.TR_P1] = self.gamma
        self.state[L.TR_P2] = self.sigma
        self.state[L.TR_P3] = self.t_max
