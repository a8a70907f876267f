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
fires (t_1 = 0).  ``update`` returns (fired, u) where u is the value held after
this sample.
"""

from __future__ import annotations

from .validation import check_nonnegative
from .validation import check_positive


_TIME_TOL = 1e-9


class EventTrigger:
    """Base: holds u between triggers, counts triggers, remembers t_k."""

    def __init__(self):
        self.reset()

    def reset(self) -> None:
        """Forget the held value: the next sample fires."""
        self.u = 0.0
        self.t_last = None
        self.count = 0

    def should_fire(self, t: float, w: float) -> bool:  # pragma: no cover - abstract
        raise NotImplementedError

    def update(self, t: float, w: float) -> tuple[bool, float]:
        """Decide on sample at time t with candidate w; returns (fired, held u)."""
        if self.t_last is None or self.should_fire(t, w):
            self.u = w
            self.t_last = t
            self.count += 1
            return True, w
        return False, self.u


class FixedThresholdTrigger(EventTrigger):
    """Eq. (12) with threshold m (transmitted units); m = 0 fires on every sample."""

    def __init__(self, m: float):
        self.m = check_nonnegative('m', m)
        super().__init__()

    def should_fire(self, t: float, w: float) -> bool:
        return self.m == 0.0 or abs(w - self.u) > self.m


class PeriodicTrigger(EventTrigger):
    """Fires on every sample."""

    def should_fire(self, t: float, w: float) -> bool:
        return True


class RelativeAbsoluteTrigger(EventTrigger):
    """|w - u| >= gamma |u| + sigma, or t - t_k >= t_max (baseline, eq. 29)."""

    def __init__(self, gamma: float, sigma: float, t_max: float):
        self.gamma = check_nonnegative('baseline_gamma', gamma)
        self.sigma = check_nonnegative('baseline_sigma', sigma)
        self.t_max = check_positive('baseline_t_max_s', t_max)
        super().__init__()

    def should_fire(self, t: float, w: float) -> bool:
        return (
            abs(w - self.u) >= self.gamma * abs(self.u) + self.sigma
            or t - self.t_last >= self.t_max - _TIME_TOL
        )
