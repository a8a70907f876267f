# SPDX-FileCopyrightText: 2026 nt_event_control maintainers
# SPDX-License-Identifier: Apache-2.0

"""
The controller's state topic ``~/controller_state``: grid, labels, values, never actuation.

The three nodes run in lockstep in this process on the short Sec. 6 scenario; a listener takes
every state message.  Each message is checked against what the controller decided (its
``decisions``) and against the trigger rule of eq. (12), and the actuation count against the
plant's and an independent counter's.
"""

import math
import time

import domains
from nt_event_control.core.reference import rad_s_to_rpm
from nt_event_control.nodes.contract import sample_index
from nt_event_control.nodes.contract import sample_ns
from nt_event_control.nodes.contract import stamp_to_ns
from nt_event_control.nodes.controller_node import ControllerNode
from nt_event_control.nodes.controller_state import check_every
from nt_event_control.nodes.controller_state import LABELS
from nt_event_control.nodes.controller_state import QOS_STATE
from nt_event_control.nodes.controller_state import STEADY_STATE_LABELS
from nt_event_control.nodes.observer_node import ObserverNode
from nt_event_control.nodes.parameters import StartupError
from nt_event_control.nodes.plant_node import PlantNode
from nt_event_control.nodes.runner import make_executor
from nt_event_control.nodes.sim_main import CommandCounter
from nt_event_control.nodes.sim_main import run_lockstep
import pytest
import rclpy
from ros_helpers import ros_args
from sensor_msgs.msg import JointState


FS = 20000.0
SCENARIO = {
    'duration_s': 0.06,
    'reference_times_s': [0.0, 0.02],
    'reference_speed_rpm': [500.0, 1500.0],
    'load_times_s': [0.0, 0.04],
    'load_torque_nm': [0.0, 0.5],
}
STATE_TOPIC = '/controller/controller_state'


def context_with(*extra):
    ctx = rclpy.Context()
    # a domain of its own: the state topic's subscribers are counted (a killed process of
    # another test stays in the graph until its participant's lease runs out)
    rclpy.init(
        args=['test'] + ros_args(SCENARIO) + list(extra),
        context=ctx,
        domain_id=domains.private(),
    )
    return ctx


def run_with_state(every):
    """Run the loop with state_every_samples = every; return what the listener and nodes saw."""
    ctx = context_with('-p', f'controller:state_every_samples:={every}')
    try:
        listener = rclpy.create_node('state_listener', context=ctx)
        states = []
        listener.create_subscription(JointState, STATE_TOPIC, states.append, QOS_STATE)
        counter = CommandCounter(listener)
        controller = ControllerNode(context=ctx)
        ex = make_executor(context=ctx)
        ex.add_node(listener)
        ex.add_node(controller)
        end = time.monotonic() + 30
        # the plant starts only once the listener has matched: no state message is missed
        while controller.state._pub.get_subscription_count() < 1 and time.monotonic() < end:
            ex.spin_once(timeout_sec=0.05)
        ex.shutdown()
        assert controller.state._pub.get_subscription_count() == 1
        plant = PlantNode(context=ctx)
        observer = ObserverNode(context=ctx)
        nodes = [plant, observer, controller, listener]
        run_lockstep(
            plant,
            nodes,
            timeout_s=240,
            settled=lambda: (
                counter.count >= controller.trigger_count
                and len(states) >= controller.state.published
            ),
        )
        out = {
            'states': states,
            'decisions': list(controller.decisions),
            'triggers': controller.trigger_count,
            'received': plant.commands_received,
            'counter': counter.count,
            'samples': plant.k + 1,
            'published': controller.state.published,
            'm': controller.params['m'],
            'ref_rpm': [rad_s_to_rpm(controller.ref.exo(k / FS)[0]) for k in range(plant.k + 1)],
        }
        for n in nodes:
            n.destroy_node()
        return out
    finally:
        rclpy.try_shutdown(context=ctx)


@pytest.fixture(scope='module')
def every_20():
    return run_with_state(20)


def test_state_is_on_the_sample_grid_with_its_labels(every_20):
    r = every_20
    assert r['samples'] == 1201
    assert r['published'] == len(r['states']) == 61
    ks = [sample_index(stamp_to_ns(m.header.stamp), FS) for m in r['states']]
    assert ks == list(range(0, 1201, 20))
    assert [stamp_to_ns(m.header.stamp) for m in r['states']] == [sample_ns(k, FS) for k in ks]
    labels = list(LABELS) + list(STEADY_STATE_LABELS)
    for m in r['states']:
        assert list(m.name) == labels
        assert len(m.position) == len(labels) and not m.velocity and not m.effort


def test_state_values_agree_with_the_decisions_and_the_trigger_rule(every_20):
    r = every_20
    fired_at = dict(r['decisions'])  # k -> u sent
    previous_triggers = 0
    for m in r['states']:
        k = sample_index(stamp_to_ns(m.header.stamp), FS)
        v = dict(zip(m.name, m.position))
        sent = [(j, u) for j, u in r['decisions'] if j <= k]
        assert v['triggers'] == len(sent)
        assert v['held_u_v'] == (sent[-1][1] if sent else 0.0)
        assert v['fired'] == float(k in fired_at)
        assert v['fired_in_window'] == len(sent) - previous_triggers
        previous_triggers = len(sent)
        # eq. (12): a sample that did not fire holds a u within m of its candidate
        if v['fired']:
            assert v['candidate_w_v'] == v['held_u_v']
        else:
            assert abs(v['candidate_w_v'] - v['held_u_v']) <= r['m']
        assert v['reference_rpm'] == pytest.approx(r['ref_rpm'][k], abs=1e-9)
        assert v['error_rpm'] == pytest.approx(v['reference_rpm'] - v['speed_rpm'], abs=1e-9)
        assert v['schedule_time_s'] == k / FS
        assert v['stale_estimates'] == 0.0 and v['saturated'] in (0.0, 1.0)
        assert v['saturated_in_window'] >= v['saturated']
        assert all(math.isfinite(v[name]) for name in STEADY_STATE_LABELS)
    # the reference step at 20 ms and the load at 40 ms show in the state
    by_k = {
        sample_index(stamp_to_ns(m.header.stamp), FS): dict(zip(m.name, m.position))
        for m in r['states']
    }
    assert by_k[380]['reference_rpm'] == pytest.approx(500.0) and by_k[420]['reference_rpm'] == (
        pytest.approx(1500.0)
    )
    assert by_k[420]['error_rpm'] > 500.0  # the motor has just started to follow the step
    # in steady state the held command is close to the steady-state input u*
    for k in (380, 1200):  # 500 rpm unloaded, 1500 rpm under 0.5 N m
        assert abs(by_k[k]['steady_state_u_v'] - by_k[k]['held_u_v']) < 0.5
    assert sum(v['fired_in_window'] for v in by_k.values()) == len(
        [j for j, _ in r['decisions'] if j <= 1200]
    )


def test_the_state_topic_is_not_actuation(every_20):
    r = every_20
    assert r['triggers'] == r['received'] == r['counter'] == len(r['decisions'])
    assert r['triggers'] > 50


def test_state_every_samples_zero_creates_no_topic():
    ctx = context_with('-p', 'controller:state_every_samples:=0')
    try:
        controller = ControllerNode(context=ctx)
        assert controller.state is None
        names = {n for n, _ in controller.get_publisher_names_and_types_by_node('controller', '/')}
        assert STATE_TOPIC not in names
        controller.destroy_node()
    finally:
        rclpy.try_shutdown(context=ctx)


@pytest.mark.parametrize('value', ['-1', '1000001', '2.5', 'many'])
def test_bad_state_every_samples_is_named(value):
    ctx = context_with('-p', f'controller:state_every_samples:={value}')
    try:
        with pytest.raises(StartupError, match="parameter 'state_every_samples'"):
            ControllerNode(context=ctx)
    finally:
        rclpy.try_shutdown(context=ctx)


@pytest.mark.parametrize('value', [True, -1, 1_000_001, 2.5, '20'])
def test_check_every_rejects_what_is_not_a_decimation(value):
    with pytest.raises(StartupError, match='state_every_samples'):
        check_every(value)
