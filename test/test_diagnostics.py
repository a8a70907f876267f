# SPDX-FileCopyrightText: 2026 nt_event_control maintainers
# SPDX-License-Identifier: Apache-2.0

"""The /diagnostics publisher: levels and transitions, rate, rate limit, formatting, no growth."""

import gc
import math
import time
import tracemalloc

from diagnostic_msgs.msg import DiagnosticArray
from nt_event_control.nodes.diagnostics import check_period
from nt_event_control.nodes.diagnostics import declare_period
from nt_event_control.nodes.diagnostics import DiagnosticsPublisher
from nt_event_control.nodes.diagnostics import format_value
from nt_event_control.nodes.diagnostics import key_values
from nt_event_control.nodes.diagnostics import Level
from nt_event_control.nodes.diagnostics import MIN_INTERVAL_S
from nt_event_control.nodes.diagnostics import QOS_DIAGNOSTICS
from nt_event_control.nodes.diagnostics import Rate
from nt_event_control.nodes.diagnostics import Report
from nt_event_control.nodes.diagnostics import TOPIC_DIAGNOSTICS
from nt_event_control.nodes.parameters import StartupError
from nt_event_control.nodes.runner import make_executor
import pytest
import rclpy
from rclpy.clock import ClockType
import ros_helpers  # noqa: F401  (private ROS_DOMAIN_ID, loopback discovery)


class Ctx:
    """A private rclpy context with the given --ros-args."""

    def __init__(self, *ros_args):
        self.args = ['test'] + (['--ros-args', *ros_args] if ros_args else [])

    def __enter__(self):
        self.context = rclpy.Context()
        rclpy.init(args=self.args, context=self.context)
        return self.context

    def __exit__(self, *exc):
        rclpy.shutdown(context=self.context)
        return False


class Probe:
    """A node that counts samples and reports them, and a subscriber that keeps what it sees."""

    def __init__(self, ctx, period_s, namespace=''):
        self.node = rclpy.create_node('probe', namespace=namespace, context=ctx)
        self.state = {'level': Level.OK, 'message': 'tracking', 'samples': 0}
        self.diag = DiagnosticsPublisher(
            self.node, 'loop', self.report, period_s, hardware_id='/dev/ttyTEST'
        )
        self.listener = rclpy.create_node('listener', context=ctx)
        self.seen = []  # (monotonic arrival time, DiagnosticStatus)
        self.listener.create_subscription(
            DiagnosticArray, TOPIC_DIAGNOSTICS, self._on_array, QOS_DIAGNOSTICS
        )
        self.ex = make_executor(context=ctx)
        self.ex.add_node(self.node)
        self.ex.add_node(self.listener)

    def report(self):
        s = self.state
        return Report(
            s['level'],
            s['message'],
            [('samples', s['samples']), ('trigger rate', 1234.5678, 'Hz'), ('tripped', False)],
        )

    def _on_array(self, msg):
        for status in msg.status:
            self.seen.append((time.monotonic(), status))

    def spin_for(self, seconds):
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            self.ex.spin_once(timeout_sec=0.02)

    def spin_until(self, cond, timeout_s=10.0):
        end = time.monotonic() + timeout_s
        while not cond() and time.monotonic() < end:
            self.ex.spin_once(timeout_sec=0.02)
        assert cond(), 'condition not met within the timeout'

    def close(self):
        self.ex.shutdown()
        self.node.destroy_node()
        self.listener.destroy_node()


def level_of(status) -> Level:
    return Level(status.level[0] if isinstance(status.level, bytes) else status.level)


def test_transitions_ok_warn_error_ok_with_reasons_and_values():
    with Ctx() as ctx:
        probe = Probe(ctx, period_s=60.0)  # only forced updates in this test
        try:
            phases = [
                (Level.OK, 'tracking'),
                (Level.WARN, 'estimates stale for 20 samples'),
                (Level.ERROR, 'over-current trip: |i_q| = 32.1 A'),
                (Level.OK, 'tracking'),
            ]
            for i, (level, message) in enumerate(phases):
                probe.state.update(level=level, message=message, samples=100 * i)
                probe.spin_for(MIN_INTERVAL_S * 1.5)  # let the rate limit pass
                n = len(probe.seen)
                probe.diag.force_update()
                probe.spin_until(lambda n=n: len(probe.seen) > n)
            got = [(level_of(s), s.message) for _, s in probe.seen]
            assert got == phases
            last = probe.seen[-1][1]
            assert last.name == 'probe: loop'
            assert last.hardware_id == '/dev/ttyTEST'
            assert [(kv.key, kv.value) for kv in last.values] == [
                ('samples', '300'),
                ('trigger rate [Hz]', '1234.57'),
                ('tripped', 'false'),
            ]
        finally:
            probe.close()


def test_periodic_rate_follows_the_parameter_on_the_steady_clock():
    period = 0.2
    with Ctx() as ctx:
        probe = Probe(ctx, period_s=period)
        try:
            # the timer: this period, on the steady clock (a stopped sim clock does not stop it)
            assert probe.diag._timer.timer_period_ns == int(period * 1e9)
            assert probe.diag._timer.clock.clock_type == ClockType.STEADY_TIME
            t0 = time.monotonic()
            probe.spin_for(2.5)
            elapsed = time.monotonic() - t0
            # rcl calls the timer on its grid t0 + n * period (a late call is not repeated and
            # does not shift the grid), so there is at most one status per period, however busy
            # the machine; how many of the grid points a busy machine serves is not asserted
            assert 2 <= len(probe.seen) <= elapsed / period + 1
            assert all(level_of(s) == Level.OK for _, s in probe.seen)
        finally:
            probe.close()


def test_forced_updates_are_rate_limited_and_the_last_request_is_not_lost():
    with Ctx() as ctx:
        probe = Probe(ctx, period_s=60.0)
        try:
            probe.diag.force_update()
            assert probe.diag.published == 1
            probe.state.update(level=Level.ERROR, message='controller lost')
            for _ in range(1000):
                probe.diag.force_update()  # a burst inside MIN_INTERVAL_S
            assert probe.diag.published == 1  # nothing more sent now
            probe.spin_for(4 * MIN_INTERVAL_S)
            assert probe.diag.published == 2  # the burst became one deferred status
            assert [level_of(s) for _, s in probe.seen] == [Level.OK, Level.ERROR]
        finally:
            probe.close()


def test_nothing_grows_per_sample_or_per_publication():
    # a publisher alone: no subscriber in this process whose queue would hold what is sent
    with Ctx() as ctx:
        node = rclpy.create_node('probe', context=ctx)
        state = {'samples': 0}
        rate = Rate()

        def report():
            n = state['samples']
            return Report(Level.OK, 'tracking', [('samples', n), ('rate', rate(n, n / 1e3), 'Hz')])

        diag = DiagnosticsPublisher(node, 'loop', report, 60.0)
        try:
            for k in range(200):  # warm up (message classes, logging, caches)
                state['samples'] = k
                diag.publish()
            gc.collect()
            tracemalloc.start()
            try:
                before = tracemalloc.take_snapshot()
                for k in range(200, 40200):
                    state['samples'] = k
                    diag.publish()
                gc.collect()
                after = tracemalloc.take_snapshot()
            finally:
                tracemalloc.stop()
            growth = sum(s.size_diff for s in after.compare_to(before, 'filename'))
            assert diag.published == 40200
            # one object kept per publication would be >= 40000 x 28 bytes = 1.1 MB; rclpy's own
            # publish holds a pool that varies by up to about 0.1 MB whatever the count
            assert growth < 256 * 1024, f'{growth} bytes more after 40000 publications'
        finally:
            node.destroy_node()


def test_a_failing_provider_is_reported_as_error_not_raised():
    with Ctx() as ctx:
        probe = Probe(ctx, period_s=60.0)
        try:
            probe.diag.provider = lambda: 1 / 0
            status = probe.diag.publish()
            assert level_of(status) == Level.ERROR
            assert 'ZeroDivisionError' in status.message
        finally:
            probe.close()


def test_status_name_keeps_the_namespace():
    with Ctx() as ctx:
        node = rclpy.create_node('plant', namespace='/robot1', context=ctx)
        try:
            diag = DiagnosticsPublisher(node, 'loop', lambda: Report(Level.STALE, 'no data'))
            assert diag.name == 'robot1/plant: loop'
            status = diag.publish()
            assert level_of(status) == Level.STALE
            assert status.hardware_id == 'none'
        finally:
            node.destroy_node()


@pytest.mark.parametrize('value', ['0.0', '-1.0', '100.0', '.nan', 'fast'])
def test_bad_period_parameter_is_named(value):
    with Ctx('-p', f'diagnostics_period_s:={value}') as ctx:
        node = rclpy.create_node(
            'probe', context=ctx, automatically_declare_parameters_from_overrides=False
        )
        try:
            with pytest.raises(StartupError, match="parameter 'diagnostics_period_s'"):
                declare_period(node)
        finally:
            node.destroy_node()


def test_period_parameter_default_and_override():
    with Ctx('-p', 'diagnostics_period_s:=0.5') as ctx:
        node = rclpy.create_node('probe', context=ctx)
        try:
            assert declare_period(node) == 0.5
        finally:
            node.destroy_node()
    with Ctx() as ctx:
        node = rclpy.create_node('probe', context=ctx)
        try:
            assert declare_period(node) == 1.0
        finally:
            node.destroy_node()
    for bad in (math.nan, math.inf, 0.05, True, '1'):
        with pytest.raises(StartupError, match='diagnostics_period_s'):
            check_period(bad)


def test_values_are_plain_strings_with_the_unit_in_the_key():
    assert format_value(3) == '3'
    assert format_value(0.000123456789) == '0.000123457'
    assert format_value(float('nan')) == 'nan'
    assert format_value(True) == 'true'
    assert format_value(None) == 'n/a'
    assert format_value('/dev/ttyACM0') == '/dev/ttyACM0'
    kvs = key_values([('lag', 2.5, 'samples'), ('link', 'running'), ('count', 7, '')])
    assert [(kv.key, kv.value) for kv in kvs] == [
        ('lag [samples]', '2.5'),
        ('link', 'running'),
        ('count', '7'),
    ]


def test_rate_is_the_count_difference_over_the_time_difference():
    rate = Rate()
    assert rate(10, 1.0) is None
    assert rate(30, 3.0) == 10.0
    assert rate(30, 3.0) is None  # no time passed
    assert rate(35, 4.0) == 5.0
