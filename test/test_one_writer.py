# SPDX-FileCopyrightText: 2026 nt_event_control maintainers
# SPDX-License-Identifier: Apache-2.0

"""
One writer per input at the plant: a rogue ``u_q_command`` writer, with and without a controller.

The rogue uses the contract's own command publisher (``contract.create_command_publisher``:
reliable, 0.25 s MANUAL_BY_TOPIC lease), as a forgotten test node or a second launch would, and
sends -13 V.  Asserted from what the plant did (its command log, safe log, record, counters and
/diagnostics), never from wall time: not one rogue command applied, the drive disabled from the
sample after the rogue matched, every message of the topic counted ``second_writer`` while both
are matched, /diagnostics ERROR naming the rogue; with the controller SIGKILLed meanwhile the
drive stays disabled, also once the rogue is gone.  The bench ``bench/bench_rogue_writer.py``
measures the times (20 trials, plant and bridge).
"""

from fault_helpers import ControllerProcess
from fault_helpers import Domain
from fault_helpers import raise_priority
from fault_helpers import restore_priority
from nt_event_control.nodes.contract import create_command_publisher
from nt_event_control.nodes.controller_node import ControllerNode
from nt_event_control.nodes.observer_node import ObserverNode
from nt_event_control.nodes.parameters import StartupError
from nt_event_control.nodes.plant_node import PlantNode
from nt_event_control.nodes.writers import check_node_name
import pytest
import rclpy
from std_msgs.msg import Float64MultiArray


HANG_S = 60.0
ROGUE_U_V = -13.0
LOOP = {
    'duration_s': 600.0,
    'time_mode': 'paced',
    'real_time_factor': 0.005,  # 100 samples/s: a controller process keeps up on a loaded host
    'speed_noise_rpm': 3.0,  # the controller keeps firing
    'reference_times_s': [0.0],
    'reference_speed_rpm': [500.0],
    'load_times_s': [0.0],
    'load_torque_nm': [0.0],
    'initial_speed_rpm': 500.0,
    'command_lease_s': 0.5,
}


def _level(node):
    status = node.diagnostics.publish()
    return status.level[0], status.message


def _rogue(dom, sent):
    node = dom.add(rclpy.create_node('rogue_commander', context=dom.context))
    pub = create_command_publisher(node)

    def send(n):
        for _ in range(n):
            pub.publish(Float64MultiArray(data=[ROGUE_U_V]))
            sent.append(ROGUE_U_V)
            dom.spin_for(0.01)

    return node, send


def _started(dom, plant):
    return dom.spin_until(lambda: plant.commands_received >= 3 and plant.k > 50, HANG_S)


def _assert_safe_from(plant, k_safe):
    """Check that the drive was off over every sample integrated from ``k_safe`` on."""
    u = list(plant.record['u_applied'])
    assert len(u) > k_safe + 5
    assert u[k_safe:] == [0.0] * (len(u) - k_safe), 'drive on after the safe state'


def test_a_rogue_command_writer_is_never_applied_and_disables_the_drive():
    dom = Domain(LOOP)
    try:
        plant = dom.add(PlantNode(context=dom.context))
        dom.add(ObserverNode(context=dom.context))
        ctrl = dom.add(ControllerNode(context=dom.context))
        assert _started(dom, plant)
        assert plant.command_writer.followed.node == '/controller'
        assert plant.plant.enabled and not plant.command_writer.fault
        sent = []
        node, send = _rogue(dom, sent)
        assert dom.spin_until(lambda: plant.command_writer.fault, HANG_S)
        k_safe = plant.safe_log[-1][0]
        not_used = plant.command_writer.counts['second_writer']
        commands = ctrl.totals['commands']
        n_log = len(plant.command_log)
        send(50)
        # every rogue message, and every controller command meanwhile, counted and not used
        assert dom.spin_until(
            lambda: plant.command_writer.counts['second_writer'] - not_used
            >= len(sent) + ctrl.totals['commands'] - commands,
            HANG_S,
        )
        assert len(plant.command_log) == n_log  # nothing applied
        assert all(u != ROGUE_U_V for _, u in plant.command_log)
        assert not plant.plant.enabled and plant.u_q == 0.0
        dom.spin_for(0.2)
        _assert_safe_from(plant, k_safe)
        level, message = _level(plant)
        assert level == 2 and 'rogue_commander' in message, message
        s = plant.summary()
        assert s['commands_second_writer'] >= len(sent) and s['commands_writer_faults'] == 1
        # the rogue leaves: the controller's next command drives again
        node.destroy_node()
        dom.nodes.remove(node)
        assert dom.spin_until(lambda: not plant.command_writer.fault, HANG_S)
        assert dom.spin_until(
            lambda: len(plant.command_log) > n_log and plant.plant.enabled, HANG_S
        )
        assert plant.command_writer.followed.node == '/controller'
        assert all(u != ROGUE_U_V for _, u in plant.command_log)
    finally:
        dom.close()


def test_a_rogue_writer_cannot_hide_a_killed_controller(tmp_path):
    priority = raise_priority()
    dom = Domain(LOOP)
    proc = None
    try:
        proc = ControllerProcess(dom, tmp_path, 'controller', udp_only=True, nice=True)
        plant = dom.add(PlantNode(context=dom.context))
        dom.add(ObserverNode(context=dom.context))
        assert _started(dom, plant), 'loop did not start:\n' + proc.output()
        sent = []
        node, send = _rogue(dom, sent)
        assert dom.spin_until(lambda: plant.command_writer.fault, HANG_S)
        k_safe = plant.safe_log[-1][0]
        send(20)
        proc.kill()  # SIGKILL: the controller's writer stays in the graph for its lease
        k_kill = plant.k
        send(100)  # the rogue keeps sending for 1 s (100 samples) after the kill
        assert plant.k > k_kill + 20
        assert all(u != ROGUE_U_V for _, u in plant.command_log)
        _assert_safe_from(plant, k_safe)
        level, message = _level(plant)
        assert level == 2 and 'rogue_commander' in message, message
        # the rogue leaves; the dead controller is still followed (or gone): nothing drives
        node.destroy_node()
        dom.nodes.remove(node)
        k_gone = plant.k
        dom.spin_until(lambda: plant.k > k_gone + 50, HANG_S)
        _assert_safe_from(plant, k_safe)
        assert plant.summary()['commands_second_writer'] >= len(sent)
    finally:
        if proc is not None:
            proc.kill()
        dom.close()
        restore_priority(priority)


def test_a_command_writer_named_by_parameter_is_the_only_one_followed():
    dom = Domain(dict(LOOP, command_writer='/someone_else'))
    try:
        plant = dom.add(PlantNode(context=dom.context))
        dom.add(ObserverNode(context=dom.context))
        dom.add(ControllerNode(context=dom.context))
        dom.spin_until(lambda: plant.command_writer.counts['other_writer'] >= 5, HANG_S)
        assert plant.command_writer.counts['other_writer'] >= 5
        assert plant.command_writer.followed is None and plant.commands_received == 0
        assert not plant.plant.enabled
        level, message = _level(plant)
        assert level == 2 and '/controller' in message, message
    finally:
        dom.close()


@pytest.mark.parametrize('bad', ['with space', 'trailing/', 3])
def test_writer_parameters_are_checked(bad):
    with pytest.raises(StartupError, match="'command_writer'"):
        check_node_name('command_writer', bad)
    assert check_node_name('command_writer', 'controller') == '/controller'
    assert check_node_name('command_writer', '') == ''


def test_a_speed_reference_from_a_writer_not_allowed_is_counted_and_rejected():
    from nt_event_control.nodes.speed_reference import QOS_SPEED_REFERENCE
    from sensor_msgs.msg import JointState

    dom = Domain(LOOP, extra=['-p', "controller:reference_writers:=['/operator']"])
    try:
        ctrl = dom.add(ControllerNode(context=dom.context))
        sref = ctrl.speed_ref
        assert sref.writers.allowed == {'/operator'}

        def send_from(name):
            node = dom.add(rclpy.create_node(name, context=dom.context))
            pub = node.create_publisher(JointState, 'speed_reference', QOS_SPEED_REFERENCE)
            assert dom.spin_until(lambda: pub.get_subscription_count() >= 1, HANG_S)
            dom.spin_for(0.2)
            before = sref.received
            pub.publish(JointState(velocity=[60.0]))
            assert dom.spin_until(lambda: sref.received > before, HANG_S)
            return node

        stranger = send_from('stranger')
        assert sref.rejects.counts['writer_not_allowed'] == 1 and sref.ref.accepted == 0
        stranger.destroy_node()
        dom.nodes.remove(stranger)
        assert dom.spin_until(lambda: sref.sub.get_publisher_count() == 0, HANG_S)
        send_from('operator')
        assert sref.rejects.counts['writer_not_allowed'] == 1 and sref.ref.accepted == 1
        assert ctrl.counters()['reference_rejected_writer_not_allowed'] == 1
    finally:
        dom.close()


def test_a_rogue_already_matched_when_the_plant_is_built_is_a_fault_from_the_start():
    # the writer check runs as the subscription is made, inside the node's constructor: the
    # fault handler must find the node's state there (it once raised AttributeError)
    dom = Domain(LOOP)
    try:
        rogue, _ = _rogue(dom, [])  # two writers: with none named the plant follows one alone
        create_command_publisher(dom.add(rclpy.create_node('second_rogue', context=dom.context)))
        assert dom.spin_until(lambda: rogue.count_publishers('u_q_command') == 2, HANG_S)
        plant = dom.add(PlantNode(context=dom.context))
        assert '2 writers matched' in plant.command_writer.fault, plant.command_writer.fault
        assert len(plant.safe_log) == 1 and plant.safe_log[0][0] == 1
        assert plant.u_q == 0.0 and not plant.plant.enabled
    finally:
        dom.close()


def test_a_rogue_already_matched_when_the_controller_is_built_is_a_fault_from_the_start():
    from nt_event_control.nodes.contract import QOS_MEASUREMENT
    from sensor_msgs.msg import JointState

    dom = Domain(LOOP)
    try:
        for name in ('rogue_plant', 'second_rogue'):
            rogue = dom.add(rclpy.create_node(name, context=dom.context))
            rogue.create_publisher(JointState, 'joint_states', QOS_MEASUREMENT)
        assert dom.spin_until(lambda: rogue.count_publishers('joint_states') == 2, HANG_S)
        ctrl = dom.add(ControllerNode(context=dom.context))
        assert '2 writers matched' in ctrl.meas_writer.fault, ctrl.meas_writer.fault
        assert ctrl.fault and ctrl.fault_counts['writer'] == 1
    finally:
        dom.close()


def test_a_rogue_already_matched_when_the_bridge_is_built_is_a_fault_from_the_start(tmp_path):
    from bridge_helpers import SIMPLEFOC_YAML
    from nt_event_control.nodes.bridge_node import BridgeNode

    port = str(tmp_path / 'no_board')  # unconfigured: the port is never opened here
    dom = Domain({}, extra=['--params-file', SIMPLEFOC_YAML, '-p', f'bridge:port:={port}'])
    try:
        rogue, _ = _rogue(dom, [])
        create_command_publisher(dom.add(rclpy.create_node('second_rogue', context=dom.context)))
        assert dom.spin_until(lambda: rogue.count_publishers('u_q_command') == 2, HANG_S)
        bridge = dom.add(BridgeNode(context=dom.context))
        assert '2 writers matched' in bridge.command_writer.fault, bridge.command_writer.fault
        assert not bridge.active
    finally:
        dom.close()
