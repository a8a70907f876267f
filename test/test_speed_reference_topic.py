# SPDX-FileCopyrightText: 2026 nt_event_control maintainers
# SPDX-License-Identifier: Apache-2.0

"""
The controller's run-time speed reference (``speed_reference``), in lockstep, in this process.

A publisher node sends references while the loop runs, each stamped with the sample it applies
from, plus bad ones between them.  The reference the controller decides with is taken on every
sample; it must change exactly on the stamped samples, the bad ones must be counted and change
nothing, and two runs must give the same decisions on the same samples.
"""

import math

from nt_event_control.core.reference import rpm_to_rad_s
from nt_event_control.nodes.contract import ns_to_stamp
from nt_event_control.nodes.controller_node import ControllerNode
from nt_event_control.nodes.observer_node import ObserverNode
from nt_event_control.nodes.parameters import StartupError
from nt_event_control.nodes.plant_node import PlantNode
from nt_event_control.nodes.runner import make_executor
from nt_event_control.nodes.sim_main import CommandCounter
from nt_event_control.nodes.speed_reference import QOS_SPEED_REFERENCE
from nt_event_control.nodes.timeline import SampleGrid
import pytest
import rclpy
from ros_helpers import ros_args
from sensor_msgs.msg import JointState


FS = 20000.0
SCENARIO = {
    'duration_s': 0.15,  # 3001 samples
    'reference_times_s': [0.0, 0.1],  # a schedule step at 0.1 s: the topic wins by then
    'reference_speed_rpm': [500.0, 3000.0],
}
TOPIC = '/speed_reference'
# (plant sample at which it is published, apply-from sample, rpm); all while the loop runs
GOOD = [(100, 400, 1000.0), (700, 1200, 1500.0), (1500, 2000, 800.0)]
# (plant sample at which it is published, message fields, cause)
BAD = [
    (500, {'velocity': [math.nan]}, 'non_finite'),
    (900, {'velocity': [rpm_to_rad_s(4200.0)]}, 'beyond_max_speed'),  # rated: 4107 rpm
    (1000, {'velocity': [100.0], 'name': ['other_joint']}, 'bad_layout'),
    (1100, {'velocity': []}, 'bad_layout'),
]


def message(grid, apply_k=None, velocity=(), name=()):
    msg = JointState()
    if apply_k is not None:
        ns_to_stamp(grid.ns(apply_k), msg.header.stamp)
    msg.name = list(name)
    msg.velocity = [float(v) for v in velocity]
    return msg


def run(extra=(), good=GOOD, bad=BAD):
    """Run the loop; return the reference decided with per sample and the counts."""
    ctx = rclpy.Context()
    rclpy.init(args=['test'] + ros_args(SCENARIO) + list(extra), context=ctx)
    try:
        plant = PlantNode(context=ctx)
        observer = ObserverNode(context=ctx)
        controller = ControllerNode(context=ctx)
        other = rclpy.create_node('reference_source', context=ctx)
        pub = other.create_publisher(JointState, TOPIC, QOS_SPEED_REFERENCE)
        counter = CommandCounter(other)
        in_force = {}
        original = controller.speed_ref.value

        def taken(k, scheduled):
            in_force[k] = original(k, scheduled)
            return in_force[k]

        controller.speed_ref.value = taken
        grid = SampleGrid(FS)
        todo = [(k, message(grid, a, [rpm_to_rad_s(rpm)])) for k, a, rpm in good]
        todo += [(k, message(grid, **fields)) for k, fields, _ in bad]
        todo.sort(key=lambda e: e[0])
        ex = make_executor(context=ctx)
        for n in (plant, observer, controller, other):
            ex.add_node(n)
        try:
            while pub.get_subscription_count() < 1:
                ex.spin_once(timeout_sec=0.05)
            while not plant.finished:
                while todo and plant.k >= todo[0][0]:
                    pub.publish(todo.pop(0)[1])
                ex.spin_once(timeout_sec=0.5)
            for _ in range(200):  # the last commands reach the counter
                if counter.count >= controller.trigger_count:
                    break
                ex.spin_once(timeout_sec=0.05)
        finally:
            ex.shutdown()
        out = {
            'samples': plant.k + 1,
            'in_force': [in_force.get(k) for k in range(plant.k + 1)],
            'decisions': list(controller.decisions),
            'speed': list(plant.record['speed']),
            'triggers': controller.trigger_count,
            'received': plant.commands_received,
            'counter': counter.count,
            'counters': controller.counters(),
        }
        for n in (plant, observer, controller, other):
            n.destroy_node()
        return out
    finally:
        rclpy.try_shutdown(context=ctx)


@pytest.fixture(scope='module')
def runs():
    return run(), run()


def expected_reference(n):
    out, w = [], rpm_to_rad_s(500.0)
    for k in range(n):
        for _, a, rpm in GOOD:
            if k == a:
                w = rpm_to_rad_s(rpm)
        out.append(w)
    return out


def test_reference_changes_on_the_stamped_sample_and_bad_ones_change_nothing(runs):
    r = runs[0]
    assert r['samples'] == 3001
    assert r['in_force'] == expected_reference(3001)  # exactly, the schedule's 3000 rpm unused
    for _, a, _ in GOOD:
        assert any(k == a for k, _ in r['decisions']), f'no trigger on the step at sample {a}'
    c = r['counters']
    assert c['references_accepted_total'] == c['references_applied_total'] == len(GOOD)
    assert c['reference_rejected_non_finite'] == 1
    assert c['reference_rejected_beyond_max_speed'] == 1
    assert c['reference_rejected_bad_layout'] == 2
    assert c['reference_rejected_total'] == len(BAD)
    assert r['triggers'] == r['received'] == r['counter'] == c['commands_total']


def test_the_speed_follows_each_reference(runs):
    r = runs[0]
    ends = [a for _, a, _ in GOOD[1:]] + [r['samples'] - 1]
    for (_, a, rpm), end in zip(GOOD, ends):
        w = r['speed'][end - 1]
        assert abs(w - rpm_to_rad_s(rpm)) < rpm_to_rad_s(30.0), (a, rpm, w * 30 / math.pi)


def test_lockstep_with_topic_references_is_deterministic(runs):
    a, b = runs
    assert a['decisions'] == b['decisions']
    assert a['in_force'] == b['in_force']
    assert a['speed'] == b['speed']


def test_zero_stamp_applies_from_the_next_decided_sample():
    r = run(good=[], bad=[])  # the schedule alone, with its step at 0.1 s
    assert r['in_force'][1999] == rpm_to_rad_s(500.0)
    assert r['in_force'][2000] == rpm_to_rad_s(3000.0)
    rpm = 1200.0  # unstamped, as a plain ros2 topic pub sends it, published at sample 600
    r = run(good=[], bad=[(600, {'velocity': [rpm_to_rad_s(rpm)]}, None)])
    first = r['in_force'].index(rpm_to_rad_s(rpm))
    assert first >= 600  # not before it was published
    # from then on the topic's, also after the schedule's step at 2000: the topic won
    assert r['in_force'][first:] == [rpm_to_rad_s(rpm)] * (3001 - first)
    assert r['counters']['references_applied_total'] == 1


def test_rate_limit_ramps_a_topic_step():
    rate = 5000.0  # rad/s^2: 0.25 rad/s per sample, 1000 -> 1500 rpm (52.4 rad/s) in 210 samples
    r = run(extra=['-p', f'controller:reference_rate_limit_rad_s2:={rate}'], bad=[])
    w = r['in_force']
    step = rate / FS
    assert w[399] == rpm_to_rad_s(500.0)
    assert w[400] == pytest.approx(rpm_to_rad_s(500.0) + step, abs=1e-9)
    diffs = [abs(b - a) for a, b in zip(w, w[1:])]
    assert max(diffs) <= step + 1e-9  # never faster than the limit (the schedule is not used)
    assert w[1199] == rpm_to_rad_s(1000.0)
    target = rpm_to_rad_s(1500.0)  # 52.36 rad/s above: 210 samples of 0.25 rad/s
    assert w.index(target) == 1200 + math.ceil((target - w[1199]) / step) - 1


@pytest.mark.parametrize(
    'setting, text',
    [
        ('reference_max_speed_rpm:=-1.0', "parameter 'reference_max_speed_rpm'"),
        ('reference_max_speed_rpm:=9000.0', "parameter 'reference_max_speed_rpm'"),
        ('reference_rate_limit_rad_s2:=-5.0', "parameter 'reference_rate_limit_rad_s2'"),
    ],
)
def test_bad_reference_settings_name_the_parameter(setting, text):
    ctx = rclpy.Context()
    rclpy.init(args=['test'] + ros_args(SCENARIO) + ['-p', f'controller:{setting}'], context=ctx)
    try:
        with pytest.raises(StartupError, match=text):
            ControllerNode(context=ctx)
    finally:
        rclpy.try_shutdown(context=ctx)
