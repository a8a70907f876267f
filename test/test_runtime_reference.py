# SPDX-FileCopyrightText: 2026 nt_event_control maintainers
# SPDX-License-Identifier: Apache-2.0

"""The run-time speed reference of the core (no ROS): when a reference applies, what is kept."""

import math

from nt_event_control.core.errors import ParameterError
from nt_event_control.core.runtime_reference import BEYOND_MAX_SPEED
from nt_event_control.core.runtime_reference import NON_FINITE
from nt_event_control.core.runtime_reference import PENDING_FULL
from nt_event_control.core.runtime_reference import RuntimeReference
import pytest


FS = 20000.0
NS = 50_000  # ns per sample at 20 kHz
SCHED = 52.36  # rad/s, what the caller's schedule says


def run(ref, n, scheduled=SCHED):
    return [ref.value(k, k * NS, scheduled) for k in range(n)]


def test_schedule_until_the_first_reference_applies_then_the_topic():
    ref = RuntimeReference(430.0, 0.0, 1 / FS)
    assert ref.offer(100.0, 5 * NS) is None
    assert ref.offer(150.0, 8 * NS + 1) is None  # between samples 8 and 9: applies on 9
    out = run(ref, 12)
    assert out[:5] == [SCHED] * 5
    assert out[5:9] == [100.0] * 4
    assert out[9:] == [150.0] * 3
    assert ref.active and ref.applied == 2 and ref.pending == 0
    # the schedule is not read any more: a new schedule value changes nothing
    assert ref.value(12, 12 * NS, 1.0) == 150.0


def test_zero_stamp_is_the_next_sample_and_equal_stamps_keep_arrival_order():
    ref = RuntimeReference(430.0, 0.0, 1 / FS)
    assert run(ref, 3) == [SCHED] * 3
    ref.offer(10.0, 0)
    ref.offer(20.0, 0)  # same stamp, later: wins
    assert ref.value(3, 3 * NS, SCHED) == 20.0
    assert ref.applied == 2


def test_rejections_keep_the_reference_in_force():
    ref = RuntimeReference(430.0, 0.0, 1 / FS)
    ref.offer(100.0, 0)
    assert ref.value(0, 0, SCHED) == 100.0
    for bad, cause in [
        (math.nan, NON_FINITE),
        (math.inf, NON_FINITE),
        (-math.inf, NON_FINITE),
        (430.0001, BEYOND_MAX_SPEED),
        (-1e308, BEYOND_MAX_SPEED),
    ]:
        assert ref.offer(bad, 0) == cause
    assert ref.pending == 0 and ref.accepted == 1
    assert ref.value(1, NS, SCHED) == 100.0
    assert ref.offer(-430.0, 0) is None  # the limit itself is allowed, either sign
    assert ref.value(2, 2 * NS, SCHED) == -430.0


def test_pending_store_is_bounded():
    ref = RuntimeReference(430.0, 0.0, 1 / FS, max_pending=4)
    for i in range(4):
        assert ref.offer(float(i), (100 + i) * NS) is None
    assert ref.offer(9.0, 200 * NS) == PENDING_FULL
    assert ref.pending == 4
    out = run(ref, 105)
    assert out[100:104] == [0.0, 1.0, 2.0, 3.0]


def test_rate_limit_ramps_from_the_value_in_force_and_counts_gaps():
    rate = 2000.0  # rad/s^2: 0.1 rad/s per sample at 20 kHz
    ref = RuntimeReference(430.0, rate, 1 / FS)
    assert ref.value(0, 0, 50.0) == 50.0
    ref.offer(51.0, 0)
    out = [ref.value(k, k * NS, 50.0) for k in range(1, 12)]
    assert out[:9] == pytest.approx([50.0 + 0.1 * i for i in range(1, 10)], abs=1e-12)
    assert out[9:] == pytest.approx([51.0, 51.0], abs=1e-12)
    ref.offer(40.0, 0)
    assert ref.value(20, 20 * NS, 50.0) == pytest.approx(51.0 - 0.1 * 9, abs=1e-12)  # 9 samples on


def test_reset_goes_back_to_the_schedule():
    ref = RuntimeReference(430.0, 0.0, 1 / FS)
    ref.offer(100.0, 0)
    ref.offer(200.0, 50 * NS)
    assert ref.value(0, 0, SCHED) == 100.0
    ref.reset()
    assert ref.pending == 0 and not ref.active
    assert run(ref, 60) == [SCHED] * 60


@pytest.mark.parametrize(
    'args, name',
    [
        ((0.0, 0.0, 1e-4), 'reference_max_speed_rpm'),
        ((math.nan, 0.0, 1e-4), 'reference_max_speed_rpm'),
        ((430.0, -1.0, 1e-4), 'reference_rate_limit_rad_s2'),
        ((430.0, math.inf, 1e-4), 'reference_rate_limit_rad_s2'),
    ],
)
def test_bad_settings_name_the_parameter(args, name):
    with pytest.raises(ParameterError, match=name):
        RuntimeReference(*args)
