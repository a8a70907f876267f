# SPDX-FileCopyrightText: 2026 nt_event_control maintainers
# SPDX-License-Identifier: Apache-2.0

"""
Quantiles in fixed memory: counts in log-spaced bins (no ROS).

A node that runs for days reports medians, p99 and extremes of per-sample figures (the decision
latency, nodes/latency.py; a board's stamp lag, simplefoc/link.py) without keeping the samples:
``BINS_PER_DECADE`` bins per decade from ``LOW_S`` to ``HIGH_S``, a quantile the geometric middle
of its bin clamped to the exact minimum and maximum, so within ``RESOLUTION`` (relative) of the
sample quantile of the data (numpy's ``inverted_cdf``).
"""

from __future__ import annotations

from array import array
import math


LOW_S = 1e-6  # s; below it: the underflow bin (quantiles there are the exact minimum)
HIGH_S = 100.0  # s; above it: the overflow bin (quantiles there are the exact maximum)
BINS_PER_DECADE = 100
# relative half-width of a bin: a quantile is within this factor of the sample quantile
RESOLUTION = math.sqrt(10.0 ** (1.0 / BINS_PER_DECADE)) - 1.0  # 1.16 %


class LogHistogram:
    """
    Counts of positive values in fixed log-spaced bins; quantiles to ``resolution``.

    ``bins_per_decade`` bins per decade over [``low``, ``high``), plus an underflow bin (values
    below ``low``, zero included) and an overflow bin.  Holds ``len(self)`` counters, the count,
    the exact minimum and maximum: its memory does not depend on how many values it saw.
    """

    def __init__(self, low: float = LOW_S, high: float = HIGH_S, bins_per_decade=BINS_PER_DECADE):
        if not (0.0 < low < high) or not math.isfinite(high):
            raise ValueError(f'LogHistogram: need 0 < low < high, got low={low}, high={high}')
        if int(bins_per_decade) < 1:
            raise ValueError(f'LogHistogram: bins_per_decade must be >= 1, got {bins_per_decade}')
        self.low, self.high = float(low), float(high)
        self.bins_per_decade = int(bins_per_decade)
        self._log_low = math.log10(self.low)
        n = int(math.ceil((math.log10(self.high) - self._log_low) * self.bins_per_decade))
        self._n = n  # regular bins; index 0 is underflow, n + 1 overflow
        self.counts = array('q', bytes(8 * (n + 2)))
        self.resolution = math.sqrt(10.0 ** (1.0 / self.bins_per_decade)) - 1.0
        self.reset()

    def __len__(self) -> int:
        return len(self.counts)

    def reset(self) -> None:
        """Forget every value (the bins stay allocated)."""
        counts = self.counts
        for i in range(len(counts)):
            counts[i] = 0
        self.count = 0
        self.min = None
        self.max = None

    def _index(self, v: float) -> int:
        if not v >= self.low:  # NaN lands here too (the nodes never add one)
            return 0
        if v >= self.high:
            return self._n + 1
        i = int((math.log10(v) - self._log_low) * self.bins_per_decade)
        return min(i, self._n - 1) + 1

    def add(self, v: float) -> None:
        """Count one value."""
        self.counts[self._index(v)] += 1
        self.count += 1
        if self.min is None or v < self.min:
            self.min = v
        if self.max is None or v > self.max:
            self.max = v

    def edges(self, i: int) -> tuple:
        """Return the [lower, upper) edges of regular bin ``i`` (1..n)."""
        lo = 10.0 ** (self._log_low + (i - 1) / self.bins_per_decade)
        return lo, 10.0 ** (self._log_low + i / self.bins_per_decade)

    def quantile(self, q: float):
        """
        Return the quantile at q, 0 <= q <= 1, of the values counted; None if there are none.

        The value of rank ceil(q n) (numpy's ``inverted_cdf``; rank 1 for q = 0) lies in one bin;
        the answer is that bin's geometric middle clamped to [min, max]: within ``resolution``
        of it.  Underflow and overflow bins answer the exact min and max.
        """
        if not 0.0 <= q <= 1.0:
            raise ValueError(f'quantile: q must be within [0, 1], got {q}')
        if not self.count:
            return None
        return self.at_rank(max(1, math.ceil(q * self.count)))

    def at_rank(self, rank: int):
        """Return the ``rank``-th smallest value counted (1-based), within ``resolution``."""
        if not 1 <= rank <= self.count:
            raise ValueError(f'at_rank: rank must be within [1, {self.count}], got {rank}')
        seen = 0
        for i, c in enumerate(self.counts):
            seen += c
            if seen >= rank:
                break
        if i == 0:
            return self.min
        if i == self._n + 1:
            return self.max
        lo, hi = self.edges(i)
        return min(max(math.sqrt(lo * hi), self.min), self.max)


class SignedLogHistogram:
    """
    Quantiles of values of either sign in fixed memory: two :class:`LogHistogram`.

    The magnitudes of the negative values go to one, the rest (zero included) to the other; a
    quantile is within ``resolution`` (relative) of the sample quantile, the minimum and maximum
    are exact.  For a stamp lag (arrival - due instant), which a clock offset makes negative.
    """

    def __init__(self, low: float = LOW_S, high: float = HIGH_S, bins_per_decade=BINS_PER_DECADE):
        self.negative = LogHistogram(low, high, bins_per_decade)
        self.positive = LogHistogram(low, high, bins_per_decade)
        self.resolution = self.positive.resolution
        self.min = self.max = None

    @property
    def count(self) -> int:
        return self.negative.count + self.positive.count

    def reset(self) -> None:
        """Forget every value."""
        self.negative.reset()
        self.positive.reset()
        self.min = self.max = None

    def add(self, v: float) -> None:
        """Count one value."""
        if v < 0.0:
            self.negative.add(-v)
        else:
            self.positive.add(v)
        if self.min is None or v < self.min:
            self.min = v
        if self.max is None or v > self.max:
            self.max = v

    def quantile(self, q: float):
        """Return the quantile at q (as :meth:`LogHistogram.quantile`); None if empty."""
        if not 0.0 <= q <= 1.0:
            raise ValueError(f'quantile: q must be within [0, 1], got {q}')
        if not self.count:
            return None
        rank = max(1, math.ceil(q * self.count))
        n_neg = self.negative.count
        if rank <= n_neg:  # ascending order: the negatives first, the largest magnitude first
            return -self.negative.at_rank(n_neg - rank + 1)
        return self.positive.at_rank(rank - n_neg)
