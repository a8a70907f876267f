# SPDX-FileCopyrightText: 2026 nt_event_control maintainers
# SPDX-License-Identifier: Apache-2.0

"""
The controller's current limit (``current_limit_a``, as SimpleFOC's ``motor.current_limit``).

The candidate of eq. (11) is clamped to |w - n_p psi_f omega| <= R_s I_max - m before the
voltage limit and the trigger, so that the held command stays within R_s I_max of the back-EMF
(doc/faults_and_safety.md).  Shown on the 2 kHz hardware scenario with the paper's 0.5 N m load
step, periodic and event-triggered.
"""

import math

from conftest import load
from nt_event_control.core.build import build_controller
from nt_event_control.core.build import build_law
from nt_event_control.core.build import build_model
from nt_event_control.core.errors import ParameterError
from nt_event_control.core.params import resolve
from nt_event_control.core.simulator import build_loop
from nt_event_control.core.simulator import simulate
import numpy as np
import pytest


KT, R_S, V_LIM = 4 * 0.0064, 0.36, 24.0 / math.sqrt(3.0)
HEAVY = {'load_torque_nm': [0.0, 0.5], 'overcurrent_trip_multiple': math.inf}
M_BAR = 1.2


def _run(m, limit, **ov):
    ov = dict(HEAVY, m=m, m_bar=M_BAR if m else 0.0, current_limit_a=limit, **ov)
    p = load('simplefoc.yaml', **ov)
    loop = build_loop(p)
    tr = simulate(p, loop=loop)
    return p, loop, tr


def _measured_back_emf(tr):
    """n_p psi_f omega_k with the speed the controller measured at sample k [V]."""
    w_ref = tr.signals['speed_ref_rpm'] * math.pi / 30.0
    return KT * (w_ref - tr.x[:, 0])


# ---- the parameter ------------------------------------------------------------------------------


@pytest.mark.parametrize(
    'value,words',
    [
        (-1.0, 'must be > 0 A'),
        (math.nan, 'must be finite'),
        (math.inf, 'must be finite'),
        (0.5, 'must exceed the trigger threshold m = 0.2 V'),  # 0.18 V <= m
    ],
)
def test_current_limit_a_is_checked_where_it_enters(value, words):
    p = load('simplefoc.yaml', current_limit_a=value)
    with pytest.raises(ParameterError) as ei:
        build_controller(p, build_model(p), compiled=False)
    assert "'current_limit_a'" in str(ei.value) and words in str(ei.value)
    with pytest.raises(ParameterError, match="'current_limit_a'"):
        build_loop(p)


def test_current_limit_a_belongs_to_the_pmsm_controller_only():
    with pytest.raises(ParameterError, match="'current_limit_a'.*unknown parameter"):
        load('robot_arm.yaml', current_limit_a=5.0)
    p = load('simplefoc.yaml', controller_type='baseline', current_limit_a=7.0)
    with pytest.raises(ParameterError, match="'current_limit_a'.*baseline"):
        build_controller(p, build_model(p), compiled=False)
    assert load('pmsm.yaml')['current_limit_a'] == 0.0  # the paper's scenario: off
    assert load('simplefoc.yaml')['current_limit_a'] == 7.0  # the motor's rating


def test_a_live_m_is_checked_against_the_limit():
    """build_law is what the controller node runs on every live change of m."""
    p = load('simplefoc.yaml')  # 7 A: R_s x 7 A = 2.52 V
    model = build_model(p)
    build_law(dict(p, m=2.5, m_bar=3.0), model)
    with pytest.raises(ParameterError, match="'current_limit_a'.*m = 2.6 V"):
        build_law(dict(p, m=2.6, m_bar=3.0), model)


# ---- what it does -------------------------------------------------------------------------------


def test_a_limit_that_never_binds_changes_nothing():
    """1000 A never binds on the paper's scenario: the trace is the unlimited one, bit for bit."""
    p = load('pmsm.yaml', duration_s=0.3, reference_times_s=[0.0, 0.05], load_times_s=[0, 0.15])
    off = simulate(p)
    p['current_limit_a'] = 1000.0
    loop = build_loop(p)
    on = simulate(p, loop=loop)
    assert loop.controller.current_limited_count == 0
    assert np.array_equal(on.u, off.u) and np.array_equal(on.fired, off.fired)
    assert np.array_equal(on.signals['i_q_a'], off.signals['i_q_a'])


@pytest.mark.parametrize('m', [0.0, 0.2, 0.4])
def test_the_limit_holds_the_current_at_the_load_step_periodic_and_event_triggered(m):
    """
    0.5 N m needs 19.5 A: with a 21 A limit the peak stays within 21 A instead of 32 A.

    The held command stays within R_s I_max of the (measured) back-EMF at every sample, so the
    true current stays within the limit (a first-order lag of it).  With m > 0 the available
    current is lower (the band is narrowed by m and the held value may lag it by m): at m = 0.4
    it is 19.3 A on average, which no longer carries the load and friction.
    """
    _, _, free = _run(m, 0.0)
    p, loop, tr = _run(m, 21.0)
    t, i = tr.t, tr.signals['i_q_a']
    after = t >= 10.0
    assert np.abs(free.signals['i_q_a'][after]).max() > 31.0  # the trip level is 31.5 A
    assert np.abs(i).max() <= (21.0 * 1.01 if m == 0.0 else 21.0)  # periodic: 21.03 A
    assert loop.controller.current_limited_count > 10
    # the held command, at every sample, within R_s x 21 A of the measured back-EMF (plus how
    # far it moved in half a sample: the band is centred on the back-EMF extrapolated ahead)
    e = _measured_back_emf(tr)
    ahead = np.abs(np.diff(e, prepend=e[0])) / 2.0
    assert np.all(np.abs(tr.u - e) <= R_S * 21.0 + ahead + 1e-9)
    if m <= 0.2:  # and the load is rejected
        assert abs(tr.signals['speed_rpm'][-1] - 1200.0) < 10.0


@pytest.mark.parametrize('m', [0.0, 0.2, 0.8])
def test_at_the_rating_the_current_stays_at_7_a_and_the_load_pulls_the_motor_backwards(m):
    """
    7 A gives 0.18 N m against the 0.5 N m load: the motor is pulled backwards, within 7 A.

    Until the load spins it past the DC link's speed: there the back-EMF exceeds what the
    inverter can oppose (V_dc / sqrt(3)) and the diodes' current flows whatever the controller
    does (19.5 A at about -815 rad/s, where it carries the load).  Periodic control at 2 kHz
    overshoots by 2 % (the back-EMF extrapolated half a sample ahead misses the jump of omega'
    at the load step); with m > 0 the band's margin m covers that.
    """
    p, loop, tr = _run(m, 7.0)
    i = tr.signals['i_q_a']
    e = _measured_back_emf(tr)
    controllable = np.abs(e) <= V_LIM - R_S * 7.0  # the band fits within the voltage limit
    peak = np.abs(i[controllable]).max()
    assert peak <= (7.0 * 1.03 if m == 0.0 else 7.0)  # periodic: 7.15 A
    w = tr.signals['speed_rpm'] * math.pi / 30.0
    assert w[-1] < -V_LIM / KT and i[-1] > 19.0  # beyond the link speed, -541 rad/s
    assert tr.meta['drive_tripped'] is False and tr.meta['current_limited_samples'] > 1000


def test_the_shipped_hardware_scenario_limit_cuts_the_periodic_speed_step():
    """config/simplefoc.yaml at m = 0: the 500 -> 1200 rpm step drew 9.2 A of a 7 A motor."""
    light = {'load_torque_nm': [0.0, 0.09]}
    _, _, free = _run(0.0, 0.0, **light)
    _, loop, tr = _run(0.0, 7.0, **light)
    assert np.abs(free.signals['i_q_a']).max() > 9.0
    assert np.abs(tr.signals['i_q_a']).max() <= 7.0
    assert abs(tr.signals['speed_rpm'][-1] - 1200.0) < 10.0
    shipped = resolve({}, {})  # defaults: off
    assert shipped['current_limit_a'] == 0.0


# ---- the controller node ------------------------------------------------------------------------


def test_the_controller_node_takes_the_limit_from_its_params_file_and_checks_it():
    """Declared from the schema (read at start, unit A); bad values and live m are refused."""
    import os

    from conftest import CONFIG
    from nt_event_control.core.params import specs_for
    from nt_event_control.nodes.controller_node import ControllerNode
    from nt_event_control.nodes.parameters import descriptor
    from nt_event_control.nodes.parameters import StartupError
    from rclpy.parameter import Parameter
    from ros_helpers import RosContext

    d = descriptor(specs_for('pmsm')['current_limit_a'])
    assert d.read_only and '[A]' in d.description and 'SimpleFOC' in d.description
    simplefoc = os.path.join(CONFIG, 'simplefoc.yaml')
    with RosContext(params_file=simplefoc) as ctx:
        node = ControllerNode(context=ctx)
        assert node.params['current_limit_a'] == 7.0
        assert node.ctrl.current_band == pytest.approx(R_S * 7.0)
        change = [Parameter('m', value=2.6), Parameter('m_bar', value=3.0)]
        bad = node.set_parameters_atomically(change)
        assert not bad.successful and "'current_limit_a'" in bad.reason
        assert node.ctrl.trigger.m == 0.2  # unchanged
        ok = node.set_parameters([Parameter('m', value=0.4)])[0]
        assert ok.successful and node.ctrl.trigger.m == 0.4
        node.destroy_node()
    for value in (-1.0, 0.5):
        with RosContext({'current_limit_a': value}, params_file=simplefoc) as ctx:
            with pytest.raises(StartupError) as ei:
                ControllerNode(context=ctx)
        assert str(ei.value).startswith("parameter 'current_limit_a'") and '\n' not in str(
            ei.value
        )
    with RosContext() as ctx:  # pmsm.yaml: off
        node = ControllerNode(context=ctx)
        assert node.params['current_limit_a'] == 0.0 and node.ctrl.current_band is None
        node.destroy_node()
