# SPDX-FileCopyrightText: 2026 nt_event_control maintainers
# SPDX-License-Identifier: Apache-2.0

"""The decision-latency histogram and tracker (nodes/latency.py): quantiles, counts, memory."""

import tracemalloc

from nt_event_control.histogram import LogHistogram
from nt_event_control.histogram import RESOLUTION
from nt_event_control.histogram import SignedLogHistogram
from nt_event_control.nodes.latency import DecisionLatency
import numpy as np
import pytest


QS = (0.0, 0.01, 0.1, 0.25, 0.5, 0.9, 0.99, 0.999, 1.0)


def filled(values) -> LogHistogram:
    h = LogHistogram()
    for v in values:
        h.add(float(v))
    return h


@pytest.mark.parametrize(
    'data',
    [
        np.random.default_rng(1).lognormal(np.log(7e-4), 0.8, 20_000),  # latencies around 0.7 ms
        np.concatenate([np.full(990, 5e-4), np.full(9, 3e-3), [0.25]]),  # a tail, one outlier
        np.random.default_rng(2).uniform(1e-5, 2e-2, 5_001),
        np.array([4.2e-4]),
    ],
    ids=['lognormal', 'tail', 'uniform', 'one'],
)
def test_quantiles_are_numpys_within_the_stated_resolution(data):
    h = filled(data)
    assert h.count == len(data)
    for q in QS:
        exact = np.quantile(data, q, method='inverted_cdf')
        got = h.quantile(q)
        assert abs(got / exact - 1.0) <= RESOLUTION + 1e-12, (q, got, exact)
    assert h.max == data.max() and h.min == data.min()  # exact
    assert h.quantile(0.5) <= h.quantile(0.99) <= h.max


@pytest.mark.parametrize(
    'data',
    [
        np.random.default_rng(3).normal(0.0, 2e-3, 20_001),  # a lag around 0, both signs
        np.random.default_rng(4).normal(-5e-3, 1e-3, 3_000),  # a clock offset: all negative
        np.concatenate([np.full(10, -1e-3), np.zeros(3), np.full(10, 2e-3)]),
    ],
    ids=['both_signs', 'negative', 'with_zeros'],
)
def test_signed_quantiles_are_numpys_within_the_stated_resolution(data):
    h = SignedLogHistogram()
    for v in data:
        h.add(float(v))
    assert h.count == len(data) and h.min == data.min() and h.max == data.max()
    for q in QS:
        exact = np.quantile(data, q, method='inverted_cdf')
        got = h.quantile(q)
        assert (
            np.sign(got) == np.sign(exact) and abs(got - exact) <= RESOLUTION * abs(exact) + 1e-12
        )
    h.reset()
    assert h.count == 0 and h.quantile(0.5) is None


def test_resolution_is_what_the_module_states():
    assert RESOLUTION == pytest.approx(10 ** (1 / 200) - 1)  # half a bin, geometric: 1.16 %
    assert 0.011 < RESOLUTION < 0.012


def test_underflow_and_overflow_answer_the_exact_extremes():
    h = filled([0.0, 0.0, 0.0, 5e-3, 500.0])  # 0 < LOW_S, 500 s > HIGH_S
    assert h.quantile(0.5) == 0.0 and h.quantile(0.0) == 0.0
    assert h.quantile(1.0) == 500.0 == h.max
    assert h.quantile(0.8) == pytest.approx(5e-3, rel=RESOLUTION)
    assert LogHistogram().quantile(0.5) is None
    with pytest.raises(ValueError):
        h.quantile(1.5)


def test_reset_forgets_and_keeps_the_bins():
    h = filled([1e-3, 2e-3])
    n = len(h)
    h.reset()
    assert h.count == 0 and h.max is None and h.quantile(0.5) is None and len(h) == n


def test_tracker_counts_decided_skipped_pending_and_latencies():
    t = DecisionLatency(window=16)
    ms = 1_000_000
    for k in range(10):
        t.offer(k, k * ms)
    # decisions for 0..5 except 3 (skipped by the controller), each 2 ms after its instant
    for k in (0, 1, 2, 4, 5):
        assert t.decide(k, k * ms + 2 * ms) == pytest.approx(2e-3)
    assert t.decide(5, 99 * ms) is None  # a repeat: no second latency
    assert t.offered == 10 and t.decided == 5
    assert t.undecided == 5  # 3, and 6..9
    assert t.pending == 4  # 6..9: published after the newest decision (5)
    assert t.skipped == 1  # 3
    assert t.unmatched == 1 and t.late == 0
    s = t.summary()
    assert s['decision_latency_ms_p50'] == s['decision_latency_ms_max'] == pytest.approx(2.0)
    assert s['decided_samples'] == 5 and s['undecided_samples'] == 5
    assert s['undecided_pending'] == 4 and s['undecided_at_start'] == 0


def test_samples_before_the_first_decision_are_counted_at_start():
    t = DecisionLatency(window=16)
    for k in range(6):
        t.offer(k, 0)
    t.decide(3, 10)  # 0..2 were never taken (the controller was not ready)
    t.decide(4, 10)
    assert t.before_first == 3 and t.summary()['undecided_at_start'] == 3
    assert t.undecided == 4 and t.pending == 1 and t.skipped == 3


def test_a_decision_beyond_the_window_is_undecided_and_late():
    t = DecisionLatency(window=4)
    for k in range(10):
        t.offer(k, 0)
    assert t.evicted == 6  # 0..5 left the window undecided
    assert t.decide(2, 10) is None  # its slot holds 6 now
    assert t.late == 1 and t.decided == 0 and t.undecided == 10
    assert t.decide(9, 10) is not None
    assert t.undecided == 9 and t.pending == 0 and t.skipped == 9


def test_period_histogram_is_taken_and_restarted():
    t = DecisionLatency(window=4)
    t.offer(0, 0)
    t.decide(0, 3_000_000)
    p50, p99, largest = t.take_period()
    assert largest == pytest.approx(3e-3) and p50 == pytest.approx(3e-3, rel=RESOLUTION)
    assert t.take_period() == (None, None, None)
    assert t.run.max == pytest.approx(3e-3)  # the run's stays


def test_memory_does_not_grow_with_the_samples_seen():
    t = DecisionLatency(window=1024)
    sizes = (len(t._k), len(t._origin), len(t._seq), len(t.run), len(t.period))

    def run(n, start):
        for k in range(start, start + n):
            t.offer(k, k * 500_000)
            if k % 7:  # some never decided
                t.decide(k, k * 500_000 + (k % 5000) * 1000)

    run(20_000, 0)  # warm up: every bin and slot touched
    tracemalloc.start()
    before = tracemalloc.get_traced_memory()[0]
    run(100_000, 20_000)  # five times the samples, 100 x the window
    grown = tracemalloc.get_traced_memory()[0] - before
    tracemalloc.stop()
    assert (len(t._k), len(t._origin), len(t._seq), len(t.run), len(t.period)) == sizes
    assert t.offered == 120_000 and t.undecided > 17_000
    assert grown < 4096, f'{grown} bytes more after 100,000 samples'
