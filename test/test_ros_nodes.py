# SPDX-FileCopyrightText: 2026 nt_event_control maintainers
# SPDX-License-Identifier: Apache-2.0

"""The three nodes in-process: lockstep equals the offline simulator, counts match, parameters."""

import time

from conftest import load
from nt_event_control.core.simulator import simulate
from nt_event_control.nodes.controller_node import ControllerNode
from nt_event_control.nodes.observer_node import ObserverNode
from nt_event_control.nodes.parameters import StartupError
from nt_event_control.nodes.parameters import unused_overrides
from nt_event_control.nodes.plant_node import PlantNode
from nt_event_control.nodes.runner import make_executor
from nt_event_control.nodes.sim_main import assemble_trace
from nt_event_control.nodes.sim_main import build_nodes
from nt_event_control.nodes.sim_main import run_lockstep
import numpy as np
import pytest
from rcl_interfaces.srv import DescribeParameters
import rclpy
from rclpy.parameter import Parameter
from ros_helpers import RosContext
from ros_helpers import SHORT


@pytest.fixture(scope='module')
def lockstep_run():
    with RosContext(SHORT) as ctx:
        plant, observer, controller, counter_node, counter = build_nodes(context=ctx)
        assert type(make_executor(context=ctx)).__name__ == 'EventsExecutor'
        run_lockstep(
            plant,
            [plant, observer, controller, counter_node],
            timeout_s=240,
            settled=lambda: counter.count >= controller.trigger_count,
        )
        result = {
            'decisions': list(controller.decisions),
            'triggers': controller.trigger_count,
            'received': plant.commands_received,
            'counter': counter.count,
            'counter_values': list(counter.values),
            'samples': plant.k + 1,
            'trace': assemble_trace(plant, controller),
            'u_applied': list(plant.record['u_applied']),
        }
        for n in (plant, observer, controller, counter_node):
            n.destroy_node()
    return result


def test_trigger_count_equals_messages_received_and_seen(lockstep_run):
    r = lockstep_run
    assert r['samples'] == 6001
    assert r['triggers'] > 100  # the reference and load steps fire bursts
    assert r['triggers'] == r['received'] == r['counter'] == len(r['decisions'])


def test_lockstep_equals_offline_simulator_sample_for_sample(lockstep_run):
    off = simulate(load('pmsm.yaml', **SHORT))
    k_off = np.nonzero(off.fired)[0]
    k_ros = np.array([k for k, _ in lockstep_run['decisions']])
    assert np.array_equal(k_off, k_ros)
    u_ros = np.array([u for _, u in lockstep_run['decisions']])
    assert np.allclose(off.u[k_off], u_ros, rtol=0, atol=1e-9)
    # and the voltage the plant actually applied, sample by sample
    assert np.allclose(off.signals['u_q_applied_v'], lockstep_run['u_applied'], rtol=0, atol=1e-9)
    assert np.allclose(
        off.signals['speed_rpm'], lockstep_run['trace'].signals['speed_rpm'], rtol=0, atol=1e-9
    )
    # the independent subscriber saw the same values in the same order
    assert np.allclose(lockstep_run['counter_values'], u_ros, rtol=0, atol=0)


def _spin_until(ex, cond, timeout=10.0):
    import time

    end = time.monotonic() + timeout
    while not cond() and time.monotonic() < end:
        ex.spin_once(timeout_sec=0.05)
    return cond()


def test_parameters_have_descriptors_and_live_updates_are_checked():
    with RosContext({'duration_s': 0.01}) as ctx:
        ctrl = ControllerNode(context=ctx)
        client_node = rclpy.create_node('probe', context=ctx)
        ex = make_executor(context=ctx)
        ex.add_node(ctrl)
        ex.add_node(client_node)
        cli = client_node.create_client(DescribeParameters, '/controller/describe_parameters')
        assert cli.wait_for_service(timeout_sec=60.0)  # a hang guard
        fut = cli.call_async(
            DescribeParameters.Request(names=['m', 'gain_K', 'rotor_inertia_kgm2'])
        )
        assert _spin_until(ex, fut.done)
        d = {x.name: x for x in fut.result().descriptors}
        assert 'V' in d['m'].description and not d['m'].read_only
        assert d['m'].floating_point_range[0].from_value == 0.0
        assert d['rotor_inertia_kgm2'].read_only

        ok = ctrl.set_parameters([Parameter('m', value=0.5)])[0]
        assert ok.successful and ctrl.ctrl.trigger.m == 0.5 and ctrl.ctrl.law.m == 0.5
        bad = ctrl.set_parameters([Parameter('m_bar', value=0.1)])[0]
        assert not bad.successful and "'m_bar'" in bad.reason and '> m' in bad.reason
        assert ctrl.ctrl.law.m_bar == 1.2  # unchanged
        bad_k = ctrl.set_parameters([Parameter('gain_K', value=[1.0, -1.0])])[0]
        assert not bad_k.successful and 'Hurwitz' in bad_k.reason
        ok_eps = ctrl.set_parameters([Parameter('epsilon', value=10.0)])[0]
        assert ok_eps.successful and ctrl.ctrl.law.epsilon == 10.0
        ro = ctrl.set_parameters([Parameter('rotor_inertia_kgm2', value=1.0)])[0]
        assert not ro.successful
        ex.shutdown()
        ctrl.destroy_node()
        client_node.destroy_node()


@pytest.mark.parametrize(
    'node_cls,overrides,name',
    [
        (ControllerNode, {'gain_K': [2.5, -3.0]}, 'gain_K'),
        (ControllerNode, {'epsilon': 0.0}, 'epsilon'),
        (ControllerNode, {'m': 0.5, 'm_bar': 0.4}, 'm_bar'),
        (ObserverNode, {'observer_gains_1': [14.0, -5.0, 2.0]}, 'observer_gains_1'),
        (ObserverNode, {'sample_rate_hz': -1.0}, 'sample_rate_hz'),
        (PlantNode, {'time_mode': 'fast'}, 'time_mode'),
        (PlantNode, {'load_times_s': [1.0, 2.0]}, 'load_times_s'),
    ],
)
def test_bad_parameter_at_start_names_it(node_cls, overrides, name):
    with RosContext(overrides) as ctx:
        with pytest.raises(StartupError) as ei:
            node_cls(context=ctx)
        assert f"'{name}'" in str(ei.value) and '\n' not in str(ei.value)


def test_values_for_undeclared_names_are_reported_not_silently_dropped(tmp_path):
    from ros_helpers import PMSM_YAML
    import yaml

    doc = yaml.safe_load(open(PMSM_YAML))
    doc['/**/controller']['ros__parameters']['epsilonn'] = 3.0  # a typo in the file
    typo = tmp_path / 'typo.yaml'
    typo.write_text(yaml.safe_dump(doc))
    with RosContext(params_file=str(typo)) as ctx:
        controller = ControllerNode(context=ctx)
        observer = ObserverNode(context=ctx)
        assert unused_overrides(controller) == ['epsilonn']
        assert unused_overrides(observer) == []  # the controller's section is not the observer's
        controller.destroy_node()
        observer.destroy_node()


def test_wrong_type_in_params_file_names_the_parameter(tmp_path):
    from ros_helpers import PMSM_YAML
    import yaml

    doc = yaml.safe_load(open(PMSM_YAML))
    doc['/**/controller']['ros__parameters']['m'] = 'high'
    bad = tmp_path / 'bad.yaml'
    bad.write_text(yaml.safe_dump(doc))
    with RosContext(params_file=str(bad)) as ctx:
        with pytest.raises(StartupError) as ei:
            ControllerNode(context=ctx)
    assert str(ei.value).startswith("parameter 'm'")


def test_paced_mode_runs_and_reports_lag():
    with RosContext({'duration_s': 0.05, 'time_mode': 'paced', 'real_time_factor': 0.05}) as ctx:
        plant, observer, controller, counter_node, counter = build_nodes(context=ctx)
        # paced: the controller may still be deciding on the last samples when the plant ends
        run_lockstep(
            plant,
            [plant, observer, controller, counter_node],
            timeout_s=120,
            settled=lambda: (
                controller.last_k >= plant.k
                and plant.decided_k >= plant.k
                and counter.count >= controller.trigger_count
            ),
        )
        s = plant.summary()
        assert s['samples'] == 1001 and s['time_mode'] == 'paced'
        assert 'controller_lag_samples_max' in s and s['controller_lag_samples_max'] >= 0
        assert s['controller_lag_samples_median'] <= s['controller_lag_samples_max']
        assert controller.trigger_count == counter.count > 0
        # per-sample decision latency: every sample published is decided or counted undecided
        p50, p99 = s['decision_latency_ms_p50'], s['decision_latency_ms_p99']
        assert 0.0 < p50 <= p99 <= s['decision_latency_ms_max']
        assert s['decided_samples'] + s['undecided_samples'] == s['samples']
        assert s['decided_samples'] > 0 and s['undecided_pending'] == 0  # the last one decided
        for n in (plant, observer, controller, counter_node):
            n.destroy_node()


def test_paced_samples_the_controller_never_saw_are_counted_undecided():
    with RosContext({'duration_s': 0.05, 'time_mode': 'paced', 'real_time_factor': 0.05}) as ctx:
        plant, observer, controller, counter_node, _ = build_nodes(context=ctx)
        ex = make_executor(context=ctx)
        for n in (plant, observer, counter_node):
            ex.add_node(n)
        ex_controller = make_executor(context=ctx)  # spun until the cut, then never again
        ex_controller.add_node(controller)

        def both():
            ex.spin_once(timeout_sec=0.005)
            ex_controller.spin_once(timeout_sec=0.005)
            return plant.decided_k >= 300

        try:
            end = time.monotonic() + 120.0  # a hang guard
            while not both() and time.monotonic() < end:
                pass
            assert plant.decided_k >= 300
            cut = plant.k  # the controller takes nothing from here on: a hung controller
            assert _spin_until(ex, lambda: plant.finished, timeout=120.0)
            _spin_until(ex, lambda: False, timeout=0.2)  # decisions that were in flight
        finally:
            ex.shutdown()
            ex_controller.shutdown()
        s = plant.summary()
        after = s['samples'] - 1 - cut  # published after the controller stopped taking any
        assert after > 0
        assert s['undecided_samples'] >= s['undecided_pending'] >= after
        assert 0 < s['decided_samples'] <= cut + 1
        assert s['decided_samples'] + s['undecided_samples'] == s['samples']
        p50, p99 = s['decision_latency_ms_p50'], s['decision_latency_ms_p99']
        assert 0.0 < p50 <= p99 <= s['decision_latency_ms_max']
        for n in (plant, observer, controller, counter_node):
            n.destroy_node()


def test_observer_live_gain_update_is_checked_and_keeps_estimates():
    with RosContext({'duration_s': 0.01}) as ctx:
        obs = ObserverNode(context=ctx)
        obs.bank.reset([1.0, 2.0])
        obs.bank.observers[0].z = [1.0, 5.0, 7.0]
        bad = obs.set_parameters([Parameter('observer_gains_1', value=[14.0, -5.0, 2.0])])[0]
        assert (
            not bad.successful and "'observer_gains_1'" in bad.reason and 'Hurwitz' in bad.reason
        )
        assert obs.bank.observers[0].gains == (14.0, 5.0, 2.0)
        ok = obs.set_parameters([Parameter('observer_bandwidth_1', value=3000.0)])[0]
        assert ok.successful and obs.bank.observers[0].bandwidth == 3000.0
        assert obs.bank.observers[0].z == [1.0, 5.0, 7.0]  # estimates carried over
        ro = obs.set_parameters([Parameter('sample_rate_hz', value=1000.0)])[0]
        assert not ro.successful
        obs.destroy_node()
