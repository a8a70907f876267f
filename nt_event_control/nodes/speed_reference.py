# SPDX-FileCopyrightText: 2026 nt_event_control maintainers
# SPDX-License-Identifier: Apache-2.0

"""
The controller's run-time speed reference: topic ``speed_reference``.

doc/ros_interface.md, "Run-time speed reference", specifies it.

``sensor_msgs/JointState``: ``velocity[0]`` is the new speed reference omega_ref [rad/s]
(REP-103), ``name`` is empty or ``[joint_name]``, ``header.stamp`` the sample from which it
applies: the first decided sample whose stamp is >= it; a zero stamp means the next decided
sample (what a plain ``ros2 topic pub`` sends).  The mathematics (ordering, validation, the
optional rate limit) is :class:`nt_event_control.core.runtime_reference.RuntimeReference`; this
module declares its two parameters, subscribes and parses.  Rejections are counted by cause for
the node's life (``reference_rejected_*`` in ``counters()``, the exit summary and
``/diagnostics``) and warned at most once a second per cause.
"""

from __future__ import annotations

import math

from rcl_interfaces.msg import ParameterDescriptor
from rcl_interfaces.msg import ParameterType
from rclpy.event_handler import SubscriptionEventCallbacks
from rclpy.qos import DurabilityPolicy
from rclpy.qos import HistoryPolicy
from rclpy.qos import QoSProfile
from rclpy.qos import ReliabilityPolicy
from sensor_msgs.msg import JointState

from .contract import stamp_problem
from .contract import stamp_to_ns
from .inputs import BAD_LAYOUT
from .inputs import BAD_STAMP
from .inputs import ECHO_CHARS
from .inputs import Reject
from .inputs import RejectCounter
from .parameters import declare_node_parameter
from .parameters import StartupError
from .timeline import SampleGrid
from .writers import AllowedWriters
from .writers import NOT_ALLOWED
from ..core.errors import ParameterError
from ..core.reference import rad_s_to_rpm
from ..core.reference import rpm_to_rad_s
from ..core.runtime_reference import RuntimeReference


TOPIC_SPEED_REFERENCE = 'speed_reference'
# reliable (what ros2 topic pub offers by default), volatile: an old reference is not replayed
QOS_SPEED_REFERENCE = QoSProfile(
    history=HistoryPolicy.KEEP_LAST,
    depth=16,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.VOLATILE,
)
MAX_PENDING = 16  # references waiting for their sample
MAX_SPEED_PARAMETER = 'reference_max_speed_rpm'
RATE_PARAMETER = 'reference_rate_limit_rad_s2'


def declare_reference_parameters(node) -> tuple:
    """
    Declare the two node-only parameters; return their values (max speed [rpm], rate limit).

    Called before the core parameters (whose unknown-override warning would name them) and the
    set-parameters callback; :func:`check_reference_parameters` checks them once those are known.
    """
    max_rpm = declare_node_parameter(
        node,
        ParameterDescriptor(
            name=MAX_SPEED_PARAMETER,
            type=ParameterType.PARAMETER_DOUBLE,
            description='largest |speed reference| accepted on speed_reference; 0: '
            'rated_speed_rpm [rpm] (read at start)',
            read_only=True,
        ),
        0.0,
        'must be a number [rpm]',
    )
    rate = declare_node_parameter(
        node,
        ParameterDescriptor(
            name=RATE_PARAMETER,
            type=ParameterType.PARAMETER_DOUBLE,
            description='ramp a reference from speed_reference at most this fast; 0: off, '
            'a step [rad/s^2] (read at start)',
            read_only=True,
        ),
        0.0,
        'must be a number [rad/s^2] (0: off)',
    )
    return max_rpm, rate


def check_reference_parameters(values, rated_speed_rpm: float, speed_multiple: float) -> tuple:
    """Return (limit [rad/s], rate limit [rad/s^2]) from the declared values, checked."""
    max_rpm, rate = values
    ceiling = speed_multiple * rated_speed_rpm  # what the measurement check accepts [rpm]
    if not (math.isfinite(max_rpm) and 0.0 <= max_rpm <= ceiling):
        raise StartupError(
            f"parameter '{MAX_SPEED_PARAMETER}': must be within [0, {ceiling:g}] rpm "
            f'(input_speed_limit_multiple x rated_speed_rpm; 0: rated_speed_rpm), got {max_rpm}'
        )
    if not (math.isfinite(rate) and rate >= 0.0):
        raise StartupError(
            f"parameter '{RATE_PARAMETER}': must be a finite number >= 0 rad/s^2 (0: off), "
            f'got {rate}'
        )
    return rpm_to_rad_s(max_rpm or rated_speed_rpm), float(rate)


class SpeedReferenceInput:
    """Subscribes to ``speed_reference`` for a controller node and says what is in force."""

    def __init__(
        self, node, values, joint: str, fs: float, rated_speed_rpm: float, multiple, writers=()
    ):
        limit, rate = check_reference_parameters(values, rated_speed_rpm, multiple)
        try:
            self.ref = RuntimeReference(limit, rate, 1.0 / fs, MAX_PENDING)
        except ParameterError as err:
            raise StartupError(str(err)) from None
        self.joint = joint
        self.grid = SampleGrid(fs)
        self.rejects = RejectCounter(node.get_logger())
        self.received = 0
        self.limit_rpm = rad_s_to_rpm(limit)
        self.rate_limit = rate
        # the writers allowed (parameter reference_writers, nodes/writers.py; empty: any)
        self.writers = AllowedWriters(node, TOPIC_SPEED_REFERENCE, QOS_SPEED_REFERENCE, writers)
        self.sub = node.create_subscription(
            JointState,
            TOPIC_SPEED_REFERENCE,
            self._on_reference,
            QOS_SPEED_REFERENCE,
            event_callbacks=SubscriptionEventCallbacks(matched=self.writers.matched),
        )
        self.writers.bind(self.sub)
        self.topic = self.sub.topic_name

    def _on_reference(self, msg: JointState) -> None:
        self.received += 1
        try:
            problem = self.writers.problem()
            if problem:
                raise Reject(NOT_ALLOWED, problem)
            problem = stamp_problem(msg.header.stamp)
            if problem:
                raise Reject(BAD_STAMP, problem)
            if len(msg.name) > 1 or (len(msg.name) == 1 and msg.name[0] != self.joint):
                names = ', '.join(n[:ECHO_CHARS] for n in list(msg.name)[:3])
                raise Reject(BAD_LAYOUT, f'name must be empty or [{self.joint}], got [{names}]')
            if len(msg.velocity) < 1:
                raise Reject(BAD_LAYOUT, 'no velocity[0] (the speed reference in rad/s)')
            value = float(msg.velocity[0])
            cause = self.ref.offer(value, stamp_to_ns(msg.header.stamp))
            if cause is not None:
                raise Reject(cause, self._detail(cause, value))
        except Reject as err:
            self.rejects(err, self.topic)

    def _detail(self, cause: str, value: float) -> str:
        if cause == 'beyond_max_speed':
            return (
                f'|{value:.6g}| rad/s ({rad_s_to_rpm(value):.6g} rpm) beyond '
                f'{MAX_SPEED_PARAMETER} = {self.limit_rpm:.6g} rpm; the reference in force stays'
            )
        if cause == 'pending_full':
            return f'{MAX_PENDING} references already wait for their sample; this one is dropped'
        return f'non-finite speed reference {value}; the reference in force stays'

    def value(self, k: int, scheduled: float) -> float:
        """Return omega_ref [rad/s] for sample k; ``scheduled`` is the schedule's value."""
        return self.ref.value(k, self.grid.ns(k), scheduled)

    def reset(self) -> None:
        """Forget pending and applied references (a clock reset): the schedule is in force."""
        self.ref.reset()

    @property
    def source(self) -> str:
        return 'topic' if self.ref.active else 'schedule'

    def counters(self) -> dict:
        out = {
            'references_received_total': self.received,
            'references_accepted_total': self.ref.accepted,
            'references_applied_total': self.ref.applied,
            'references_pending': self.ref.pending,
        }
        out.update(self.rejects.as_dict('reference_rejected_'))
        return out

    def text(self) -> str:
        """Return the summary fragment (no commas inside the brackets, for log parsers)."""
        detail = ' '.join(f'{c}={n}' for c, n in sorted(self.rejects.counts.items())) or 'none'
        return (
            f'references_accepted={self.ref.accepted}, references_applied={self.ref.applied}, '
            f'references_rejected={self.rejects.total} [{detail}]'
        )
