# SPDX-FileCopyrightText: 2026 nt_event_control maintainers
# SPDX-License-Identifier: Apache-2.0

"""Trigger semantics of eq. (12) and of the baseline's rule (eq. 29)."""

import math

from hypothesis import given
from hypothesis import settings
from hypothesis import strategies as st
from nt_event_control.core.errors import ParameterError
from nt_event_control.core.trigger import FixedThresholdTrigger
from nt_event_control.core.trigger import PeriodicTrigger
from nt_event_control.core.trigger import RelativeAbsoluteTrigger
import numpy as np
import pytest


def test_fixed_threshold_fires_iff_deviation_exceeds_m_and_holds_between():
    trig = FixedThresholdTrigger(0.5)
    rng = np.random.default_rng(3)
    w_seq = np.cumsum(rng.normal(scale=0.2, size=2000))
    held = None
    fires = 0
    for k, w in enumerate(w_seq):
        before = trig.u
        fired, u = trig.update(k * 1e-3, float(w))
        if k == 0:
            assert fired and u == w  # t_1 = 0
        else:
            assert fired == (abs(w - before) > 0.5)
            assert u == (w if fired else before)
            assert abs(w - u) <= 0.5  # after the decision the deviation is bounded by m
        fires += fired
        held = u
    assert trig.count == fires and 1 < fires < 2000
    assert held == trig.u


def test_threshold_equality_does_not_fire():
    trig = FixedThresholdTrigger(0.25)
    trig.update(0.0, 1.0)
    assert trig.update(0.1, 1.25) == (False, 1.0)
    assert trig.update(0.2, 1.2500001)[0] is True


def test_m_zero_fires_every_sample_even_if_w_is_constant():
    trig = FixedThresholdTrigger(0.0)
    fires = [trig.update(k * 1e-3, 1.0)[0] for k in range(100)]
    assert all(fires) and trig.count == 100
    per = PeriodicTrigger()
    assert all(per.update(k * 1.0, 0.0)[0] for k in range(10))


def test_relative_absolute_rule_and_maximum_interval():
    trig = RelativeAbsoluteTrigger(gamma=0.1, sigma=0.5, t_max=1.0)
    assert trig.update(0.0, 10.0) == (True, 10.0)
    assert trig.update(0.1, 11.4)[0] is False  # |1.4| < 0.1*10 + 0.5
    assert trig.update(0.2, 11.5)[0] is True  # |1.5| >= 1.5
    assert trig.update(0.3, 11.5)[0] is False
    assert trig.update(1.2, 11.5)[0] is True  # t - t_k = 1.0 >= t_max


def test_reset_makes_next_sample_fire():
    trig = FixedThresholdTrigger(1.0)
    trig.update(0.0, 0.0)
    assert not trig.update(0.1, 0.5)[0]
    trig.reset()
    assert trig.update(0.2, 0.5) == (True, 0.5)


@pytest.mark.parametrize(
    'make,name',
    [
        (lambda: FixedThresholdTrigger(-0.1), 'm'),
        (lambda: RelativeAbsoluteTrigger(-1, 0.5, 0.5), 'baseline_gamma'),
        (lambda: RelativeAbsoluteTrigger(0.1, 0.5, 0.0), 'baseline_t_max_s'),
    ],
)
def test_bad_trigger_parameters(make, name):
    with pytest.raises(ParameterError, match=f"'{name}'"):
        make()


# ---- invariants of the rules, on random candidate sequences (hypothesis) -----------------------

candidates = st.lists(
    st.floats(-100.0, 100.0, allow_nan=False) | st.sampled_from([math.nan, math.inf, -math.inf]),
    min_size=1,
    max_size=200,
)


def _run(trigger, ws, dt=1e-3):
    out = []
    for k, w in enumerate(ws):
        before = trigger.u
        fired, u = trigger.update(k * dt, w)
        out.append((k * dt, w, before, fired, u, trigger.t_last))
    return out


@settings(max_examples=200, deadline=None)
@given(st.floats(0.0, 10.0, allow_nan=False), candidates)
def test_fixed_threshold_invariants_of_eq12(m, ws):
    """The held u changes only at firing samples; between them |w - u| <= m; count = firings."""
    trig = FixedThresholdTrigger(m)
    rows = _run(trig, ws)
    fired_count = 0
    for t, w, before, fired, u, t_last in rows:
        if not fired:
            assert u == before  # the held value changes only at a trigger instant
            if math.isfinite(w) and t_last is not None:
                assert abs(w - u) <= m  # eq. (12): no deviation beyond m goes unsent
        else:
            fired_count += 1
            assert u == w and math.isfinite(w) and t_last == t
            assert fired_count == 1 or m == 0.0 or abs(w - before) > m  # fired for a reason
    assert trig.count == fired_count  # one actuation message per trigger instant
    finite = [w for w in ws if math.isfinite(w)]
    if m == 0.0:
        assert fired_count == len(finite)  # periodic: every good sample


@settings(max_examples=200, deadline=None)
@given(
    st.floats(0.0, 0.5, allow_nan=False),
    st.floats(0.0, 5.0, allow_nan=False),
    st.floats(1e-3, 0.1, allow_nan=False),
    candidates,
)
def test_relative_absolute_invariants_of_eq29(gamma, sigma, t_max, ws):
    """Between firings |w - u| < gamma |u| + sigma and t - t_k < t_max; count = firings."""
    trig = RelativeAbsoluteTrigger(gamma, sigma, t_max)
    rows = _run(trig, ws)
    fired_count = 0
    t_k = None
    for t, w, before, fired, u, t_last in rows:
        if fired:
            fired_count += 1
            t_k = t
            assert u == w and t_last == t
        else:
            assert u == before
            if math.isfinite(w) and t_k is not None:
                assert abs(w - u) < gamma * abs(u) + sigma
                assert t - t_k < t_max - 1e-9  # kernels: fires at t - t_k >= t_max - 1 ns
    assert trig.count == fired_count
