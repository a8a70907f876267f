# SPDX-FileCopyrightText: 2026 nt_event_control maintainers
# SPDX-License-Identifier: Apache-2.0

"""
A writer the graph cannot name yet is not taken for another node (nodes/writers.py).

rmw_fastrtps names a writer ``_NODE_NAMESPACE_UNKNOWN_/_NODE_NAME_UNKNOWN_`` until its
participant has told its node names.  With ``command_writer: /controller`` (or another node-name
parameter, or ``reference_writers``) such a writer may be the very node named: its messages are
not used yet (``unattributed``), it is neither a fault nor remembered as an intruder, and the
graph is looked at again at the next message, so the controller is followed once it is named.
The graph and the subscription are stand-ins here, so the order of what the graph tells is the
test's.
"""

from types import SimpleNamespace

from nt_event_control.nodes.contract import QOS_COMMAND
from nt_event_control.nodes.contract import TOPIC_COMMAND
from nt_event_control.nodes.writers import AllowedWriters
from nt_event_control.nodes.writers import OneWriter
from nt_event_control.nodes.writers import OTHER_WRITER
from nt_event_control.nodes.writers import UNATTRIBUTED


GID = bytes(range(16))


class _Logger:
    """Keep what is logged."""

    def __init__(self):
        self.lines = []

    def __getattr__(self, level):
        return lambda text, **kw: self.lines.append((level, text))


class _Graph:
    """A node whose graph names the one writer as ``self.name`` says (namespace, name)."""

    def __init__(self):
        self.name = ('_NODE_NAMESPACE_UNKNOWN_', '_NODE_NAME_UNKNOWN_')
        self.logger = _Logger()

    def get_logger(self):
        return self.logger

    def get_publishers_info_by_topic(self, topic):
        ns, name = self.name
        return [
            SimpleNamespace(
                node_namespace=ns, node_name=name, endpoint_gid=GID, qos_profile=QOS_COMMAND
            )
        ]


class _Sub:
    """A subscription with one writer matched."""

    def get_publisher_count(self):
        return 1


def test_the_named_controller_is_followed_once_the_graph_names_it():
    graph = _Graph()
    faults = []
    rule = OneWriter(
        graph, TOPIC_COMMAND, QOS_COMMAND, follow='/controller', on_fault=faults.append,
        remember=True,
    ).bind(_Sub())
    assert not rule.admit()  # not named yet: not used ...
    assert rule.counts[UNATTRIBUTED] == 1 and rule.counts[OTHER_WRITER] == 0
    assert rule.fault == '' and faults == [] and rule.others == {}  # ... and no intruder
    graph.name = ('/', 'controller')  # the graph learns the node name; no matched event
    assert rule.admit()
    assert rule.followed is not None and rule.followed.node == '/controller'
    assert rule.faults == 0


def test_a_named_other_node_is_still_a_fault():
    graph = _Graph()
    graph.name = ('/', 'rogue')
    faults = []
    rule = OneWriter(
        graph, TOPIC_COMMAND, QOS_COMMAND, follow='/controller', on_fault=faults.append,
        remember=True,
    ).bind(_Sub())
    assert not rule.admit()
    assert rule.counts[OTHER_WRITER] == 1 and len(faults) == 1 and rule.others


def test_an_allowed_reference_writer_is_accepted_once_the_graph_names_it():
    graph = _Graph()
    allowed = AllowedWriters(graph, 'speed_reference', QOS_COMMAND, ['/operator']).bind(_Sub())
    assert allowed.problem()  # not named yet: not attributed
    graph.name = ('/', 'operator')
    assert allowed.problem() == ''
