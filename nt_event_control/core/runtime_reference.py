# SPDX-FileCopyrightText: 2026 nt_event_control maintainers
# SPDX-License-Identifier: Apache-2.0

"""
A speed reference set at run time, applied on a defined sample (no ROS here).

The controller node feeds it the references that arrive on its topic (:meth:`offer`) and asks it,
for each sample it decides, which reference is in force (:meth:`value`):

* a reference offered with ``apply_ns`` = S applies from the first decided sample whose stamp is
  >= S; ``apply_ns`` = 0 means "the next decided sample".  References wait, ordered by S (equal
  S: in arrival order, the later one wins), in a store of at most ``max_pending`` entries;
* until the first one applies, the schedule's value (the caller's ``scheduled``) is in force;
  from then on the latest applied reference is, and the schedule is not read again (until
  :meth:`reset`, a clock reset of the node);
* a reference is rejected, with a cause, when it is not finite, beyond ``limit_rad_s`` in
  magnitude, or when the store is full; the reference in force does not change;
* ``rate_limit_rad_s2`` > 0 ramps the reference in force towards the last applied one by at most
  rate x dt per sample (samples skipped count: a gap of g samples moves up to g steps); 0 (the
  default) applies a step at once, as the schedule's steps.  The ramp starts from the value in
  force at the previous decided sample (the schedule's, for the first one).
"""

from __future__ import annotations

import bisect
import math

from .errors import ParameterError


NON_FINITE = 'non_finite'
BEYOND_MAX_SPEED = 'beyond_max_speed'
PENDING_FULL = 'pending_full'


class RuntimeReference:
    """The run-time reference of one controller; holds at most ``max_pending`` + a few numbers."""

    def __init__(
        self,
        limit_rad_s: float,
        rate_limit_rad_s2: float = 0.0,
        dt: float = 1.0,
        max_pending: int = 16,
    ):
        if not (math.isfinite(limit_rad_s) and limit_rad_s > 0):
            raise ParameterError('reference_max_speed_rpm', f'must be > 0, got {limit_rad_s}')
        if not (math.isfinite(rate_limit_rad_s2) and rate_limit_rad_s2 >= 0):
            raise ParameterError(
                'reference_rate_limit_rad_s2', f'must be >= 0 (0: off), got {rate_limit_rad_s2}'
            )
        if not (math.isfinite(dt) and dt > 0):
            raise ParameterError('sample_rate_hz', f'sample period must be > 0, got {dt}')
        self.limit = float(limit_rad_s)
        self.step = float(rate_limit_rad_s2) * float(dt)  # rad/s per sample; 0: no ramp
        self.max_pending = int(max_pending)
        self._pending_ns = []  # apply stamps, sorted
        self._pending = []  # (apply_ns, arrival, value), in the same order
        self._arrivals = 0
        self.accepted = 0  # for the node's life
        self.applied = 0
        self.reset()

    def reset(self) -> None:
        """Forget pending and applied references: the schedule is in force again."""
        self._pending_ns.clear()
        self._pending.clear()
        self.active = False  # a topic reference has applied (the schedule is no longer read)
        self.target = None  # the last applied reference [rad/s]
        self.in_force = None  # the value decided with on the last sample [rad/s]
        self._last_k = None

    @property
    def pending(self) -> int:
        return len(self._pending)

    def check(self, value: float):
        """Return the rejection cause of ``value`` [rad/s], or None if acceptable."""
        if not math.isfinite(value):
            return NON_FINITE
        if abs(value) > self.limit:
            return BEYOND_MAX_SPEED
        return None

    def offer(self, value: float, apply_ns: int):
        """Take a reference [rad/s] applying from stamp ``apply_ns``; return None or a cause."""
        cause = self.check(value)
        if cause is None and len(self._pending) >= self.max_pending:
            cause = PENDING_FULL
        if cause is not None:
            return cause
        self._arrivals += 1
        entry = (int(apply_ns), self._arrivals, float(value) + 0.0)  # -0.0 -> 0.0
        i = bisect.bisect_right(self._pending_ns, entry[0])
        self._pending_ns.insert(i, entry[0])
        self._pending.insert(i, entry)
        self.accepted += 1
        return None

    def value(self, k: int, stamp_ns: int, scheduled: float) -> float:
        """Return the reference in force on sample k (stamp ``stamp_ns``) [rad/s]."""
        n = bisect.bisect_right(self._pending_ns, int(stamp_ns))
        if n:
            self.target = self._pending[n - 1][2]
            self.active = True
            self.applied += n
            del self._pending_ns[:n]
            del self._pending[:n]
        if not self.active:
            out = scheduled
        elif self.step > 0.0:
            prev = scheduled if self.in_force is None else self.in_force
            gap = 1 if self._last_k is None else max(1, k - self._last_k)
            room = self.step * gap
            diff = self.target - prev
            out = self.target if abs(diff) <= room else prev + math.copysign(room, diff)
        else:
            out = self.target
        self.in_force = out
        self._last_k = k
        return out
