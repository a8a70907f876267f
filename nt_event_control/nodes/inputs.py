# SPDX-FileCopyrightText: 2026 nt_event_control maintainers
# SPDX-License-Identifier: Apache-2.0

"""
Checking what arrives on the loop's topics before any of it reaches the core.

Shared by the observer and controller nodes: parsing of ``joint_states`` by
joint name, the sample-order rules (duplicates, reordering, a clock that jumps
back), and per-cause rejection counters with throttled warnings.  Nothing that
fails a check is ever passed on, so it can never produce an actuation message.
"""

from __future__ import annotations

from collections import Counter
import math
import time


# rejection causes (the keys of RejectCounter.counts)
NON_FINITE = 'non_finite'
BAD_LAYOUT = 'bad_layout'
OUT_OF_ORDER = 'duplicate_or_out_of_order'
CLOCK_RESET = 'clock_jumped_back'


class Reject(Exception):
    """A message that must not be used; ``cause`` is one of the constants above."""

    def __init__(self, cause: str, detail: str = ''):
        super().__init__(detail or cause)
        self.cause = cause


def parse_measurement(msg, joint: str, with_voltage: bool) -> tuple[float, float, float]:
    """
    (speed [rad/s], i_q [A], applied u_q [V] or NaN) from a contract ``joint_states`` message.

    Entries are found by name (``joint`` and ``joint + "_u_q"``), not by position.
    """
    names = msg.name
    try:
        if len(names) >= 2 and names[0] == joint and names[1] == joint + '_u_q':
            i, j = 0, 1
        else:
            i = names.index(joint)
            j = names.index(joint + '_u_q') if with_voltage else -1
        speed = msg.velocity[i]
        i_q = msg.effort[i]
        u_q = msg.effort[j] if with_voltage else math.nan
    except (ValueError, IndexError):
        raise Reject(
            BAD_LAYOUT,
            f"joint_states lacks '{joint}'"
            + (f"/'{joint}_u_q'" if with_voltage else '')
            + f' entries with velocity/effort (names {list(names)!r})',
        ) from None
    if not (
        math.isfinite(speed) and math.isfinite(i_q) and (not with_voltage or math.isfinite(u_q))
    ):
        raise Reject(NON_FINITE, f'non-finite measurement speed={speed}, i_q={i_q}, u_q={u_q}')
    return speed, i_q, u_q


def parse_estimates(msg, labels: list[str]) -> list[float]:
    """
    Return the estimate values of a ``disturbance_estimates`` message.

    The values are checked against ``labels``.
    """
    values = list(msg.position)
    if len(values) != len(labels) or (len(msg.name) and list(msg.name) != labels):
        raise Reject(
            BAD_LAYOUT, f'estimates {list(msg.name)!r} x {len(values)} values, expected {labels!r}'
        )
    if not all(math.isfinite(v) for v in values):
        raise Reject(NON_FINITE, f'non-finite estimates {values!r}')
    return values


class SampleOrder:
    """
    Accepts strictly increasing sample indices.

    A repeat or a small step back (reordering) is rejected.  A step back of more
    than ``reset_samples`` is a clock reset (a simulation restarted): that message
    is rejected too, and the caller is told to forget its state, so the next
    message starts a new timeline.
    """

    def __init__(self, reset_samples: int):
        self.reset_samples = int(reset_samples)
        self.last = None

    def check(self, k: int) -> None:
        """Raise Reject unless k is newer than the last accepted sample."""
        if self.last is None or k > self.last:
            return
        gap = self.last - k
        if gap > self.reset_samples:
            self.last = None
            raise Reject(
                CLOCK_RESET, f'sample {k} is {gap} samples before the last one: clock reset'
            )
        raise Reject(OUT_OF_ORDER, f'sample {k} not after {self.last}')

    def accept(self, k: int) -> None:
        self.last = k


class RejectCounter:
    """Counts rejections by cause and warns at most once per ``period_s`` per cause."""

    def __init__(self, logger, period_s: float = 1.0):
        self.counts: Counter = Counter()
        self.logger = logger
        self.period_s = period_s
        self._last_warned: dict = {}

    def __call__(self, err: Reject, topic: str) -> None:
        self.counts[err.cause] += 1
        now = time.monotonic()
        if now - self._last_warned.get(err.cause, -math.inf) >= self.period_s:
            self._last_warned[err.cause] = now
            self.logger.warning(
                f'rejected {topic}: {err} ({err.cause}, {self.counts[err.cause]} so far)'
            )

    @property
    def total(self) -> int:
        return sum(self.counts.values())
