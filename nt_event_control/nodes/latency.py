# SPDX-FileCopyrightText: 2026 nt_event_control maintainers
# SPDX-License-Identifier: Apache-2.0

"""
Per-sample decision latency of the loop, in fixed memory.

The plant (paced) and the bridge measure, for every sample they publish, the time from the
sample's instant to the receipt of the controller's ``lockstep/decided`` for it:

* the **origin** is the sample's instant on ``time.monotonic_ns()``: for the paced plant the
  instant its sample is due, t_0 + k / (fs x real_time_factor) of wall time (so that the
  plant's own publishing delay, a tick late, counts too: a motor samples at its instant); for
  the bridge the arrival of the board's monitoring line;
* the **end** is the receipt of ``lockstep/decided`` ``[k, ...]`` by the plant or bridge.  The
  controller publishes a sample's command (when it fires) before its ``decided``, so the figure
  is an upper bound of the measurement -> command latency of a triggered sample.

A node that runs for days keeps nothing per sample beyond a fixed window
(:class:`DecisionLatency`) and fixed histograms (:class:`LogHistogram`):

* quantiles come from log-spaced bins (histogram.py), ``BINS_PER_DECADE`` per decade
  from ``LOW_S`` to ``HIGH_S``: a quantile is the geometric middle of its bin, clamped to the
  exact minimum and maximum seen, so it is within ``RESOLUTION`` (relative) of the sample
  quantile of the data (numpy's ``inverted_cdf``); the maximum is exact;
* a sample is **undecided** when no decision for it arrived: skipped by the controller (a later
  sample was decided), decided only after ``WINDOW`` newer samples were published (then counted
  in ``late`` too), or not decided yet when the summary is taken.  ``pending`` is the part of
  them published after the newest decision received (in flight, or the controller is gone),
  ``at_start`` those published before the first decision (the loop's start-up: a controller
  takes no sample before it has matched a ``u_q_command`` subscriber).  ``undecided`` =
  published - decided, exactly.

No ROS here: the nodes call :meth:`DecisionLatency.offer` when they publish a sample and
:meth:`DecisionLatency.decide` when ``lockstep/decided`` arrives.  Thread-safe (the bridge offers
from its serial reader thread and decides in the executor's).
"""

from __future__ import annotations

from array import array
import threading

from ..histogram import LogHistogram


WINDOW = 16_384  # samples a decision may come after its sample (0.82 s at 20 kHz, 8.2 s at 2 kHz)
# the summary's figures the benches tabulate (DecisionLatency.summary has these and two counts)
FIGURES = (
    'decision_latency_ms_p50',
    'decision_latency_ms_p99',
    'decision_latency_ms_max',
    'undecided_samples',
    'undecided_pending',
    'undecided_at_start',
)


class DecisionLatency:
    """
    Sample instant -> decision receipt, per sample, in a fixed window and fixed histograms.

    ``offer(k, origin_ns)`` when sample k is published (k increasing), ``decide(k, now_ns)`` when
    the decision on sample k arrives.  ``run`` is the histogram of the whole run [s],
    ``period`` the one since the last :meth:`take_period` (for /diagnostics).  Memory: two
    arrays of ``window`` integers and two histograms, whatever the run's length.
    """

    def __init__(self, window: int = WINDOW):
        if int(window) < 1:
            raise ValueError(f'DecisionLatency: window must be >= 1 sample, got {window}')
        self.window = int(window)
        self._k = array('q', [-1]) * self.window  # sample waiting in each slot (-1: none)
        self._origin = array('q', bytes(8 * self.window))  # its instant [ns]
        self._seq = array('q', bytes(8 * self.window))  # its publication number (1, 2, ...)
        self.run = LogHistogram()
        self.period = LogHistogram()
        self.offered = 0  # samples published
        self.decided = 0  # of them: a decision arrived (within the window)
        self.late = 0  # decisions for a sample out of the window (>= ``window`` samples old)
        self.unmatched = 0  # decisions for no waiting sample (repeats, late, unknown samples)
        self.evicted = 0  # samples that left the window undecided
        self._newest_seq = 0  # publication number of the newest sample decided
        self._first_seq = None  # publication number of the first sample decided
        self._newest_k = None
        self._last_offered_k = None
        self._lock = threading.Lock()

    def offer(self, k: int, origin_ns: int) -> None:
        """Sample k, whose instant is ``origin_ns`` (monotonic), is published."""
        slot = k % self.window
        with self._lock:
            if self._k[slot] >= 0:
                self.evicted += 1
            self.offered += 1
            self._k[slot] = k
            self._origin[slot] = origin_ns
            self._seq[slot] = self.offered
            self._last_offered_k = k

    def decide(self, k: int, now_ns: int):
        """Take the decision on sample k, arrived at ``now_ns``; return its latency [s] or None."""
        slot = k % self.window
        with self._lock:
            if self._k[slot] != k:
                self.unmatched += 1
                last = self._last_offered_k
                if last is not None and k <= last - self.window:
                    self.late += 1
                return None
            self._k[slot] = -1
            self.decided += 1
            if self._first_seq is None:
                self._first_seq = self._seq[slot]
            if self._newest_k is None or k > self._newest_k:
                self._newest_k = k
                self._newest_seq = self._seq[slot]
            latency_s = max(0, now_ns - self._origin[slot]) * 1e-9
        self.run.add(latency_s)
        self.period.add(latency_s)
        return latency_s

    @property
    def undecided(self) -> int:
        """Return the samples published that no decision arrived for (so far)."""
        return self.offered - self.decided

    @property
    def pending(self) -> int:
        """Return the samples published after the newest one decided (in flight, or no one)."""
        return self.offered - self._newest_seq

    @property
    def before_first(self) -> int:
        """Return the samples published before the first one decided (start-up; 0 if none)."""
        return 0 if self._first_seq is None else self._first_seq - 1

    @property
    def skipped(self) -> int:
        """Return the undecided samples published before the newest one decided (not in flight)."""
        return self.undecided - self.pending

    def take_period(self) -> tuple:
        """Return (p50, p99, max) [s] since the previous call (None if none) and start afresh."""
        h = self.period
        out = (h.quantile(0.5), h.quantile(0.99), h.max)
        h.reset()
        return out

    def summary(self, prefix: str = 'decision_latency') -> dict:
        """Return the run's figures for a summary line: ms to 3 decimals, counts."""
        h = self.run
        out = {}
        for name, value in (('p50', h.quantile(0.5)), ('p99', h.quantile(0.99)), ('max', h.max)):
            out[f'{prefix}_ms_{name}'] = None if value is None else round(1e3 * value, 3)
        out['decided_samples'] = self.decided
        out['undecided_samples'] = self.undecided
        out['undecided_pending'] = self.pending
        out['undecided_at_start'] = self.before_first  # published before the first decision
        out['decisions_late'] = self.late
        return out


def diagnostics_values(tracker: DecisionLatency) -> list:
    """Return /diagnostics key/values: the run's p50/p99/max, the last period's, the counts."""
    p50, p99, largest = tracker.take_period()
    run = tracker.run

    def ms(v):
        return None if v is None else 1e3 * v

    return [
        ('decision latency p50', ms(run.quantile(0.5)), 'ms'),
        ('decision latency p99', ms(run.quantile(0.99)), 'ms'),
        ('decision latency max', ms(run.max), 'ms'),
        ('decision latency p99 (last period)', ms(p99), 'ms'),
        ('decision latency max (last period)', ms(largest), 'ms'),
        ('decided samples', tracker.decided),
        ('undecided samples', tracker.undecided),
        ('undecided pending', tracker.pending),
        ('undecided at start', tracker.before_first),
    ]
