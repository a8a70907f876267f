# SPDX-FileCopyrightText: 2026 nt_event_control maintainers
# SPDX-License-Identifier: Apache-2.0

"""Trigger semantics of eq. (12) and of the baseline's rule (eq. 29)."""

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
