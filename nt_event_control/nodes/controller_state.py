# SPDX-FileCopyrightText: 2026 nt_event_control maintainers
# SPDX-License-Identifier: Apache-2.0

"""
The controller's state topic ``~/controller_state``: what the loop is doing, every N samples.

One ``sensor_msgs/JointState`` every ``state_every_samples`` samples (on the samples whose index
k is a multiple of it, so the grid does not depend on when the controller started), stamped
with the sample instant t_k of the measurement it was decided on.  ``name`` holds the labels
and ``position`` the values, in this order (``velocity`` and ``effort`` are empty):

=========================  =====================================================================
label                      value
=========================  =====================================================================
``reference_rpm``          speed reference omega_ref at t_k [rpm]
``speed_rpm``              measured speed [rpm]
``error_rpm``              tracking error omega_ref - omega [rpm]
``candidate_w_v``          candidate w of eq. (11) after saturation [V] (NaN: not decided)
``held_u_v``               command held after this sample (the last one sent) [V] (NaN during
                           an input fault: no command of this controller is in force)
``fired``                  1 if this sample fired (sent u_q_command), else 0
``fired_in_window``        commands sent since the previous state message
``triggers``               trigger count of this timeline (= ``lockstep/decided`` data[1] and the
                           u_q_command messages since the last clock reset)
``saturated``              1 if this sample's candidate was clipped to the voltage limit
``saturated_in_window``    clipped samples since the previous state message
``stale_estimates``        1 while the disturbance estimates are stale (estimate_loss_policy)
``input_fault``            1 while an input fault (a second writer, a contested sample clock)
                           holds the safe output: no command, liveliness not asserted
``schedule_time_s``        time on the reference schedule [s] (contract: sample clock or run time)
``steady_state_x1_rad_s``  x1* of eq. (9) [rad/s]
``steady_state_x2_rad_s2`` x2* [rad/s^2]
``steady_state_u_v``       u* = x*_3 / b [V] (b the model's input gain)
=========================  =====================================================================

Why JointState: it is a standard message every ROS plotting tool reads, and its ``name``
array puts a label next to each value *inside* the message (PlotJuggler shows
``/controller/controller_state/speed_rpm/position``; Foxglove plots
``/controller/controller_state.position[:]{name=="speed_rpm"}`` or ``.position[1]``), with a
header stamp on the sample clock.  ``std_msgs/Float64MultiArray`` has labels only per dimension,
not per element, so a reader would need this table; ``diagnostic_msgs/KeyValue`` carries strings
that no plot reads.

It is never the actuation topic: the command still goes on ``u_q_command`` only, and the state
message is published after the command and ``lockstep/decided`` of its sample.  Per sample the
controller does one integer test (``k % every``); the message is assembled only on the samples
that publish it.  ``state_every_samples: 0`` turns the topic off (the publisher is not created).
Samples that are not decided (an input fault, stale estimates under ``hold_command``) publish it
too, with the candidate NaN and ``fired`` 0.
"""

from __future__ import annotations

import math
import numbers

from rcl_interfaces.msg import IntegerRange
from rcl_interfaces.msg import ParameterDescriptor
from rcl_interfaces.msg import ParameterType
from rclpy.qos import DurabilityPolicy
from rclpy.qos import HistoryPolicy
from rclpy.qos import QoSProfile
from rclpy.qos import ReliabilityPolicy
from sensor_msgs.msg import JointState

from .parameters import declare_node_parameter
from .parameters import StartupError
from .timeline import SampleGrid
from .wire import joint_state_layout
from ..core.reference import rad_s_to_rpm


TOPIC_STATE = '~/controller_state'
EVERY_PARAMETER = 'state_every_samples'
# 20 samples: 1 kHz at the paper's 20 kHz (100 Hz at the bridge's 2 kHz); measured cost in the
# lockstep loop below 5 % (doc/operating.md, "Controller state topic").
DEFAULT_EVERY = 20
MAX_EVERY = 1_000_000
# Reliable and keep-last: the loop never waits for a slow reader (old messages are overwritten),
# and both reliable and best-effort subscribers (plot tools, the recorder) are compatible.
QOS_STATE = QoSProfile(
    history=HistoryPolicy.KEEP_LAST,
    depth=100,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.VOLATILE,
)

LABELS = (
    'reference_rpm',
    'speed_rpm',
    'error_rpm',
    'candidate_w_v',
    'held_u_v',
    'fired',
    'fired_in_window',
    'triggers',
    'saturated',
    'saturated_in_window',
    'stale_estimates',
    'input_fault',
    'schedule_time_s',
)
STEADY_STATE_LABELS = ('steady_state_x1_rad_s', 'steady_state_x2_rad_s2', 'steady_state_u_v')


def check_every(value) -> int:
    """Return ``value`` as a decimation in samples; raises StartupError naming the parameter."""
    if isinstance(value, bool) or not isinstance(value, numbers.Integral):
        raise StartupError(f"parameter '{EVERY_PARAMETER}': must be an integer, got {value!r}")
    if not 0 <= int(value) <= MAX_EVERY:
        raise StartupError(
            f"parameter '{EVERY_PARAMETER}': must be within [0, {MAX_EVERY}] samples "
            f'(0 turns {TOPIC_STATE} off), got {value!r}'
        )
    return int(value)


def declare_every(node) -> int:
    """Declare ``state_every_samples`` (read at start) on ``node`` and return it, checked."""
    descriptor = ParameterDescriptor(
        name=EVERY_PARAMETER,
        type=ParameterType.PARAMETER_INTEGER,
        description=f'publish {TOPIC_STATE} on every sample k that is a multiple of this; '
        '0: off [samples] (read at start)',
        read_only=True,
        integer_range=[IntegerRange(from_value=0, to_value=MAX_EVERY, step=1)],
    )
    rule = f'must be an integer within [0, {MAX_EVERY}] samples'
    return check_every(declare_node_parameter(node, descriptor, DEFAULT_EVERY, rule))


def steady_state_labels(n_values: int) -> list:
    """Return the labels of the steady states x1*..xn*, u* (the PMSM's units when n = 2)."""
    if n_values == len(STEADY_STATE_LABELS):
        return list(STEADY_STATE_LABELS)
    return [f'steady_state_x{i + 1}' for i in range(n_values - 1)] + ['steady_state_u']


class ControllerState:
    """
    Assemble and publish the controller's state; holds a few numbers, nothing per sample.

    ``node`` is the controller node: this reads its ``ctrl`` (trigger and saturation counts,
    steady states), ``ref``, ``estimates_stale`` and ``fs``, and writes nothing there.
    """

    def __init__(self, node, every: int):
        self.node = node
        self.every = every
        n_xstar = node.ctrl.law.n + 1
        self.labels = list(LABELS) + steady_state_labels(n_xstar)
        # as bytes (nodes/wire.py): name = the labels, position = the values
        self._layout = joint_state_layout(self.labels, len(self.labels), 0, 0)
        self._pub = node.create_publisher(JointState, TOPIC_STATE, QOS_STATE)
        self._grid = SampleGrid(node.fs)
        self.published = 0
        self._last_triggers = None
        self._last_saturated = None

    def publish(self, k: int, t: float, speed: float, dec=None) -> None:
        """
        Publish the state after the decision ``dec`` on sample k (run time t [s]).

        ``dec`` None: the sample was not decided (an input fault, stale estimates held).
        """
        node = self.node
        ctrl = node.ctrl
        triggers = ctrl.trigger_count
        saturated = ctrl.saturation_count
        # a clock reset restarts both counts: the window then counts from 0
        last_t, last_s = self._last_triggers, self._last_saturated
        fired_window = triggers - last_t if last_t is not None and triggers >= last_t else triggers
        sat_window = (
            saturated - last_s if last_s is not None and saturated >= last_s else saturated
        )
        self._last_triggers, self._last_saturated = triggers, saturated
        w_ref = node.w_ref if node.w_ref is not None else node.ref.exo(t)[0]  # as decided
        xstar = ctrl.last_xstar
        fault = bool(node.fault)
        if dec is None:
            w, u, fired, sat = math.nan, (math.nan if fault else ctrl.trigger.u), 0.0, 0.0
        else:
            w, u, fired, sat = float(dec.w), float(dec.u), float(dec.fired), float(dec.saturated)
        values = [
            rad_s_to_rpm(w_ref),
            rad_s_to_rpm(speed),
            rad_s_to_rpm(w_ref - speed),
            w,
            u,
            fired,
            float(fired_window),
            float(triggers),
            sat,
            float(sat_window),
            float(node.estimates_stale),
            float(fault),
            float(t),
        ]
        if xstar is None:
            values += [math.nan] * (len(self.labels) - len(LABELS))
        else:  # x1*..xn*, and u* in volts (x*_{n+1} is b u*, b the model's input gain)
            values += [float(v) for v in xstar[:-1]] + [float(xstar[-1]) / ctrl.law.b]
        sec, nanosec = divmod(self._grid.ns(k), 1_000_000_000)
        self._pub.publish(self._layout.pack(sec, nanosec, *values))
        self.published += 1

    def destroy(self) -> None:
        self.node.destroy_publisher(self._pub)
