# SPDX-FileCopyrightText: 2026 nt_event_control maintainers
# SPDX-License-Identifier: Apache-2.0

"""
The topic contract of the loop: topic names, QoS, command liveliness, stamps.

Topic contract (doc/ros_interface.md, "Topic contract", is the normative text):

* ``joint_states`` (sensor_msgs/JointState), plant or bridge -> observer, controller;
  one message per sample, ``header.stamp`` = the sample instant t_k.
  ``name = [J, J + "_u_q"]`` with J = ``joint_name`` (default ``motor``):
  entry 0: position = rotor angle [rad], velocity = mechanical speed [rad/s],
  effort = q-axis current i_q [A]; entry 1: effort = the q-axis voltage u_q [V]
  that was applied over [t_{k-1}, t_k) (NaN position/velocity, as ros2_control's
  joint_state_broadcaster marks absent interfaces).
* ``disturbance_estimates`` (sensor_msgs/JointState), observer -> controller;
  ``header.stamp`` = the t_k of the measurement it was computed from,
  ``name`` = z_<i>_<j> (the paper's z^_{i,j}), ``position`` = the values.
* ``u_q_command`` (std_msgs/Float64MultiArray), controller -> plant or bridge;
  ``data = [u_q]`` in volts, published **only at trigger instants**.
* ``lockstep/decided`` (std_msgs/UInt64MultiArray), controller -> plant or bridge;
  ``data = [k, triggers]`` after the controller decided on sample k; the plant
  uses it to advance in lockstep (only after receiving ``triggers`` commands),
  and the paced plant and the bridge to measure each sample's decision latency
  (:mod:`.latency`).
* ``/clock`` (rosgraph_msgs/Clock) from the simulated plant.

One writer per input (``doc/one_writer.md``, :mod:`.writers`): ``u_q_command``, ``joint_states``
and ``disturbance_estimates`` each have exactly one writer; a reader follows the writer named by
its parameter (``command_writer``, ``measurement_writer``, ``estimates_writer``) or the first one
matched, and a second writer matched is a fault (nothing from the input used, the safe state);
``speed_reference`` may have several (``reference_writers`` restricts them).

The project's nodes publish and take the loop's messages as CDR bytes (:mod:`.wire`):
the same messages on the wire, so a typed publisher or subscriber of any of these topics sees
no difference.

Lockstep handshake (doc/ros_interface.md, step by step).  The topics are volatile, so a
message written before its writer matched a reader is dropped, and no node sees every match of
the loop (the plant cannot see the observer's estimates writer match the controller's reader).
So:

1. the plant publishes sample 0 once its ``joint_states`` publisher has ``lockstep_peers``
   matched subscriptions;
2. it advances k -> k+1 only after ``lockstep/decided`` reported k and ``triggers`` commands
   arrived;
3. while sample k is undecided it publishes the *same* message again (same stamp, same values)
   every ``lockstep_reoffer_s`` (0.1 s) of wall time: a **re-offer**, never a new sample;
4. the observer answers a measurement equal to the last one it accepted with the estimates of
   that sample, unchanged, without stepping;
5. the controller takes measurements only while a subscriber is matched on ``u_q_command``
   (else dropped and counted, ``no_command_subscriber``: a command into an unmatched writer
   would be lost); it answers a re-offer of a decided sample with its ``lockstep/decided``
   again, never a command (each sample is decided once: triggers = actuation messages), and of
   a waiting one with nothing; estimates equal to those it holds or paired for that sample are
   ignored (``repeated_estimates``), not rejected.

Whatever was lost at the start, the next re-offer brings it again.

Stamps (:mod:`.timeline` has the helpers).  Every ``joint_states`` stamp is a point of the sample
grid k / ``sample_rate_hz`` in integer nanoseconds, so :func:`sample_index` of it is the integer
sample index k that the observer and controller pair, order and count samples by:

* the simulated plant stamps simulated time, k / fs from 0;
* the bridge stamps ROS time on its node's clock: t_enable + j / fs for the j-th line of a
  connection, t_enable the grid point at the connection's first line and after the previous
  connection's last stamp.  Stamps only go forward; a reconnect is a forward gap.

The reference schedule runs on run time: the stamp itself on the simulated clock (stamps before
``timeline.ROS_TIME_FROM_S`` = 1e9 s), the time since the controller's first sample on ROS time.
Clock-reset rule: only a stamp more than ``clock_reset_s`` *behind* the last one, confirmed as
below, is a clock reset (a restarted simulation: the node starts over, schedule and trigger count
included).  A forward gap (a reconnect, missed samples) is no clock reset: the schedule and the
counts go on; beyond ``max_gap_samples`` it is a resync once confirmed.

Stamps and the sample clock (what a subscriber accepts; ``nodes/inputs.py`` implements it):

* a stamp is valid when ``sec >= 0`` and ``0 <= nanosec < 1e9`` (else ``bad_stamp``); sample
  k = round(stamp * sample_rate_hz);
* each subscriber keeps the *sample clock* of the measurements it accepted: the last accepted k.
  The next sample is accepted when 1 <= k - last <= ``max_gap_samples`` (50 by default); a
  message equal to the last accepted one (stamp and values) is a re-offer (above: answered, not
  rejected, no clock moves); any other repeat or a step back of at most ``clock_reset_s`` is
  rejected (``duplicate_or_out_of_order``);
* a stamp more than ``max_gap_samples`` ahead of the sample clock is rejected and counted as
  ``ahead_of_sample_clock`` (AHEAD_OF_SAMPLE_CLOCK), and one more than ``clock_reset_s`` behind
  as ``clock_jumped_back``; no rejected stamp becomes the new "last" stamp.  Only when
  TIMELINE_CONFIRM_MESSAGES (3) consecutive consistent messages (each 0..``max_gap_samples``
  after the one before, no accepted message between) agree is the break adopted: a **restart**
  when it goes back by more than ``clock_reset_s`` (a new timeline, as a fresh node), else a
  **resync** (the observer re-anchors at the measured state, keeping its estimates: O(1), no
  stepping over the gap); the same confirmation brings a node back from a timeline that a
  publisher pushed it onto;
* the controller keys ``disturbance_estimates`` by the measurement clock: estimates of sample k
  are kept until measurement k arrives if k is at most ESTIMATES_AHEAD_SAMPLES (1000) ahead of
  it (else ``ahead_of_sample_clock``); estimates never reset a node's clock.
"""

from __future__ import annotations

from rclpy.duration import Duration
from rclpy.qos import DurabilityPolicy
from rclpy.qos import HistoryPolicy
from rclpy.qos import LivelinessPolicy
from rclpy.qos import QoSProfile
from rclpy.qos import ReliabilityPolicy


# The sample-clock rules above.
AHEAD_OF_SAMPLE_CLOCK = 'ahead_of_sample_clock'
TIMELINE_CONFIRM_MESSAGES = 3
ESTIMATES_AHEAD_SAMPLES = 1000

TOPIC_MEASUREMENT = 'joint_states'
TOPIC_ESTIMATES = 'disturbance_estimates'
TOPIC_COMMAND = 'u_q_command'
TOPIC_DECIDED = 'lockstep/decided'


# Reliable everywhere: a lost measurement or command is a lost sample or a lost actuation.
QOS_MEASUREMENT = QoSProfile(
    history=HistoryPolicy.KEEP_LAST,
    depth=1000,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.VOLATILE,
)
QOS_ESTIMATES = QOS_MEASUREMENT
QOS_DECIDED = QOS_MEASUREMENT


# u_q_command also carries DDS liveliness, so that a plant or bridge can tell a dead or hung
# controller from event-triggered silence (which is normal and may last seconds).  MANUAL_BY_TOPIC
# with a 0.25 s lease: the publisher asserts it from a wall-clock timer of its own executor
# (create_command_publisher), so a controller whose callbacks are stuck loses liveliness too, which
# AUTOMATIC (asserted by the DDS layer) would not show.  A subscriber requests its own lease (the
# plant: command_lease_s), compatible only if it is >= the offered one.  Volatile on purpose:
# a late-joining plant gets no replay of old commands (its drive stays disabled until the next
# trigger).
COMMAND_LEASE_OFFERED_S = 0.25
QOS_COMMAND = QoSProfile(
    history=HistoryPolicy.KEEP_LAST,
    depth=1000,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.VOLATILE,
    liveliness=LivelinessPolicy.MANUAL_BY_TOPIC,
    liveliness_lease_duration=Duration(seconds=COMMAND_LEASE_OFFERED_S),
)


def create_command_publisher(node, live=None):
    """
    Create the u_q_command publisher with its liveliness asserted every lease/3 of wall time.

    Every publisher of u_q_command must be made here (or assert liveliness the same way): with
    MANUAL_BY_TOPIC, a silent publisher that does not assert looks dead after 0.25 s.  ``live``:
    a callable; while it returns False nothing is asserted (a deactivated controller).
    """
    from rclpy.clock import Clock
    from rclpy.clock import ClockType
    from std_msgs.msg import Float64MultiArray

    from rclpy.exceptions import InvalidHandle

    pub = node.create_publisher(Float64MultiArray, TOPIC_COMMAND, QOS_COMMAND)

    def assert_now():
        if live is None or live():
            try:
                pub.assert_liveliness()
            except InvalidHandle:  # the node is being destroyed: its timer ran once more
                pass

    assert_now()
    node.create_timer(
        COMMAND_LEASE_OFFERED_S / 3.0, assert_now, clock=Clock(clock_type=ClockType.STEADY_TIME)
    )
    return pub


def qos_command_subscription(lease_s: float) -> QoSProfile:
    """
    Return the plant's side of QOS_COMMAND: a liveliness lease of ``lease_s``.

    The lease is >= COMMAND_LEASE_OFFERED_S.  It requests the weakest kind, AUTOMATIC, so that
    publishers offering AUTOMATIC, MANUAL_BY_PARTICIPANT or MANUAL_BY_TOPIC (with a lease <=
    ``lease_s``) are all compatible.
    """
    return QoSProfile(
        history=QOS_COMMAND.history,
        depth=QOS_COMMAND.depth,
        reliability=QOS_COMMAND.reliability,
        durability=QOS_COMMAND.durability,
        liveliness=LivelinessPolicy.AUTOMATIC,
        liveliness_lease_duration=Duration(nanoseconds=int(round(lease_s * 1e9))),
    )


def command_publisher_in_this_process(node) -> bool:
    """
    Return whether some u_q_command publisher is in ``node``'s DDS participant.

    That is, one with the same GUID prefix (the first 12 bytes of the endpoint gid).  False when
    that cannot be told.

    Fast DDS asserts liveliness to a reader in the *same* participant only when a message is
    written, so a silent controller in the same process as the plant or bridge looks dead after one
    lease; it cannot die without them, so its silence is not a fault.
    """
    # the node's own participant, found through its joint_states publisher (plant and bridge
    # have one)
    prefixes = {
        bytes(e.endpoint_gid)[:12]
        for e in node.get_publishers_info_by_topic(TOPIC_MEASUREMENT)
        if e.node_name == node.get_name() and e.node_namespace == node.get_namespace()
    }
    if not prefixes:
        return False
    return any(
        bytes(e.endpoint_gid)[:12] in prefixes
        for e in node.get_publishers_info_by_topic(TOPIC_COMMAND)
    )


class CommandLiveliness:
    """
    The liveliness of the u_q_command publishers as a plant or bridge sees it.

    Pass the instance as the subscription's ``liveliness`` event callback.  ``on_lost()`` runs once
    each time the last live publisher goes (lease expired, process gone), except for a publisher in
    this process (see :func:`command_publisher_in_this_process`).  ``alive`` and ``lost`` (a count)
    are the state; ``back_text`` ends the log line when a publisher is alive again.
    """

    def __init__(self, node, on_lost, back_text: str):
        self.node, self.on_lost, self.back_text = node, on_lost, back_text
        self.alive = False
        self.lost = 0
        self._in_process_noted = False

    def __call__(self, info) -> None:
        log = self.node.get_logger()
        if info.alive_count > 0:
            if not self.alive and self.lost:
                log.info(f'{TOPIC_COMMAND} publisher alive again; {self.back_text}')
            self.alive = True
            return
        if not self.alive:
            return
        if command_publisher_in_this_process(self.node):
            if not self._in_process_noted:
                self._in_process_noted = True
                log.info(
                    f'the {TOPIC_COMMAND} publisher runs in this process: its silence is not '
                    f'a lost controller (DDS does not assert its liveliness in-process)'
                )
            return
        self.alive = False
        self.lost += 1
        self.on_lost()


def stamp_problem(stamp) -> str:
    """Return what is wrong with a builtin_interfaces/Time for the contract ('' if nothing)."""
    return stamp_values_problem(stamp.sec, stamp.nanosec)


def stamp_values_problem(sec: int, nanosec: int) -> str:
    """Return what is wrong with a stamp given as (sec, nanosec) ('' if nothing)."""
    if not 0 <= nanosec < 1_000_000_000:
        return f'stamp nanosec {nanosec} not in [0, 1e9)'
    if sec < 0:
        return f'stamp sec {sec} < 0 (samples start at t = 0)'
    return ''


def stamp_to_ns(stamp) -> int:
    """Return a builtin_interfaces/Time as integer nanoseconds."""
    return stamp.sec * 1_000_000_000 + stamp.nanosec


def ns_to_stamp(ns: int, stamp) -> None:
    """Write integer nanoseconds into a builtin_interfaces/Time in place."""
    stamp.sec, stamp.nanosec = divmod(int(ns), 1_000_000_000)


def sample_ns(k: int, fs: float) -> int:
    """Return the stamp of sample k in integer nanoseconds."""
    return int(round(k * 1e9 / fs))


def sample_index(ns: int, fs: float) -> int:
    """Inverse of :func:`sample_ns`."""
    return int(round(ns * fs / 1e9))
