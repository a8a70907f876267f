# SPDX-FileCopyrightText: 2026 nt_event_control maintainers
# SPDX-License-Identifier: Apache-2.0

"""
The SROS2 policy (``security/nt_event_control.policy.xml``) against the schema and the graph.

DDS Security is not built into the Fast DDS of the PyPI wheels, so permissions cannot be
enforced here; what can be checked is checked:

* the policy is valid against sros2's policy schema (``test/sros2/policy.xsd``, a verbatim
  copy), and the schema does reject a broken policy;
* who may publish the loop's topics: only controller profiles publish ``u_q_command``, only
  plant and bridge ``joint_states``, only the observer ``disturbance_estimates``;
* for every enclave, the nodes it is for, created as the executables create them, publish,
  subscribe to and serve exactly what their profile allows: nothing they create is missing from
  the policy (it would be denied under Enforce) and nothing in the policy is unused, except the
  entries marked PROVISIONAL (topics that open issues add).
"""

import os

from conftest import CONFIG
from conftest import ROOT
from fault_helpers import Domain
from lxml import etree
from nt_event_control.nodes.sim_main import build_nodes
import pytest
import rclpy


POLICY = os.path.join(ROOT, 'security', 'nt_event_control.policy.xml')
SCHEMA = os.path.join(ROOT, 'test', 'sros2', 'policy.xsd')
XML_NAMESPACE_XSD_URL = 'http://www.w3.org/2001/03/xml.xsd'
# policy.xsd imports the W3C schema of the xml: namespace (for xml:base) from its URL; no
# network here, so its four attributes are declared locally (the same declarations as W3C's)
XML_NAMESPACE_XSD = b"""<?xml version="1.0"?>
<xs:schema targetNamespace="http://www.w3.org/XML/1998/namespace"
           xmlns:xs="http://www.w3.org/2001/XMLSchema">
  <xs:attribute name="base" type="xs:anyURI"/>
  <xs:attribute name="lang" type="xs:language"/>
  <xs:attribute name="id" type="xs:ID"/>
  <xs:attribute name="space">
    <xs:simpleType>
      <xs:restriction base="xs:NCName">
        <xs:enumeration value="default"/>
        <xs:enumeration value="preserve"/>
      </xs:restriction>
    </xs:simpleType>
  </xs:attribute>
</xs:schema>
"""
HANG_S = 60.0


class _LocalXmlNamespace(etree.Resolver):
    """Resolve the xml: namespace schema's URL to the local declarations."""

    def resolve(self, url, pubid, context):
        if url == XML_NAMESPACE_XSD_URL:
            return self.resolve_string(XML_NAMESPACE_XSD, context)
        return None


def schema() -> etree.XMLSchema:
    parser = etree.XMLParser(no_network=True)
    parser.resolvers.add(_LocalXmlNamespace())
    return etree.XMLSchema(etree.parse(SCHEMA, parser))


def resolve(name: str, ns: str, node: str) -> str:
    """Return the fully qualified name of a topic or service as a node ``ns/node`` sees it."""
    if name.startswith('~'):
        return f'/{node}' + name[1:] if ns == '/' else f'{ns}/{node}' + name[1:]
    if name.startswith('/'):
        return name
    return '/' + name if ns == '/' else f'{ns}/{name}'


def profiles() -> dict:
    """
    Return {(enclave, node): rules} with rules = {kind: {name: provisional}}.

    kind is 'publish', 'subscribe', 'reply' or 'request'; a name is fully qualified.
    """
    tree = etree.parse(POLICY)
    out = {}
    for enclave in tree.iter('enclave'):
        for profile in enclave.iter('profile'):
            ns, node = profile.get('ns'), profile.get('node')
            rules = {kind: {} for kind in ('publish', 'subscribe', 'reply', 'request')}
            for group in profile:
                if not isinstance(group.tag, str):
                    continue  # a comment
                for kind in rules:
                    if group.get(kind) != 'ALLOW':
                        continue
                    for el in group:
                        if not isinstance(el.tag, str):
                            continue
                        nxt = el.getnext()
                        provisional = isinstance(nxt, etree._Comment) and 'PROVISIONAL' in (
                            nxt.text or ''
                        )
                        rules[kind][resolve(el.text.strip(), ns, node)] = provisional
            out[(enclave.get('path'), node)] = rules
    return out


# ---- schema ---------------------------------------------------------------------------------


def test_policy_is_valid_against_the_sros2_schema():
    xsd = schema()
    doc = etree.parse(POLICY)
    assert xsd.validate(doc), str(xsd.error_log)
    assert doc.getroot().get('version') == '0.2.0'


def test_the_schema_rejects_a_broken_policy():
    xsd = schema()
    text = open(POLICY, encoding='utf-8').read()
    broken = text.replace('<topics publish="ALLOW">', '<topics publish="MAYBE">', 1)
    assert not xsd.validate(etree.fromstring(broken.encode()))
    no_node = text.replace('<profile ns="/" node="plant">', '<profile ns="/">', 1)
    assert not xsd.validate(etree.fromstring(no_node.encode()))


# ---- who may publish what -------------------------------------------------------------------


@pytest.mark.parametrize(
    'topic,publishers',
    [
        ('/u_q_command', {'controller'}),
        ('/lockstep/decided', {'controller'}),
        ('/joint_states', {'plant', 'bridge'}),
        ('/disturbance_estimates', {'observer'}),
        ('/clock', {'plant'}),
    ],
)
def test_only_the_owner_of_a_loop_topic_may_publish_it(topic, publishers):
    allowed = {node for (_, node), rules in profiles().items() if topic in rules['publish']}
    assert allowed == publishers


def test_every_enclave_of_the_executables_is_in_the_policy():
    enclaves = {path for path, _ in profiles()}
    names = (
        'plant',
        'observer',
        'controller',
        'bridge',
        'sim',
        'composed',
        'recorder',
        'operator',
    )
    assert enclaves == {f'/nt_event_control/{name}' for name in names}


# ---- the policy against the graph of running nodes --------------------------------------------


def graph_of(nodes, context) -> dict:
    """Return {node name: {kind: set of fully qualified names}} as the ROS graph shows them."""
    probe = rclpy.create_node('policy_probe', context=context)
    try:
        out = {}
        for node in nodes:
            name, ns = node.get_name(), node.get_namespace()
            out[name] = {
                'publish': {t for t, _ in probe.get_publisher_names_and_types_by_node(name, ns)},
                'subscribe': {
                    t for t, _ in probe.get_subscriber_names_and_types_by_node(name, ns)
                },
                'reply': {s for s, _ in probe.get_service_names_and_types_by_node(name, ns)},
            }
        return out
    finally:
        probe.destroy_node()


def _complete(enclaves, graph) -> bool:
    """Return whether each node shows rosout and all its policy grants (not provisional)."""
    rules = profiles()
    for node, seen in graph.items():
        if '/rosout' not in seen['publish']:
            return False
        allowed = rules[(enclaves[node], node)]
        for kind in ('publish', 'subscribe', 'reply'):
            if {n for n, provisional in allowed[kind].items() if not provisional} - seen[kind]:
                return False
    return True


def settled_graph(dom, nodes, enclave) -> dict:
    """
    Spin until the graph shows each node with what its policy grants, then once more; return it.

    ``enclave``: one enclave for all the nodes, or {node name: enclave}.  A loaded host shows a
    node's endpoints one by one: two equal looks in a row were once taken for the whole graph.
    An endpoint never created shows after the hang guard, as the graph is then.
    """
    enclaves = enclave if isinstance(enclave, dict) else {n.get_name(): enclave for n in nodes}
    now = None
    for _ in range(int(HANG_S / 0.2)):
        dom.spin_for(0.2)
        now = graph_of(nodes, dom.context)
        if _complete(enclaves, now):
            dom.spin_for(0.5)  # anything more it creates (not in the policy) shows too
            return graph_of(nodes, dom.context)
    return now


def check_against_policy(enclave: str, graph: dict) -> None:
    rules = profiles()
    for node, seen in graph.items():
        allowed = rules[(enclave, node)]
        for kind in ('publish', 'subscribe', 'reply'):
            denied = seen[kind] - set(allowed[kind])
            unused = {n for n, provisional in allowed[kind].items() if not provisional} - seen[
                kind
            ]
            assert not denied, f'{enclave} {node}: {kind} not in the policy: {sorted(denied)}'
            assert not unused, f'{enclave} {node}: {kind} in the policy, not created: {unused}'


SIM_TIME = ['-p', 'observer:use_sim_time:=true', '-p', 'controller:use_sim_time:=true']
PLANT_LOOP = ('plant', 'observer', 'controller')


def test_plant_observer_controller_create_exactly_what_their_enclaves_allow():
    # as nt_event_control.launch.py starts them: observer and controller on /clock
    from nt_event_control.nodes.controller_node import ControllerNode
    from nt_event_control.nodes.observer_node import ObserverNode
    from nt_event_control.nodes.plant_node import PlantNode

    dom = Domain({}, extra=SIM_TIME)
    try:
        nodes = [dom.add(cls(context=dom.context)) for cls in (PlantNode, ObserverNode)]
        nodes.append(dom.add(ControllerNode(context=dom.context)))
        graph = settled_graph(dom, nodes, {n: f'/nt_event_control/{n}' for n in PLANT_LOOP})
    finally:
        dom.close()
    for node in PLANT_LOOP:
        check_against_policy(f'/nt_event_control/{node}', {node: graph[node]})


@pytest.mark.parametrize('record', [False, True], ids=['plain', 'record'])
def test_the_sim_job_creates_exactly_what_its_enclave_allows(record, tmp_path):
    from nt_event_control.nodes.recorder import RecorderNode

    dom = Domain({})
    try:
        nodes = list(build_nodes(context=dom.context)[:4])
        if record:  # sim --record: the recorder in the same process
            nodes.append(RecorderNode(path=str(tmp_path / 'bag'), context=dom.context))
        for node in nodes:
            dom.add(node)
        graph = settled_graph(dom, nodes, '/nt_event_control/sim')
    finally:
        dom.close()
    expected = {'plant', 'observer', 'controller', 'command_counter'}
    assert set(graph) == expected | ({'recorder'} if record else set())
    check_against_policy('/nt_event_control/sim', graph)


def test_the_recorder_creates_exactly_what_its_enclave_allows(tmp_path):
    from nt_event_control.nodes.recorder import RecorderNode

    dom = Domain({})
    try:
        recorder = dom.add(RecorderNode(path=str(tmp_path / 'bag'), context=dom.context))
        graph = settled_graph(dom, [recorder], '/nt_event_control/recorder')
    finally:
        dom.close()
    check_against_policy('/nt_event_control/recorder', graph)


def test_the_bridge_creates_exactly_what_its_enclave_allows(tmp_path):
    from nt_event_control.nodes.bridge_node import BridgeNode

    port = str(tmp_path / 'no_such_board')  # never opened: the graph is there before a link
    dom = Domain(
        {},
        extra=['--params-file', os.path.join(CONFIG, 'simplefoc.yaml'), '-p', f'port:={port}'],
    )
    try:
        bridge = dom.add(BridgeNode(context=dom.context))
        graph = settled_graph(dom, [bridge], '/nt_event_control/bridge')
    finally:
        dom.close()
    check_against_policy('/nt_event_control/bridge', graph)


def test_the_composed_process_creates_exactly_what_its_enclave_allows(tmp_path):
    # composed_bridge: observer, controller and bridge in one process, as composed.py builds them
    from nt_event_control.nodes.composed import loop_factory

    port = str(tmp_path / 'no_such_board')  # never opened
    dom = Domain(
        {},
        extra=['--params-file', os.path.join(CONFIG, 'simplefoc.yaml'), '-p', f'port:={port}'],
    )
    try:
        nodes = [dom.add(n) for n in loop_factory(True)(context=dom.context).nodes]
        graph = settled_graph(dom, nodes, '/nt_event_control/composed')
    finally:
        dom.close()
    assert set(graph) == {'observer', 'controller', 'bridge'}
    check_against_policy('/nt_event_control/composed', graph)
