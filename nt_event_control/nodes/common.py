# SPDX-FileCopyrightText: 2026 nt_event_control maintainers
# SPDX-License-Identifier: Apache-2.0

"""
What the three nodes share: the topic contract, QoS, parameters, stamps.

Topic contract (README, "Topic contract", is the normative text):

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
* ``lockstep/decided`` (std_msgs/UInt64MultiArray), controller -> plant;
  ``data = [k, triggers]`` after the controller decided on sample k; the plant
  uses it to advance in lockstep (only after receiving ``triggers`` commands)
  and, when paced, to measure how late the controller is.
* ``/clock`` (rosgraph_msgs/Clock) from the simulated plant.
"""

from __future__ import annotations

import math
import sys

from rcl_interfaces.msg import FloatingPointRange
from rcl_interfaces.msg import IntegerRange
from rcl_interfaces.msg import ParameterDescriptor
from rcl_interfaces.msg import ParameterType
from rcl_interfaces.msg import SetParametersResult
from rclpy.duration import Duration
from rclpy.exceptions import ParameterUninitializedException
from rclpy.parameter import Parameter
from rclpy.qos import DurabilityPolicy
from rclpy.qos import HistoryPolicy
from rclpy.qos import LivelinessPolicy
from rclpy.qos import QoSProfile
from rclpy.qos import ReliabilityPolicy

from ..core.errors import ParameterError
from ..core.params import BOOL
from ..core.params import BOOLS
from ..core.params import FLOAT
from ..core.params import FLOATS
from ..core.params import INT
from ..core.params import ParamSpec
from ..core.params import SHARED
from ..core.params import specs_for
from ..core.params import STR
from ..core.params import STRS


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
# u_q_command also carries DDS liveliness, so that a plant or bridge can tell a dead or hung
# controller from event-triggered silence (which is normal and may last seconds).  MANUAL_BY_TOPIC
# with a 0.25 s lease: the publisher asserts it from a wall-clock timer of its own executor
# (create_command_publisher), so a controller whose callbacks are stuck loses liveliness too, which
# AUTOMATIC (asserted by the DDS layer) would not show.  A subscriber requests its own lease (the
# plant: command_lease_s), compatible only if it is >= the offered one.  Volatile on purpose:
# a late-joining plant gets no replay of old commands (it applies 0 V until the next trigger).
COMMAND_LEASE_OFFERED_S = 0.25
QOS_COMMAND = QoSProfile(
    history=HistoryPolicy.KEEP_LAST,
    depth=1000,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.VOLATILE,
    liveliness=LivelinessPolicy.MANUAL_BY_TOPIC,
    liveliness_lease_duration=Duration(seconds=COMMAND_LEASE_OFFERED_S),
)


def create_command_publisher(node):
    """
    Create the u_q_command publisher with its liveliness asserted every lease/3 of wall time.

    Every publisher of u_q_command must be made here (or assert liveliness the same way): with
    MANUAL_BY_TOPIC, a silent publisher that does not assert looks dead after 0.25 s.
    """
    from rclpy.clock import Clock
    from rclpy.clock import ClockType
    from std_msgs.msg import Float64MultiArray

    pub = node.create_publisher(Float64MultiArray, TOPIC_COMMAND, QOS_COMMAND)
    pub.assert_liveliness()
    node.create_timer(
        COMMAND_LEASE_OFFERED_S / 3.0,
        pub.assert_liveliness,
        clock=Clock(clock_type=ClockType.STEADY_TIME),
    )
    return pub


QOS_DECIDED = QOS_MEASUREMENT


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


_ROS_TYPE = {
    FLOAT: ParameterType.PARAMETER_DOUBLE,
    INT: ParameterType.PARAMETER_INTEGER,
    STR: ParameterType.PARAMETER_STRING,
    BOOL: ParameterType.PARAMETER_BOOL,
    FLOATS: ParameterType.PARAMETER_DOUBLE_ARRAY,
    STRS: ParameterType.PARAMETER_STRING_ARRAY,
    BOOLS: ParameterType.PARAMETER_BOOL_ARRAY,
}
_PY_TYPE = {
    FLOAT: Parameter.Type.DOUBLE,
    INT: Parameter.Type.INTEGER,
    STR: Parameter.Type.STRING,
    BOOL: Parameter.Type.BOOL,
    FLOATS: Parameter.Type.DOUBLE_ARRAY,
    STRS: Parameter.Type.STRING_ARRAY,
    BOOLS: Parameter.Type.BOOL_ARRAY,
}


class StartupError(RuntimeError):
    """A node cannot start; the message is the one line to print."""


def stamp_to_ns(stamp) -> int:
    return stamp.sec * 1_000_000_000 + stamp.nanosec


def ns_to_stamp(ns: int, stamp) -> None:
    stamp.sec, stamp.nanosec = divmod(int(ns), 1_000_000_000)


def sample_ns(k: int, fs: float) -> int:
    """Return the stamp of sample k in integer nanoseconds."""
    return int(round(k * 1e9 / fs))


def sample_index(ns: int, fs: float) -> int:
    """Inverse of :func:`sample_ns`."""
    return int(round(ns * fs / 1e9))


def descriptor(spec: ParamSpec) -> ParameterDescriptor:
    text = spec.description + (f' [{spec.unit}]' if spec.unit else '')
    if not spec.live:
        text += ' (read at start)'
    d = ParameterDescriptor(
        name=spec.name,
        type=_ROS_TYPE[spec.kind],
        description=text,
        read_only=not spec.live,
        dynamic_typing=False,
    )
    if spec.kind == FLOAT and spec.name in _FLOAT_RANGES:
        lo, hi = _FLOAT_RANGES[spec.name]
        d.floating_point_range = [FloatingPointRange(from_value=lo, to_value=hi, step=0.0)]
    if spec.kind == INT and spec.name in _INT_RANGES:
        lo, hi = _INT_RANGES[spec.name]
        d.integer_range = [IntegerRange(from_value=lo, to_value=hi, step=1)]
    return d


# Ranges shown to users through `ros2 param describe`; the core still checks every rule.
_FLOAT_RANGES = {'m': (0.0, 1e3), 'm_bar': (0.0, 1e3), 'real_time_factor': (1e-6, 1e3)}
_INT_RANGES = {'clock_every_samples': (1, 1_000_000)}


def declare_core_parameters(node, section: str, extra: list[ParamSpec] = ()) -> dict:
    """
    Declare ``model``, then every spec of ``section`` and ``/**``, then ``extra``.

    ``model`` is declared first (the nodes drive the PMSM only).

    Returns the values as a plain dict.  Type errors (a string where a number is
    expected) surface here as StartupError naming the parameter.
    """
    try:
        node.declare_parameter(
            'model',
            'pmsm',
            ParameterDescriptor(
                name='model',
                type=ParameterType.PARAMETER_STRING,
                read_only=True,
                description='plant model; the ROS nodes support pmsm (read at start)',
            ),
        )
        model = node.get_parameter('model').value
    except Exception as err:  # rclpy raises several types for wrong override types
        raise StartupError(f"parameter 'model': {err}") from None
    if model != 'pmsm':
        raise StartupError(
            f"parameter 'model': the ROS nodes drive the PMSM only (other models run "
            f'offline), got {model!r}'
        )
    specs = [
        s
        for s in specs_for(model).values()
        if s.section in (SHARED, section) and s.name != 'model'
    ]
    values = {'model': model}
    for spec in list(specs) + list(extra):
        try:
            if spec.kind in (FLOATS, STRS, BOOLS) and not spec.default:
                node.declare_parameter(spec.name, _PY_TYPE[spec.kind], descriptor(spec))
            else:
                node.declare_parameter(spec.name, spec.default, descriptor(spec))
            try:
                value = node.get_parameter(spec.name).value
            except ParameterUninitializedException:
                value = None  # an empty array: the spec's default applies
        except Exception as err:
            raise StartupError(f"parameter '{spec.name}': {_type_message(err, spec)}") from None
        value = spec.default if value is None else _plain(value)
        try:
            values[spec.name] = spec.coerce(value)
        except ParameterError as err:
            raise StartupError(str(err)) from None
    _warn_unused_overrides(node)
    return values


def unused_overrides(node) -> list:
    """Names given a value (params file or -p) that the node never declared; rclpy ignores them."""
    overrides = getattr(node, '_parameter_overrides', {})  # rclpy keeps them here (Jazzy)
    return sorted(name for name in overrides if not node.has_parameter(name))


def _warn_unused_overrides(node) -> None:
    """
    Say once per name that a given value is ignored.

    That way nothing given is dropped without a word.
    """
    for name in unused_overrides(node):
        node.get_logger().warning(
            f"parameter '{name}' is not a parameter of node '{node.get_name()}': its "
            f"value is ignored (a typo, or meant for another node's section?)"
        )


def _type_message(err: Exception, spec: ParamSpec) -> str:
    text = str(err).splitlines()[0] if str(err) else type(err).__name__
    return f'must be of type {spec.kind} ({text})'


def set_parameters_result(ok: bool, reason: str = '') -> SetParametersResult:
    return SetParametersResult(successful=ok, reason=reason)


def parameter_values(params) -> dict:
    """{name: python value} of a list of rclpy Parameters (arrays as lists)."""
    return {p.name: _plain(p.value) for p in params}


def _plain(value):
    """Rclpy returns arrays as array.array or tuples; the core takes lists."""
    if hasattr(value, 'tolist'):
        return value.tolist()
    if isinstance(value, tuple):
        return list(value)
    return value


def run_node(factory, args=None) -> int:
    """Run the standard main: init, build (StartupError -> one line, exit 2), spin, shutdown."""
    import signal

    import rclpy
    from rclpy.executors import ExternalShutdownException
    from rclpy.signals import SignalHandlerOptions

    # Our own handlers, so that the node can log its summary before the context goes away.
    rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)

    state = {'spinning': False, 'stop': False}

    def _interrupt(signum, frame):
        # while spinning only a flag: raising here would land inside whatever callback runs (the
        # executor then logs it as a failed callback); the loop below checks it every 0.1 s at
        # most.
        # A second signal raises anyway (a callback that never returns).
        if not state['spinning'] or state['stop']:
            raise KeyboardInterrupt
        state['stop'] = True

    signal.signal(signal.SIGINT, _interrupt)
    signal.signal(signal.SIGTERM, _interrupt)
    node = None
    try:
        try:
            node = factory()
        except StartupError as err:
            print(f'error: {err}', file=sys.stderr, flush=True)
            return 2
        executor = make_executor()
        executor.add_node(node)
        state['spinning'] = True
        try:
            while rclpy.ok() and not getattr(node, 'finished', False) and not state['stop']:
                executor.spin_once(timeout_sec=0.1)
        except (KeyboardInterrupt, ExternalShutdownException):
            pass
        state['spinning'] = False
        on_exit = getattr(node, 'on_exit', None)
        return int(on_exit() or 0) if on_exit else 0
    finally:
        if node is not None:
            node.destroy_node()
        if rclpy.ok():
            rclpy.try_shutdown()


def make_executor(context=None):
    """Return an EventsExecutor where it works (Jazzy), else a SingleThreadedExecutor."""
    try:
        from rclpy.experimental import EventsExecutor

        return EventsExecutor(context=context)
    except Exception:  # pragma: no cover - older rclpy
        from rclpy.executors import SingleThreadedExecutor

        return SingleThreadedExecutor(context=context)


def finite(*values) -> bool:
    return all(math.isfinite(v) for v in values)
