# SPDX-FileCopyrightText: 2026 nt_event_control maintainers
# SPDX-License-Identifier: Apache-2.0

r"""
The recorder: a live loop's topics into a rosbag2 folder with MCAP (``ros2 bag record``'s job).

    recorder --ros-args -p path:=runs/motor1 [-p topics:="['speed_ref:std_msgs/msg/Float64']"]

Records the loop topics of the topic contract (``joint_states``, ``disturbance_estimates``,
``u_q_command``, ``lockstep/decided``, ``/clock``), the controller's state
(``controller/controller_state``), ``/diagnostics`` and the ``topics`` given,
with the serialized bytes each message arrived with (raw subscriptions, nothing decoded) and its
receive time.  Start it before or after the loop; stop it with Ctrl-C / SIGTERM and the bag is
complete.  The main job records the same way in its own process (``sim --record BAG``).

Receive time: the system clock at the callback (the node's clock under ``use_sim_time``), as
``ros2 bag record``.  Publish time: rclpy's EventsExecutor (Jazzy 7.1.6) cannot call a callback
that takes MessageInfo, so the publisher's source timestamp is not available; MCAP's publish_time
equals the receive time.
"""

from __future__ import annotations

import importlib
import time

from diagnostic_msgs.msg import DiagnosticArray
from rcl_interfaces.msg import IntegerRange
from rcl_interfaces.msg import ParameterDescriptor
from rcl_interfaces.msg import ParameterType
from rclpy.clock import Clock
from rclpy.clock import ClockType
from rclpy.event_handler import SubscriptionEventCallbacks
from rclpy.exceptions import ParameterUninitializedException
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import DurabilityPolicy
from rclpy.qos import HistoryPolicy
from rclpy.qos import QoSProfile
from rclpy.qos import ReliabilityPolicy
from rosgraph_msgs.msg import Clock as ClockMsg
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray
from std_msgs.msg import UInt64MultiArray

from .contract import QOS_COMMAND
from .contract import QOS_DECIDED
from .contract import QOS_ESTIMATES
from .contract import QOS_MEASUREMENT
from .contract import TOPIC_COMMAND
from .contract import TOPIC_DECIDED
from .contract import TOPIC_ESTIMATES
from .contract import TOPIC_MEASUREMENT
from .controller_state import QOS_STATE
from .diagnostics import declare_period
from .diagnostics import DiagnosticsPublisher
from .diagnostics import Level
from .diagnostics import QOS_DIAGNOSTICS
from .diagnostics import Rate
from .diagnostics import Report
from .diagnostics import TOPIC_DIAGNOSTICS
from .parameters import StartupError
from .parameters import unused_overrides
from .realtime import declare_realtime
from .runner import run_node
from ..recording import BagWriter
from ..recording import COMPRESSIONS
from ..recording import default_bag_path
from ..recording import RecordingError
from ..recording import type_hash


# /clock as the plant offers it: rclpy's default profile (reliable, volatile, keep-last 10)
QOS_CLOCK = QoSProfile(
    history=HistoryPolicy.KEEP_LAST,
    depth=10,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.VOLATILE,
)

# the controller's ~/controller_state, seen from another node of the namespace
TOPIC_CONTROLLER_STATE = 'controller/controller_state'

# (topic, message class, the QoS its publishers offer); more are added by the `topics` parameter
LOOP_TOPICS = (
    (TOPIC_MEASUREMENT, JointState, QOS_MEASUREMENT),
    (TOPIC_ESTIMATES, JointState, QOS_ESTIMATES),
    (TOPIC_COMMAND, Float64MultiArray, QOS_COMMAND),
    (TOPIC_DECIDED, UInt64MultiArray, QOS_DECIDED),
    ('/clock', ClockMsg, QOS_CLOCK),
    (TOPIC_CONTROLLER_STATE, JointState, QOS_STATE),
    (TOPIC_DIAGNOSTICS, DiagnosticArray, QOS_DIAGNOSTICS),
)

# Messages the middleware holds per topic until the recorder's callback takes them: 5 s of the
# 20 kHz loop, so a recorder that falls behind (a busy machine) catches up instead of losing the
# oldest.  Allocated only as it fills: 100,000 x 124 bytes = 12 MB of JointState payload.
DEFAULT_QUEUE_DEPTH = 100_000
DISCOVERY_PERIOD_S = 0.5  # how often topics given without a type are looked up in the graph


def message_class(msgtype: str):
    """Return the Python class of ``pkg/msg/Type``; raises ValueError with the reason."""
    parts = msgtype.split('/')
    if len(parts) != 3 or parts[1] != 'msg' or not all(parts):
        raise ValueError(f"'{msgtype}' is not a message type of the form pkg/msg/Type")
    try:
        return getattr(importlib.import_module(f'{parts[0]}.msg'), parts[2])
    except (ImportError, AttributeError):
        raise ValueError(f"message type '{msgtype}' is not installed") from None


def type_name(cls) -> str:
    """Return ``pkg/msg/Type`` for a message class."""
    module = cls.__module__.split('.')[0]
    return f'{module}/msg/{cls.__name__}'


def bag_qos(profile: QoSProfile):
    """Return an rclpy QoSProfile as rosbags' Qos (written into metadata.yaml for playback)."""
    from rosbags.interfaces import Qos
    from rosbags.interfaces import QosDurability
    from rosbags.interfaces import QosHistory
    from rosbags.interfaces import QosLiveliness
    from rosbags.interfaces import QosReliability
    from rosbags.interfaces import QosTime

    def t(duration):
        sec, nsec = divmod(duration.nanoseconds, 1_000_000_000)
        return QosTime(int(sec), int(nsec))

    return Qos(
        history=QosHistory[profile.history.name],
        depth=int(profile.depth),
        reliability=QosReliability[profile.reliability.name],
        durability=QosDurability[profile.durability.name],
        deadline=t(profile.deadline),
        lifespan=t(profile.lifespan),
        liveliness=QosLiveliness[profile.liveliness.name],
        liveliness_lease_duration=t(profile.liveliness_lease_duration),
        avoid_ros_namespace_conventions=bool(profile.avoid_ros_namespace_conventions),
    )


def parse_topics(entries) -> list:
    """Return [(topic, msgtype or None)] from ``topics`` entries ``name`` or ``name:pkg/msg/T``."""
    out = []
    for entry in entries:
        name, _, msgtype = str(entry).partition(':')
        name, msgtype = name.strip(), msgtype.strip()
        if not name:
            raise StartupError(f"parameter 'topics': empty topic name in {entry!r}")
        if msgtype:
            try:
                message_class(msgtype)
            except ValueError as err:
                raise StartupError(f"parameter 'topics': {entry!r}: {err}") from None
            if type_hash(msgtype) is None:
                raise StartupError(
                    f"parameter 'topics': {entry!r}: {msgtype} is not in the Jazzy typestore, so "
                    f'the bag could not carry its definition'
                )
        out.append((name, msgtype or None))
    return out


class RecorderNode(Node):
    """Record the loop topics (and ``topics``) of its namespace into one bag."""

    def __init__(self, path=None, warn_unused=False, **kwargs):
        overrides = list(kwargs.pop('parameter_overrides', []))
        if path is not None:
            overrides.append(Parameter('path', value=str(path)))
        super().__init__('recorder', parameter_overrides=overrides, **kwargs)
        p = self._declare()
        self.period_s = declare_period(self)
        self.realtime = declare_realtime(self)  # applied by the runner
        if warn_unused:
            for name in unused_overrides(self):
                self.get_logger().warning(
                    f"parameter '{name}' is not a parameter of node '{self.get_name()}': its "
                    f'value is ignored'
                )
        self.queue_depth = p['queue_depth']
        extra = parse_topics(p['topics'])
        try:
            self.bag = BagWriter(p['path'] or default_bag_path(), p['compression']).create()
        except RecordingError as err:
            raise StartupError(str(err)) from None
        try:
            self._start(extra)
        except BaseException:  # Ctrl-C during start-up, or a failure: leave a complete bag
            self.bag.close()
            raise

    def _start(self, extra) -> None:
        if self.get_parameter('use_sim_time').value:
            self._now_ns = lambda: self.get_clock().now().nanoseconds
        else:
            self._now_ns = time.time_ns
        self.failed = None  # the first write error; the bag is closed as it stands
        self.dropped = 0  # messages not written after a write error
        self.lost = {}  # per topic: messages DDS reports lost in transport (should stay 0)
        self._subs = {}
        for topic, cls, qos in LOOP_TOPICS:
            self._record(self.resolve_topic_name(topic), cls, qos, self._subscription_qos(qos))
        self._waiting = []  # extra topics given without a type, not yet seen in the graph
        for topic, msgtype in extra:
            resolved = self.resolve_topic_name(topic)
            if msgtype is None:
                self._waiting.append(resolved)
            else:
                self._record_discovered(resolved, msgtype)
        self._discovery = None
        if self._waiting:
            self._discovery = self.create_timer(
                DISCOVERY_PERIOD_S, self._discover, clock=Clock(clock_type=ClockType.STEADY_TIME)
            )
            self._discover()
        self._rate = Rate()
        self.diagnostics = DiagnosticsPublisher(self, 'recording', self._report, self.period_s)
        self.get_logger().info(
            f'recording {len(self._subs)} topics to {self.bag.path} ({self.bag.compression})'
            + (f"; waiting for the type of {', '.join(self._waiting)}" if self._waiting else '')
        )

    # ---- parameters ---------------------------------------------------------------------
    def _declare(self) -> dict:
        def descriptor(name, kind, text, **extra):
            return ParameterDescriptor(
                name=name,
                type=kind,
                description=text + ' (read at start)',
                read_only=True,
                **extra,
            )

        specs = (
            (
                'path',
                '',
                descriptor(
                    'path',
                    ParameterType.PARAMETER_STRING,
                    'folder of the new recording; must not exist (empty: rosbag2_<date>-<time>)',
                ),
            ),
            (
                'topics',
                Parameter.Type.STRING_ARRAY,
                descriptor(
                    'topics',
                    ParameterType.PARAMETER_STRING_ARRAY,
                    'topics to record besides the loop topics: name or name:pkg/msg/Type',
                ),
            ),
            (
                'queue_depth',
                DEFAULT_QUEUE_DEPTH,
                descriptor(
                    'queue_depth',
                    ParameterType.PARAMETER_INTEGER,
                    'messages the middleware holds per topic for the recorder [messages]',
                    integer_range=[IntegerRange(from_value=1, to_value=1_000_000, step=1)],
                ),
            ),
            (
                'compression',
                'zstd',
                descriptor(
                    'compression',
                    ParameterType.PARAMETER_STRING,
                    'MCAP chunk compression: ' + ' | '.join(COMPRESSIONS),
                ),
            ),
        )
        values = {}
        for name, default, desc in specs:
            try:
                self.declare_parameter(name, default, desc)
                try:
                    value = self.get_parameter(name).value
                except ParameterUninitializedException:
                    value = None  # an empty array
            except Exception as err:  # rclpy raises several types for a bad override
                text = str(err).splitlines()[0] if str(err) else type(err).__name__
                raise StartupError(f"parameter '{name}': {text}") from None
            values[name] = list(value or []) if name == 'topics' else value
        if values['compression'] not in COMPRESSIONS:
            raise StartupError(
                f"parameter 'compression': must be one of {', '.join(COMPRESSIONS)}, "
                f"got {values['compression']!r}"
            )
        return values

    # ---- subscriptions ------------------------------------------------------------------
    def _subscription_qos(self, offered: QoSProfile) -> QoSProfile:
        """Return the offered profile's reliability and durability, with the recorder's depth."""
        return QoSProfile(
            history=HistoryPolicy.KEEP_LAST,
            depth=self.queue_depth,
            reliability=offered.reliability,
            durability=offered.durability,
        )

    def _record(self, topic: str, cls, offered: QoSProfile, qos: QoSProfile) -> None:
        handle = self.bag.add_topic(topic, type_name(cls), [bag_qos(offered)])
        write, now_ns = self.bag.write, self._now_ns

        def on_message(data: bytes) -> None:
            if self.failed is not None:
                self.dropped += 1
                return
            try:
                write(handle, now_ns(), data)
            except Exception as err:  # disk full, ...: stop writing, say so, keep the bag
                self._on_write_failed(err)

        def on_lost(info) -> None:
            self.lost[topic] = self.lost.get(topic, 0) + info.total_count_change
            self.get_logger().error(
                f'{topic}: {info.total_count_change} message(s) lost in transport (not in the '
                f'bag)',
                throttle_duration_sec=1.0,
            )

        self.lost[topic] = 0
        self._subs[topic] = self.create_subscription(
            cls,
            topic,
            on_message,
            qos,
            raw=True,
            event_callbacks=SubscriptionEventCallbacks(message_lost=on_lost),
        )

    def _record_discovered(self, topic: str, msgtype: str) -> None:
        """Subscribe to an extra topic, matching what its publishers offer (if any are up)."""
        if topic in self._subs:
            return
        infos = self.get_publishers_info_by_topic(topic)
        offered = [i.qos_profile for i in infos]
        if any(i.topic_type != msgtype for i in infos):
            self.get_logger().error(
                f"topic '{topic}': publishers of another type than {msgtype}; not recorded"
            )
            return
        hashes = {str(i.topic_type_hash) for i in infos}
        if hashes and hashes != {type_hash(msgtype)}:
            self.get_logger().error(
                f"topic '{topic}': {msgtype} is defined differently here than in the "
                f'typestore the bag takes its definitions from; not recorded'
            )
            return
        reliable = all(q.reliability == ReliabilityPolicy.RELIABLE for q in offered)
        latched = bool(offered) and all(
            q.durability == DurabilityPolicy.TRANSIENT_LOCAL for q in offered
        )
        qos = QoSProfile(
            history=HistoryPolicy.KEEP_LAST,
            depth=self.queue_depth,
            reliability=ReliabilityPolicy.RELIABLE if reliable else ReliabilityPolicy.BEST_EFFORT,
            durability=DurabilityPolicy.TRANSIENT_LOCAL if latched else DurabilityPolicy.VOLATILE,
        )
        try:
            self._record(topic, message_class(msgtype), offered[0] if offered else qos, qos)
        except (ValueError, RecordingError) as err:
            self.get_logger().error(f"topic '{topic}': {err}; not recorded")

    def _discover(self) -> None:
        types = dict(self.get_topic_names_and_types())
        for topic in list(self._waiting):
            if types.get(topic):
                self._waiting.remove(topic)
                self._record_discovered(topic, types[topic][0])
        if not self._waiting and self._discovery is not None:
            self._discovery.cancel()

    # ---- state ----------------------------------------------------------------------------
    def _on_write_failed(self, err: Exception) -> None:
        self.failed = err
        self.dropped += 1
        self.get_logger().error(f'writing {self.bag.path} failed ({err}); recording stopped')
        self.diagnostics.force_update()

    def _report(self) -> Report:
        counts = self.bag.message_counts()
        total = sum(counts.values())
        rate = self._rate(total, time.monotonic())
        values = [
            ('path', str(self.bag.path)),
            ('messages', total),
            ('rate', rate, 'msg/s'),
            ('size on disk', self.bag.size_bytes() / 1e6, 'MB'),
            ('dropped after a write error', self.dropped),
        ]
        values += [(f'messages on {topic}', n) for topic, n in counts.items()]
        # matched from this side: a message sent before its writer is matched here is not seen
        values += [(f'publishers on {t}', s.get_publisher_count()) for t, s in self._subs.items()]
        values += [(f'lost in transport on {t}', n) for t, n in self.lost.items()]
        values += [(f'waiting for the type of {topic}', True) for topic in self._waiting]
        if self.failed is not None:
            return Report(Level.ERROR, f'writing failed: {self.failed}', values)
        if total == counts.get(TOPIC_DIAGNOSTICS, 0):  # its own status does not count
            return Report(Level.STALE, f'no message yet; recording to {self.bag.path}', values)
        return Report(Level.OK, f'recording to {self.bag.path}', values)

    def close(self) -> dict:
        """Stop recording and finish the bag (idempotent); return its summary."""
        for sub in self._subs.values():
            self.destroy_subscription(sub)
        self._subs = {}
        return self.bag.close()

    def on_exit(self) -> int:
        """Finish the bag and log one summary line (the runner calls this on Ctrl-C/SIGTERM)."""
        try:
            s = self.close()
        except RecordingError as err:
            self.get_logger().error(str(err))
            return 1
        per_topic = ', '.join(f'{t}={n}' for t, n in s['messages_per_topic'].items())
        lost = ', '.join(f'{t}={n}' for t, n in self.lost.items() if n)
        lost = f' ({lost})' if lost else ''
        self.get_logger().info(
            f"recorder summary: path={s['path']} messages={s['messages']} "
            f"size_mb={s['size_mb']:.3f} ({per_topic}); dropped={self.dropped} "
            f'lost_in_transport={sum(self.lost.values())}{lost}'
        )
        return 1 if self.failed is not None else 0

    def destroy_node(self):
        """Finish the bag even when the runner never reached on_exit (a second signal)."""
        try:
            self.close()
        except RecordingError as err:
            self.get_logger().error(str(err))
        return super().destroy_node()


def main(args=None):
    """Entry point of the ``recorder`` executable."""
    return run_node(lambda: RecorderNode(warn_unused=True), args)


if __name__ == '__main__':
    raise SystemExit(main())
