# SPDX-FileCopyrightText: 2026 nt_event_control maintainers
# SPDX-License-Identifier: Apache-2.0

"""
One writer per loop input: which writer a subscription follows, and what it does with others.

The topic contract (``doc/one_writer.md``) gives each loop input exactly one writer:
``u_q_command`` at the plant and the bridge, ``joint_states`` at the observer and the controller,
``disturbance_estimates`` at the controller.  The input follows **one** writer: the one named by
its parameter (a node name such as ``/controller``; ``''``: the first one matched), for as long
as that writer is in the graph; then the next one alone (a restarted plant or observer), unless
the parameter names another node.  On ``u_q_command`` (``remember``), a writer that was ever seen
beside the live followed one is an intruder and is never followed later, so a rogue writer
cannot take over when the controller dies; and, with its liveliness, a newcomer that matches
after the followed writer was seen dead is its successor (a restarted controller while the
killed one stays in the graph for its participant's lease) and is followed at once, as long as
at most one writer is alive.

What rclpy 7.1 (Jazzy) tells a subscriber, measured with ``bench/writer_identity.py``: the
message info of a message (a two-argument callback) holds ``source_timestamp``,
``received_timestamp``, ``publication_sequence_number`` and ``reception_sequence_number`` (None
with rmw_fastrtps_cpp) but **no publisher GID**; the sequence numbers count per writer from 1, so
two writers' numbers collide; and the EventsExecutor the nodes spin cannot call a two-argument
callback at all (SystemError).  Liveliness-changed and matched events carry counts only (no
instance handle).  The graph (``get_publishers_info_by_topic``) names each writer: node name,
namespace, endpoint GID and QoS.  So a message cannot be attributed to its writer, and the rule
is enforced by the number of writers matched (``Subscription.get_publisher_count``, ~2 us per
message) and the matched event (a writer came or went):

* exactly one writer matched and it is the followed one: its messages are used;
* two or more matched: **no** message can be told apart, the input is *contested*, a fault:
  nothing from it is used (``second_writer``);
* the only writer matched is not the followed one (another node than the parameter names, or a
  known intruder): ``other_writer``;
* no writer matched (a message taken after its writer left) or one the graph cannot name yet:
  ``unattributed``.

Each cause is counted; a fault (contested, or an other writer alone) is logged as an error once
when it begins and then as a throttled warning naming the other writers (node name and GID), and
raises an ERROR on /diagnostics (:func:`add_writer_verdict`).  The node passes ``on_fault`` to
act at once when a second writer *matches* (before it sent anything): the plant and the bridge
go to their safe state, the controller stops deciding.

``speed_reference`` may have several writers (:class:`AllowedWriters`): parameter
``reference_writers``, node names, empty (default) for any; while a writer not in the list is
matched no reference is used (``writer_not_allowed``).

Memory: the intruders remembered are at most ``MAX_REMEMBERED``; the counters are per cause.
"""

from __future__ import annotations

from collections import Counter
from typing import NamedTuple

from rcl_interfaces.msg import ParameterDescriptor
from rcl_interfaces.msg import ParameterType
from rclpy.event_handler import SubscriptionEventCallbacks
from rclpy.qos import qos_check_compatible
from rclpy.qos import QoSCompatibility

from .inputs import ThrottledLog
from .parameters import declare_node_parameter
from .parameters import StartupError


SECOND_WRITER = 'second_writer'
OTHER_WRITER = 'other_writer'
UNATTRIBUTED = 'unattributed'
NOT_ALLOWED = 'writer_not_allowed'
CAUSES = (SECOND_WRITER, OTHER_WRITER, UNATTRIBUTED)
MAX_REMEMBERED = 32  # intruders remembered (never followed later)
# the node name the graph gives a writer whose participant has not told its node names yet
# (rmw_fastrtps): such a writer cannot be told from the node a parameter names, not yet
UNKNOWN_NODE = '_NODE_NAME_UNKNOWN_'


class Writer(NamedTuple):
    """One publisher of a topic, as the graph names it."""

    node: str  # fully qualified node name
    gid: str  # endpoint GID, hex

    def text(self) -> str:
        return f'{self.node} (gid {self.gid})'

    @property
    def named(self) -> bool:
        """Return whether the graph knows this writer's node name yet."""
        return not self.node.endswith('/' + UNKNOWN_NODE)


def _fqn(namespace: str, name: str) -> str:
    return namespace.rstrip('/') + '/' + name


def check_node_name(parameter: str, value) -> str:
    """Check a node-name parameter ('' or a node name); return it fully qualified."""
    if not isinstance(value, str) or any(c.isspace() for c in value) or value.endswith('/'):
        raise StartupError(
            f"parameter '{parameter}': must be a node name such as /controller ('' for the "
            f'first writer matched), got {value!r}'
        )
    if value and not value.startswith('/'):
        value = '/' + value
    return value


# the node that writes each loop input in the shipped launch files, the example of each description
EXAMPLE_WRITER = {
    'command_writer': '/controller',
    'measurement_writer': '/plant or /bridge',
    'estimates_writer': '/observer',
}


def declare_writer_parameter(node, name: str, topic: str) -> str:
    """Declare the node-name parameter of the writer that input ``topic`` follows; return it."""
    example = EXAMPLE_WRITER.get(name, '/controller')
    value = declare_node_parameter(
        node,
        ParameterDescriptor(
            name=name,
            type=ParameterType.PARAMETER_STRING,
            description=f'the node whose {topic} writer this node follows (fully qualified, '
            f"e.g. {example}); '': the first writer matched (read at start)",
            read_only=True,
        ),
        '',
        'must be a node name',
    )
    return check_node_name(name, value)


def writers_of(node, topic: str, qos) -> list:
    """Return the publishers of ``topic`` whose QoS matches the reader's ``qos`` (graph order)."""
    out = []
    for e in node.get_publishers_info_by_topic(topic):
        if qos_check_compatible(e.qos_profile, qos)[0] == QoSCompatibility.ERROR:
            continue  # never matched: its messages cannot arrive
        out.append(Writer(_fqn(e.node_namespace, e.node_name), bytes(e.endpoint_gid).hex()))
    return out


class OneWriter:
    """
    The one-writer rule of one subscription (module docstring).

    Create it, pass :meth:`matched` as the subscription's ``matched`` event callback, then
    :meth:`bind` the subscription; call :meth:`admit` for each message before using it.
    ``on_fault(text)`` runs when a fault begins, ``on_clear()`` when it ends.
    """

    def __init__(
        self,
        node,
        topic: str,
        qos,
        follow: str = '',
        on_fault=None,
        on_clear=None,
        remember: bool = False,
    ):
        self.node, self.topic, self.qos, self.follow = node, topic, qos, follow
        self.remember = remember
        self.on_fault, self.on_clear = on_fault, on_clear
        self.sub = None
        self.followed = None  # the Writer followed
        self.others: dict = {}  # gid -> Writer: intruders seen, never followed (bounded)
        self.counts: Counter = Counter()  # messages not used, by cause
        self.faults = 0  # faults begun (contested, or an other writer alone)
        self.fault = ''  # what the fault is now ('' none)
        self.matched_count = 0
        self._n = -1  # matched writers at the last look at the graph
        self._stale = True  # look at the graph at the next message
        self._cause = UNATTRIBUTED  # why messages are not used now ('' they are)
        # liveliness (u_q_command only; None: the topic has none): the alive count, whether the
        # followed writer was seen dead, and the writers known dead (bounded)
        self.alive_count = None
        self._followed_dead = False
        self._dead: dict = {}
        self._reported = 0  # messages not used, at the last report
        self.log = ThrottledLog(node.get_logger(), 1.0)

    def bind(self, sub) -> OneWriter:
        self.sub = sub
        self.refresh()
        return self

    def subscribe(self, msg_type, callback, admit: bool = False, **events):
        """
        Create the node's raw subscription of this input, bound here; return it.

        Its matched event comes here; ``events`` are its other event callbacks (``liveliness``,
        ``incompatible_qos``, ``message_lost``).  ``admit``: ``callback`` gets only the messages
        :meth:`admit` lets through (the followed writer's, nothing while the input is contested).
        """
        def admitted(raw: bytes) -> None:
            if self.admit():
                callback(raw)

        sub = self.node.create_subscription(
            msg_type,
            self.topic,
            admitted if admit else callback,
            self.qos,
            event_callbacks=SubscriptionEventCallbacks(matched=self.matched, **events),
            raw=True,
        )
        self.bind(sub)
        return sub

    # ---- events -----------------------------------------------------------------------
    def matched(self, info) -> None:
        """Look at the graph now (the matched event: a writer came or went)."""
        self._stale = True
        if self.sub is not None:
            self.refresh()

    def liveliness(self, info) -> None:
        """Take a liveliness-changed event of the subscription (u_q_command); look again."""
        before, self.alive_count = self.alive_count, info.alive_count
        if info.alive_count == 0 and self.followed is not None:
            self._followed_dead = True
            self._dead[self.followed.gid] = self.followed
            while len(self._dead) > MAX_REMEMBERED:
                self._dead.pop(next(iter(self._dead)))
        elif before is not None and info.alive_count > before and self.matched_count <= 1:
            self._followed_dead = False  # the only writer came back
            if self.followed is not None:
                self._dead.pop(self.followed.gid, None)
        if self.sub is not None:
            self.refresh()

    def refresh(self) -> None:
        """Look at the graph: who is matched, who is followed, is the input contested."""
        n = self.sub.get_publisher_count()
        writers = writers_of(self.node, self.topic, self.qos)
        self._n = self.matched_count = n
        self._stale = len(writers) != n  # the graph's names lag the match: look again later
        present = {w.gid for w in writers}
        if self.followed is not None and self.followed.gid not in present and len(writers) >= n:
            self.node.get_logger().info(
                f'{self.topic}: the writer followed, {self.followed.text()}, left the graph'
            )
            self.followed = None
        fault, cause = '', ''
        if n == 0:
            cause = UNATTRIBUTED
        elif n == 1 and len(writers) == 1 and self.follow and not writers[0].named and (
            self.followed is None or writers[0].gid != self.followed.gid
        ):
            cause = UNATTRIBUTED  # not yet named: it may be the node the parameter names
            self._stale = True
        elif n == 1 and len(writers) == 1:
            w = writers[0]
            if self.followed is None and self._may_follow(w):
                self.followed = w
                self.node.get_logger().info(f'{self.topic}: following the writer {w.text()}')
            if self.followed is None or w.gid != self.followed.gid:
                cause = OTHER_WRITER
                fault = f'{w.text()} is the only writer and is not the one followed' + (
                    f' ({self.follow})' if self.follow else ''
                )
                self._remember(w)
        elif n == 1:
            cause = UNATTRIBUTED  # the graph cannot name it yet
        elif not self._succeeded(n, writers):
            cause = SECOND_WRITER
            others = [w for w in writers if self.followed is None or w.gid != self.followed.gid]
            if self.followed is not None:
                for w in others:
                    self._remember(w)
            names = ', '.join(w.text() for w in others) or 'not yet named by the graph'
            fault = f'{n} writers matched; other than the one followed: {names}'
        self._cause = cause
        self._set_fault(fault)

    def _succeeded(self, n: int, writers: list) -> bool:
        """
        Return whether several writers matched are one live writer and dead ones.

        Only with liveliness (u_q_command): the followed writer was seen dead (its lease expired,
        a killed controller stays in the graph for its participant's lease) and at most one
        writer is alive.  A newcomer that matched after that is its successor (a restarted
        controller) and is followed; a dead one that comes back makes the alive count 2.
        """
        if self.alive_count is None or self.alive_count > 1 or len(writers) != n:
            return False
        live = [w for w in writers if w.gid not in self._dead]
        if self.followed is not None and self._followed_dead:
            if len(live) != 1 or not self._may_follow(live[0]):
                return False
            if self._in_this_process(self.followed):
                return False  # its liveliness says nothing in-process (contract.py)
            self.followed, self._followed_dead = live[0], False
            self.node.get_logger().warning(
                f'{self.topic}: the writer followed is dead; following its successor '
                f'{live[0].text()}'
            )
            return True
        return len(live) == 1 and self.followed is not None and live[0].gid == self.followed.gid

    def _in_this_process(self, w: Writer) -> bool:
        """Return whether ``w`` is in this node's DDS participant (same GUID prefix)."""
        me = (self.node.get_name(), self.node.get_namespace())
        for name in self.node.get_topic_names_and_types():
            for e in self.node.get_publishers_info_by_topic(name[0]):
                if (e.node_name, e.node_namespace) == me:
                    return bytes(e.endpoint_gid).hex()[:24] == w.gid[:24]
        return False

    def _may_follow(self, w: Writer) -> bool:
        if w.gid in self.others:
            return False
        return not self.follow or w.node == self.follow

    def _remember(self, w: Writer) -> None:
        if not self.remember or (self.followed is not None and w.gid == self.followed.gid):
            return
        self.others.pop(w.gid, None)
        self.others[w.gid] = w
        while len(self.others) > MAX_REMEMBERED:
            self.others.pop(next(iter(self.others)))

    def _set_fault(self, fault: str) -> None:
        was = self.fault
        self.fault = fault
        if fault and not was:
            self.faults += 1
            self.node.get_logger().error(
                f'{self.topic}: one writer per input broken: {fault}; nothing from it is used'
            )
            if self.on_fault is not None:
                self.on_fault(fault)
        elif was and not fault:
            who = self.followed.text() if self.followed else 'none followed'
            self.node.get_logger().warning(
                f'{self.topic}: one writer again ({who}); its messages are used again'
            )
            if self.on_clear is not None:
                self.on_clear()

    # ---- per message ------------------------------------------------------------------
    def admit(self) -> bool:
        """Return whether the message just taken may be used (else it is counted by cause)."""
        if self.sub.get_publisher_count() != self._n or self._stale:
            self.refresh()
        cause = self._cause
        if not cause:
            return True
        self.counts[cause] += 1
        self.log(
            'warning',
            cause,
            f'{self.topic}: message not used ({cause}, {self.counts[cause]} so far): '
            + (self.fault or 'its writer cannot be told (none matched, or not named yet)'),
        )
        return False

    # ---- reports ----------------------------------------------------------------------
    @property
    def rejected(self) -> int:
        return sum(self.counts.values())

    def take_new(self) -> int:
        """Return the messages not used since the last call (for a period's report)."""
        total = self.rejected
        new, self._reported = total - self._reported, total
        return new

    def counters(self, prefix: str) -> dict:
        out = {f'{prefix}_{c}': self.counts[c] for c in CAUSES}
        out[f'{prefix}_writer_faults'] = self.faults
        return out

    def values(self, label: str) -> list:
        """Return /diagnostics key-values: the writer followed, the others, the counts."""
        out = [
            (f'{label} writer followed', self.followed.text() if self.followed else 'none'),
            (f'{label} writers matched', self.matched_count),
            (f'{label} writer faults', self.faults),
        ]
        if self.others:
            names = ', '.join(w.text() for w in self.others.values())
            out.append((f'{label} other writers', names))
        out += [(f'{label} not used {c}', self.counts[c]) for c in CAUSES if self.counts[c]]
        return out


def add_writer_verdict(v, rule: OneWriter, level) -> None:
    """Add the rule's ERROR to a :class:`.health.Verdict` (``level``: Level.ERROR)."""
    new = rule.take_new()
    if rule.fault:
        v.add(level, f'{rule.topic}: {rule.fault}: nothing from it used')
    elif new:
        v.add(level, f'{rule.topic}: {new} message(s) from another writer not used')


def declare_allowed_writers(node, name: str, topic: str) -> list:
    """Declare the string-array parameter of the writers allowed on ``topic`` ([] any)."""
    value = declare_node_parameter(
        node,
        ParameterDescriptor(
            name=name,
            type=ParameterType.PARAMETER_STRING_ARRAY,
            description=f'node names allowed to write {topic} (e.g. [/operator]); empty: any '
            f'(read at start)',
            read_only=True,
        ),
        [''],
        'must be a list of node names',
    )
    names = [check_node_name(name, n) for n in value if n != '']
    return names


class AllowedWriters:
    """
    The writers allowed on a topic with several writers (``speed_reference``).

    ``allowed`` empty: any writer.  Otherwise, while a writer not in it is matched, no message can
    be attributed and none is used: :meth:`problem` says why (the caller counts it as
    ``writer_not_allowed``).
    """

    def __init__(self, node, topic: str, qos, allowed):
        self.node, self.topic, self.qos = node, topic, qos
        self.allowed = set(allowed)
        self.sub = None
        self._n = -1
        self._stale = True
        self._strangers: list = []

    def bind(self, sub) -> AllowedWriters:
        self.sub = sub
        return self

    def matched(self, info) -> None:
        self._stale = True

    def problem(self) -> str:
        """Return why the message just taken may not be used ('' it may)."""
        if not self.allowed:
            return ''
        n = self.sub.get_publisher_count()
        if n != self._n or self._stale:
            writers = writers_of(self.node, self.topic, self.qos)
            unnamed = any(not w.named for w in writers)  # not yet named: look again
            self._n, self._stale = n, len(writers) != n or unnamed
            self._strangers = [w for w in writers if w.named and w.node not in self.allowed]
        if not self._strangers and not self._stale:
            return ''
        names = ', '.join(w.text() for w in self._strangers) or 'not yet named by the graph'
        allowed = ', '.join(sorted(self.allowed))
        return (
            f'writers not in reference_writers ({allowed}) are matched: {names}'
        )
