# SPDX-FileCopyrightText: 2026 nt_event_control maintainers
# SPDX-License-Identifier: Apache-2.0

"""Reproduction of the paper's claims on the shipped configurations (slow: full scenarios)."""

from conftest import load
from nt_event_control.core.metrics import summarize
from nt_event_control.core.simulator import simulate
import numpy as np
import pytest


def _run(cfg, **ov):
    p = load(cfg, **ov)
    tr = simulate(p)
    return tr, summarize(tr, p['metrics_transient_s'], p.get('metrics_recovery_band_rpm', 5.0))


@pytest.fixture(scope='module')
def arm_runs():
    return {
        'proposed': _run('robot_arm.yaml'),
        'baseline': _run('robot_arm.yaml', controller_type='baseline'),
        'periodic': _run('robot_arm.yaml', m=0.0, m_bar=0.0),
    }


def test_robot_arm_bounded_tracking_and_no_zeno(arm_runs):
    tr, m = arm_runs['proposed']
    assert np.all(np.isfinite(tr.x))
    assert m['max_abs_error'] < 0.05  # rad, after the 2 s transient
    assert m['min_inter_event_s'] >= tr.meta['dt'] - 1e-12  # at least one sample apart


def test_robot_arm_far_fewer_updates_than_periodic(arm_runs):
    _, m = arm_runs['proposed']
    _, mp = arm_runs['periodic']
    assert mp['triggers'] == mp['samples']
    assert m['triggers'] < 0.05 * mp['triggers']


def test_robot_arm_fewer_updates_and_less_energy_than_baseline(arm_runs):
    _, m = arm_runs['proposed']
    _, mb = arm_runs['baseline']
    assert m['triggers'] < mb['triggers']
    assert m['control_energy'] < mb['control_energy']
    assert m['iae'] < mb['iae']


@pytest.fixture(scope='module')
def pmsm_sweep():
    return {m: _run('pmsm.yaml', m=m)[1] for m in (0.0, 0.2, 0.4, 0.8)}


def test_pmsm_updates_fall_as_m_grows_with_diminishing_returns(pmsm_sweep):
    trig = [pmsm_sweep[m]['triggers'] for m in (0.0, 0.2, 0.4, 0.8)]
    assert trig[0] == pmsm_sweep[0.0]['samples']  # m = 0 is periodic
    assert trig[0] > trig[1] > trig[2] > trig[3]
    falls = [trig[i] - trig[i + 1] for i in range(3)]
    assert falls[2] < falls[1] < falls[0]  # the fall from 0.4 to 0.8 is the smallest


def test_pmsm_performance_worsens_as_m_grows(pmsm_sweep):
    rms = [pmsm_sweep[m]['speed_error_rms_rpm'] for m in (0.0, 0.2, 0.4, 0.8)]
    assert rms[0] < rms[1] < rms[2] < rms[3]
    # the dip below the reference after the load step is larger at m = 0.8 than periodic;
    # between 0 and 0.4 it is flat within a few percent (README: not a monotone trend here)
    assert pmsm_sweep[0.8]['speed_dip_rpm'] > 1.05 * pmsm_sweep[0.0]['speed_dip_rpm']
    for m in (0.0, 0.2, 0.4, 0.8):
        assert pmsm_sweep[m]['max_abs_i_q_a'] < 60.0 and np.isfinite(pmsm_sweep[m]['iae'])


def test_pmsm_literal_paper_settings_chatter():
    """
    Check that the paper's literal PMSM settings chatter (a documented negative result).

    Documented negative result: the printed P and epsilon fire on a large share of samples
    whatever m is (the tanh acts as a relay of amplitude m_bar > m).
    """
    trig = [_run('pmsm_paper_literal.yaml', m=m)[1]['triggers'] for m in (0.2, 0.8)]
    assert min(trig) > 0.5 * 240001
    assert abs(trig[0] - trig[1]) < 0.15 * trig[0]
