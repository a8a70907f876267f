# SPDX-FileCopyrightText: 2026 nt_event_control maintainers
# SPDX-License-Identifier: Apache-2.0

"""
Stamps on the sample grid, the bridge's timeline on ROS time, the schedule's run time.

Unit tests of :mod:`nt_event_control.nodes.timeline`, then the controller fed stamps on ROS time
(as the bridge stamps them): the reference schedule runs from its first sample, a forward gap
(a reconnect) is no clock reset, a jump back (a restarted simulation) is.
"""

from fractions import Fraction
import math
import time

from nt_event_control.nodes.contract import QOS_COMMAND
from nt_event_control.nodes.contract import QOS_ESTIMATES
from nt_event_control.nodes.contract import QOS_MEASUREMENT
from nt_event_control.nodes.contract import sample_index
from nt_event_control.nodes.contract import sample_ns
from nt_event_control.nodes.contract import stamp_to_ns
from nt_event_control.nodes.controller_node import ControllerNode
from nt_event_control.nodes.controller_state import QOS_STATE
from nt_event_control.nodes.runner import make_executor
from nt_event_control.nodes.timeline import BridgeTimeline
from nt_event_control.nodes.timeline import grid_ns
from nt_event_control.nodes.timeline import ROS_TIME_FROM_NS
from nt_event_control.nodes.timeline import SampleGrid
from nt_event_control.nodes.timeline import ScheduleClock
import pytest
import rclpy
from ros_helpers import ros_args
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray


# ---- the grid ----------------------------------------------------------------------------------


@pytest.mark.parametrize('fs', [20000.0, 2000.0, 3000.0, 1234.5])
def test_grid_is_exact_and_agrees_with_the_plant_stamps(fs):
    grid = SampleGrid(fs)
    exact = Fraction(10**9) / Fraction(fs)
    for k in list(range(0, 5000, 7)) + [240_000, 10**7]:
        assert grid.ns(k) == sample_ns(k, fs)  # the simulated plant's stamps
        assert abs(grid.ns(k) - k * exact) <= Fraction(1, 2)
        assert sample_index(grid.ns(k), fs) == k
    # on ROS time (k ~ 3.6e12 at 2 kHz) floats lose the grid, the exact stamps keep it
    k = sample_index(1_800_000_000 * 10**9, fs)
    for j in range(k, k + 2000, 37):
        assert abs(grid.ns(j) - j * exact) <= Fraction(1, 2)
        assert sample_index(grid.ns(j), fs) == j
        assert grid.ns(j + 1) > grid.ns(j)
    assert grid_ns(k, fs) == grid.ns(k)


def test_index_at_or_after_is_the_first_grid_point_not_before():
    grid = SampleGrid(2000.0)
    t = 1_800_000_000_123_456_789
    k = grid.index_at_or_after(t)
    assert grid.ns(k) >= t > grid.ns(k - 1)
    assert grid.index_at_or_after(grid.ns(k)) == k


# ---- the bridge's timeline ---------------------------------------------------------------------


class FakeClocks:
    """A monotonic clock and a node clock (ROS time) that the test moves."""

    def __init__(self, ros_ns):
        self.offset = ros_ns - time.monotonic_ns()

    def now(self):
        return time.monotonic_ns() + self.offset


def test_bridge_stamps_start_at_the_enable_and_only_go_forward():
    fs = 2000.0
    tl = BridgeTimeline(fs)
    clocks = FakeClocks(1_800_000_000 * 10**9 + 123_456)
    arrival = time.monotonic_ns()
    first = [tl.stamp_ns(j, arrival + j * 500_000, clocks.now) for j in range(100)]
    assert tl.connection == 1 and all(s >= ROS_TIME_FROM_NS for s in first)
    assert [b - a for a, b in zip(first, first[1:])] == [500_000] * 99  # k / fs on the grid
    assert all(SampleGrid(fs).ns(sample_index(s, fs)) == s for s in first)
    # sample 0 is the first grid point at or after its arrival on the node's clock
    assert 0 <= first[0] - (arrival + clocks.offset) < 500_000
    # a reconnect 1 s later: j restarts at 0, the stamps jump forward
    arrival2 = arrival + 10**9
    second = [tl.stamp_ns(j, arrival2 + j * 500_000, clocks.now) for j in range(5)]
    assert tl.connection == 2 and second[0] > first[-1] + 10**9 // 2
    # the node's clock set back by an hour (NTP, a user): still only forward
    clocks.offset -= 3600 * 10**9
    third = [tl.stamp_ns(j, time.monotonic_ns(), clocks.now) for j in range(3)]
    assert tl.connection == 3 and third[0] == second[-1] + 500_000
    # a connection whose first lines were dropped: j starts at 2, sample 0 still on the grid
    fourth = tl.stamp_ns(2, time.monotonic_ns(), clocks.now)
    assert tl.connection == 4 and fourth > third[-1]
    assert tl.enable_ns == fourth - 2 * 500_000


def test_bridge_stamp_lag_is_kept_and_taken():
    tl = BridgeTimeline(2000.0)
    clocks = FakeClocks(1_800_000_000 * 10**9)
    assert tl.take_lag_ms() == (None, None)
    arrival = time.monotonic_ns()
    for j in range(10):  # line 5 arrives 3 ms late
        tl.stamp_ns(j, arrival + j * 500_000 + (3_000_000 if j == 5 else 0), clocks.now)
    last, largest = tl.take_lag_ms()
    assert largest - last == pytest.approx(3.0, abs=0.01)
    assert tl.take_lag_ms()[1] is None  # taken: the next period starts afresh


def test_schedule_clock_sim_time_is_the_stamp_ros_time_runs_from_the_first_sample():
    fs = 20000.0
    sim = ScheduleClock(fs)
    assert sim.time(1000) == 1000 / fs  # a controller that joins a simulation late
    assert sim.time(1001) == 1001 / fs and not sim.on_ros_time
    ros = ScheduleClock(fs)
    k0 = sample_index(1_800_000_000 * 10**9, fs)
    assert ros.time(k0) == 0.0 and ros.time(k0 + 20) == 20 / fs and ros.on_ros_time
    assert ros.time(k0 + 20000) == 1.0  # a gap: the run goes on
    ros.reset()
    assert ros.time(k0 + 30000) == 0.0


# ---- the controller on ROS time ----------------------------------------------------------------


FS = 20000.0
W0 = 500 * math.pi / 30
STEP_AT = 20  # samples: reference 500 -> 1500 rpm at 1 ms of run time


class RosTimeRig:
    """A controller fed measurement and estimates stamped on ROS time, with its state topic."""

    def __init__(self, ctx):
        self.ctrl = ControllerNode(context=ctx)
        self.io = rclpy.create_node('rig', context=ctx)
        self.pub_meas = self.io.create_publisher(JointState, 'joint_states', QOS_MEASUREMENT)
        self.pub_est = self.io.create_publisher(JointState, 'disturbance_estimates', QOS_ESTIMATES)
        self.states = {}
        self.io.create_subscription(
            JointState, '/controller/controller_state', self._on_state, QOS_STATE
        )
        # it plays the plant: the controller takes no sample while nobody listens to its commands
        self.io.create_subscription(Float64MultiArray, 'u_q_command', lambda m: None, QOS_COMMAND)
        self.ex = make_executor(context=ctx)
        self.ex.add_node(self.ctrl)
        self.ex.add_node(self.io)
        assert self.spin_until(
            lambda: (
                self.pub_meas.get_subscription_count() >= 1
                and self.pub_est.get_subscription_count() >= 1
                and self.ctrl.state._pub.get_subscription_count() >= 1
                and self.ctrl.pub_cmd.get_subscription_count() >= 1
            )
        )

    def _on_state(self, msg):
        self.states[stamp_to_ns(msg.header.stamp)] = dict(zip(msg.name, msg.position))

    def spin_until(self, cond, timeout=30.0):
        end = time.monotonic() + timeout
        while not cond() and time.monotonic() < end:
            self.ex.spin_once(timeout_sec=0.02)
        return cond()

    def send(self, k, wait=True):
        """Publish sample k (grid index on ROS time) and its estimates; wait for its state."""
        ns = SampleGrid(FS).ns(k)
        m = JointState()
        m.header.stamp.sec, m.header.stamp.nanosec = divmod(ns, 10**9)
        m.name = ['motor', 'motor_u_q']
        m.position = [0.0, math.nan]
        m.velocity = [W0, math.nan]
        m.effort = [0.05, 1.3]
        self.pub_meas.publish(m)
        e = JointState()
        e.header.stamp = m.header.stamp
        e.name = ['z_1_2', 'z_1_3', 'z_2_2']
        e.position = [0.0, 0.0, 0.0]
        self.pub_est.publish(e)
        if not wait:
            return None
        assert self.spin_until(lambda: ns in self.states), f'no state for sample {k}'
        return self.states[ns]

    def destroy(self):
        self.ex.shutdown()
        self.ctrl.destroy_node()
        self.io.destroy_node()


def test_controller_on_ros_time_runs_the_schedule_from_its_first_sample():
    overrides = {
        'reference_times_s': [0.0, STEP_AT / FS],
        'reference_speed_rpm': [500.0, 1500.0],
        'clock_reset_s': 0.1,
    }
    ctx = rclpy.Context()
    rclpy.init(
        args=['test'] + ros_args(overrides) + ['-p', 'controller:state_every_samples:=1'],
        context=ctx,
    )
    try:
        rig = RosTimeRig(ctx)
        k0 = sample_index(1_800_000_000 * 10**9, FS) + 7  # any grid point on ROS time
        first = [rig.send(k0 + j) for j in range(STEP_AT + 5)]
        assert [v['schedule_time_s'] for v in first] == [j / FS for j in range(STEP_AT + 5)]
        ref = [v['reference_rpm'] for v in first]
        assert ref == pytest.approx([500.0] * STEP_AT + [1500.0] * 5)
        assert first[0]['fired'] == 1.0  # the first sample fires
        triggers = first[-1]['triggers']
        # a reconnect: one second of samples missing, stamps forward -- no clock reset.  Beyond
        # max_gap_samples the sample clock needs 3 consistent messages: the first two
        # are rejected as ahead of the sample clock, the third resyncs in O(1)
        g = k0 + STEP_AT + 5 + 20000
        rig.send(g, wait=False)
        rig.send(g + 1, wait=False)
        gap = rig.send(g + 2)
        # the two measurements and their estimates (ahead of the measurement clock too)
        assert rig.ctrl.rejects.counts['ahead_of_sample_clock'] == 4
        assert rig.ctrl.clock.resyncs == 1
        assert gap['schedule_time_s'] == (STEP_AT + 5 + 20000 + 2) / FS  # the schedule goes on
        assert gap['triggers'] >= triggers  # the count goes on
        assert rig.ctrl.rejects.counts['clock_jumped_back'] == 0
        # a jump back by 10 s (a restarted source), confirmed by 3 messages: a clock reset, the
        # schedule starts again
        back = k0 - 200000
        rig.send(back, wait=False)
        rig.send(back + 1, wait=False)
        after = rig.send(back + 2)
        assert rig.ctrl.rejects.counts['clock_jumped_back'] == 2
        assert after['schedule_time_s'] == 0.0 and after['reference_rpm'] == pytest.approx(500.0)
        assert after['fired'] == 1.0 and after['triggers'] == 1.0  # a fresh timeline
        rig.destroy()
    finally:
        rclpy.try_shutdown(context=ctx)
