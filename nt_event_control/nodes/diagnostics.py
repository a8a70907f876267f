# SPDX-FileCopyrightText: 2026 nt_event_control maintainers
# SPDX-License-Identifier: Apache-2.0

"""
The ``/diagnostics`` publisher every node uses (diagnostic_updater's conventions, no updater).

``diagnostic_updater`` has no wheel here, so this is the small part of it the nodes need: one
``diagnostic_msgs/DiagnosticArray`` with one ``DiagnosticStatus`` per node, published on the
absolute topic ``/diagnostics`` every ``diagnostics_period_s`` (1 s) of **steady (wall) time**, so
that a loop whose simulated clock has stopped still reports.  As in diagnostic_updater:

* ``name`` is ``"<node>: <what>"``, where ``<node>`` is the node's fully qualified name without
  the leading slash (``plant``, or ``robot1/plant`` in a namespace), so it stays stable and
  unique per node;
* ``hardware_id`` is the device (the bridge's serial port), or ``none`` for software;
* ``level`` is OK / WARN / ERROR / STALE (STALE: no data yet), ``message`` the reason;
* ``values`` are strings.  A unit goes into the key (``trigger rate [Hz]``) and the value stays a
  plain number, so PlotJuggler and Foxglove can plot it.

The node supplies a *provider*: a callable returning a :class:`Report` (level, message and an
ordered list of ``(key, value)`` or ``(key, value, unit)``).  This module formats it, publishes it
on its timer and on :meth:`DiagnosticsPublisher.force_update` (a fault that should show at once),
rate-limited to one publication per ``MIN_INTERVAL_S``.  It keeps nothing per sample.
"""

from __future__ import annotations

import enum
import math
import numbers
from typing import Callable
from typing import NamedTuple
from typing import Sequence

from diagnostic_msgs.msg import DiagnosticArray
from diagnostic_msgs.msg import DiagnosticStatus
from diagnostic_msgs.msg import KeyValue
from rcl_interfaces.msg import FloatingPointRange
from rcl_interfaces.msg import ParameterDescriptor
from rcl_interfaces.msg import ParameterType
from rclpy.clock import Clock
from rclpy.clock import ClockType
from rclpy.qos import DurabilityPolicy
from rclpy.qos import HistoryPolicy
from rclpy.qos import QoSProfile
from rclpy.qos import ReliabilityPolicy

from .parameters import declare_node_parameter
from .parameters import StartupError


TOPIC_DIAGNOSTICS = '/diagnostics'
# diagnostic_updater publishes reliable, volatile, keep-last; 10 rather than its 1 so that a
# periodic and a forced status in quick succession both reach a slow subscriber.
QOS_DIAGNOSTICS = QoSProfile(
    history=HistoryPolicy.KEEP_LAST,
    depth=10,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.VOLATILE,
)

PERIOD_PARAMETER = 'diagnostics_period_s'
DEFAULT_PERIOD_S = 1.0
# Below 0.1 s it is no longer a status but a second data stream; above 60 s a monitor would call
# the node dead long before (diagnostic_aggregator marks a status STALE after 5 s by default).
MIN_PERIOD_S = 0.1
MAX_PERIOD_S = 60.0
# force_update(): at most one publication per this interval; one more request inside it is sent
# when the interval has passed, further ones are merged into that one.
MIN_INTERVAL_S = 0.1


class Level(enum.IntEnum):
    """DiagnosticStatus levels (diagnostic_msgs: OK=0, WARN=1, ERROR=2, STALE=3)."""

    OK = 0
    WARN = 1
    ERROR = 2
    STALE = 3


class Report(NamedTuple):
    """What a node reports: a level, the reason, and ordered key/values."""

    level: Level
    message: str
    values: Sequence[tuple] = ()


def format_value(value) -> str:
    """
    Return a key/value's value as diagnostic_updater would write it: a plain string.

    Numbers stay parseable (6 significant digits for floats), booleans are ``true``/``false``,
    ``None`` is ``n/a``.
    """
    if value is None:
        return 'n/a'
    if isinstance(value, bool):
        return 'true' if value else 'false'
    if isinstance(value, numbers.Integral):
        return str(int(value))
    if isinstance(value, numbers.Real):
        v = float(value)
        return f'{v:.6g}' if math.isfinite(v) else str(v)
    return str(value)


def key_values(values: Sequence[tuple]) -> list:
    """Return KeyValue messages for ``(key, value)`` / ``(key, value, unit)`` entries, in order."""
    out = []
    for entry in values:
        if len(entry) == 3:
            key, value, unit = entry
            key = f'{key} [{unit}]' if unit else str(key)
        else:
            key, value = entry
        out.append(KeyValue(key=str(key), value=format_value(value)))
    return out


def check_period(value) -> float:
    """Return ``value`` as a period in seconds; raises StartupError naming the parameter."""
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        raise StartupError(f"parameter '{PERIOD_PARAMETER}': must be a number, got {value!r}")
    v = float(value)
    if not (math.isfinite(v) and MIN_PERIOD_S <= v <= MAX_PERIOD_S):
        raise StartupError(
            f"parameter '{PERIOD_PARAMETER}': must be within [{MIN_PERIOD_S:g}, "
            f'{MAX_PERIOD_S:g}] s, got {value!r}'
        )
    return v


def declare_period(node) -> float:
    """Declare ``diagnostics_period_s`` (read at start) on ``node`` and return it, checked."""
    descriptor = ParameterDescriptor(
        name=PERIOD_PARAMETER,
        type=ParameterType.PARAMETER_DOUBLE,
        description="period of this node's /diagnostics status, steady (wall) time [s] "
        '(read at start)',
        read_only=True,
        floating_point_range=[
            FloatingPointRange(from_value=MIN_PERIOD_S, to_value=MAX_PERIOD_S, step=0.0)
        ],
    )
    rule = f'must be a number within [{MIN_PERIOD_S:g}, {MAX_PERIOD_S:g}] s'
    return check_period(declare_node_parameter(node, descriptor, DEFAULT_PERIOD_S, rule))


def status_name(node, what: str) -> str:
    """Return diagnostic_updater's status name ``"<node>: <what>"`` (namespace kept)."""
    return f"{node.get_fully_qualified_name().lstrip('/')}: {what}"


class DiagnosticsPublisher:
    """
    One node's status on ``/diagnostics``: periodic on a steady timer, or forced, rate-limited.

    ``provider()`` returns a :class:`Report`; it runs in the node's executor, so it may read the
    node's counters without locks.  An exception in it is reported as ERROR (and logged once),
    never raised into the executor.  ``hardware_id`` may be changed later (the port, once known).
    """

    def __init__(
        self,
        node,
        what: str,
        provider: Callable[[], Report],
        period_s: float = DEFAULT_PERIOD_S,
        hardware_id: str = 'none',
    ):
        self.node = node
        self.name = status_name(node, what)
        self.hardware_id = hardware_id
        self.period_s = check_period(period_s)
        self.provider = provider
        self.published = 0  # publications so far (a counter, nothing per publication is kept)
        self.last_level = None
        self._provider_failed_logged = False
        self._steady = Clock(clock_type=ClockType.STEADY_TIME)
        self._last_ns = None
        self._pub = node.create_publisher(DiagnosticArray, TOPIC_DIAGNOSTICS, QOS_DIAGNOSTICS)
        self._timer = node.create_timer(self.period_s, self.publish, clock=self._steady)
        self._deferred = node.create_timer(
            MIN_INTERVAL_S, self._on_deferred, clock=self._steady, autostart=False
        )

    def force_update(self) -> None:
        """Publish now, or as soon as MIN_INTERVAL_S has passed since the last publication."""
        if self._last_ns is not None:
            since_s = (self._steady.now().nanoseconds - self._last_ns) * 1e-9
            if since_s < MIN_INTERVAL_S:
                if self._deferred.is_canceled():
                    self._deferred.reset()
                return
        self.publish()

    def publish(self) -> DiagnosticStatus:
        """Ask the provider, publish one DiagnosticArray, return the status sent."""
        status = self._status()
        msg = DiagnosticArray()
        msg.header.stamp = self.node.get_clock().now().to_msg()
        msg.status = [status]
        self._pub.publish(msg)
        self._last_ns = self._steady.now().nanoseconds
        self.published += 1
        return status

    def destroy(self) -> None:
        """Remove the timers and the publisher from the node."""
        for timer in (self._timer, self._deferred):
            self.node.destroy_timer(timer)
        self.node.destroy_publisher(self._pub)

    def _on_deferred(self) -> None:
        self._deferred.cancel()
        self.publish()

    def _status(self) -> DiagnosticStatus:
        try:
            report = self.provider()
            level = Level(report.level)
            message, values = str(report.message), key_values(report.values)
        except Exception as err:  # a bug in a provider must not stop the node reporting
            if not self._provider_failed_logged:
                self._provider_failed_logged = True
                self.node.get_logger().error(
                    f'diagnostics provider of {self.name!r} failed: {err!r}'
                )
            level, message, values = Level.ERROR, f'diagnostics provider failed: {err!r}', []
        self.last_level = level
        return DiagnosticStatus(
            level=bytes([int(level)]),
            name=self.name,
            message=message,
            hardware_id=self.hardware_id,
            values=values,
        )


class Rate:
    """
    Events per second between two reports, from a running count.

    Call it with the running count and the time in seconds (any monotonic clock) at each report;
    it returns the rate since the previous call (None on the first call).  Holds two numbers.
    """

    def __init__(self):
        self._last = None

    def __call__(self, count: int, now_s: float):
        last, self._last = self._last, (count, now_s)
        if last is None or now_s <= last[1]:
            return None
        return (count - last[0]) / (now_s - last[1])
