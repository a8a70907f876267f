# SPDX-FileCopyrightText: 2026 nt_event_control maintainers
# SPDX-License-Identifier: Apache-2.0

"""Identification and design: the model is the plant's, the estimates and the rule hold."""

import math

from nt_event_control.core.design import check_design
from nt_event_control.core.design import design
from nt_event_control.core.identification import continuous_model
from nt_event_control.core.identification import identify
from nt_event_control.core.identification import Record
from nt_event_control.core.identification import segments
from nt_event_control.core.observer import zoh_discretize
from nt_event_control.core.pmsm import PMSMParameters
from nt_event_control.core.pmsm import PMSMPlant
from nt_event_control.simplefoc.identify import ExperimentAborted
from nt_event_control.simplefoc.identify import LimitReached
from nt_event_control.simplefoc.identify import Limits
from nt_event_control.simplefoc.identify import LockedRotor
from nt_event_control.simplefoc.identify import PlantDrive
from nt_event_control.simplefoc.identify import run_experiments
import numpy as np
import pytest


GIMBAL = PMSMParameters(
    pole_pairs=11.0, stator_inductance_h=2.2e-3, stator_resistance_ohm=5.6,
    viscous_damping_nms_per_rad=3.0e-6, rotor_inertia_kgm2=2.5e-5, flux_linkage_wb=0.005,
    bus_voltage_v=24.0, rated_current_a=1.0, rated_speed_rpm=1200.0,
)  # fmt: skip
TRUE = {
    'stator_resistance_ohm': lambda p: p.stator_resistance_ohm,
    'stator_inductance_h': lambda p: p.stator_inductance_h,
    'torque_constant_nm_per_a': lambda p: p.torque_constant,
    'rotor_inertia_kgm2': lambda p: p.rotor_inertia_kgm2,
    'viscous_damping_nms_per_rad': lambda p: p.viscous_damping_nms_per_rad,
}


def limits(pm, speed_rpm=None):
    return Limits(
        pm.rated_current_a, (speed_rpm or pm.rated_speed_rpm) * math.pi / 30, pm.voltage_limit_v
    )


def experiment(pm, fs=2000.0, **plant_kwargs):
    plant = PMSMPlant(pm, 1.0 / fs, **plant_kwargs)
    lim = limits(pm)
    drive = PlantDrive(plant, fs, lim)
    drive.start()
    return run_experiments(drive, lim, log=lambda text: None), drive


def test_the_fitted_model_is_the_plants_discrete_model():
    pm = PMSMParameters()
    dt = 1.0 / 2000.0
    plant = PMSMPlant(pm, dt)
    theta = (pm.stator_resistance_ohm, pm.stator_inductance_h, pm.torque_constant,
             pm.rotor_inertia_kgm2, pm.viscous_damping_nms_per_rad)  # fmt: skip
    phi, gam = zoh_discretize(*continuous_model(theta), dt)
    x = np.array([plant.speed, plant.i_q])
    for k in range(200):
        u = 2.0 if k < 100 else 0.5
        plant.step(u, 0.0)
        x = phi @ x + gam @ np.array([u, 0.0])
        assert plant.speed == pytest.approx(x[0], rel=1e-12, abs=1e-12)
        assert plant.i_q == pytest.approx(x[1], rel=1e-12, abs=1e-12)


def test_segments_start_at_the_first_sample_of_a_new_input_and_skip_the_coast_start():
    u = [1.0] * 10 + [2.0] * 10 + [0.0] * 10
    en = [True] * 20 + [False] * 10
    rec = Record(2000.0, u, [0.1] * 30, [1.0 + k for k in range(30)], en)
    segs = segments(rec)
    assert [(s.start, s.stop, s.kind) for s in segs] == [
        (0, 10, 'drive'), (10, 20, 'drive'), (22, 30, 'coast')
    ]  # fmt: skip


@pytest.mark.parametrize('pm', [PMSMParameters(), GIMBAL], ids=['table1', 'gimbal'])
def test_noise_free_estimates_are_the_truth(pm):
    record, drive = experiment(pm)
    assert not drive.enabled and not drive.plant.enabled  # disabled at the end
    assert np.any(~record.enabled)  # the coast-down ran
    fit = identify(record, pm.pole_pairs)
    assert fit.poor == []
    for name, truth in TRUE.items():
        assert fit.values[name] == pytest.approx(truth(pm), rel=1e-3), name
        assert fit.half_width[name] < 1e-3 * truth(pm), name
    assert fit.values['flux_linkage_wb'] == pytest.approx(pm.flux_linkage_wb, rel=1e-3)
    assert not fit.coulomb_included


def test_with_sensor_noise_table1_is_within_5_percent_and_inside_its_intervals():
    pm = PMSMParameters()
    record, _ = experiment(pm, speed_noise_rad_s=3.0 * math.pi / 30, current_noise_a=0.05)
    fit = identify(record, pm.pole_pairs)
    assert fit.poor == []
    for name, truth in TRUE.items():
        err = abs(fit.values[name] - truth(pm))
        assert err < 0.05 * truth(pm), name
        assert err < 1.5 * fit.half_width[name] + 1e-3 * truth(pm), name


def test_a_given_inductance_is_kept_and_the_rest_fitted():
    pm = PMSMParameters()
    record, _ = experiment(pm, speed_noise_rad_s=3.0 * math.pi / 30, current_noise_a=0.05)
    fit = identify(record, pm.pole_pairs, inductance_h=2.1e-4)  # 5 % off the truth
    assert fit.values['stator_inductance_h'] == pytest.approx(2.1e-4, rel=1e-12)
    assert fit.half_width['stator_inductance_h'] == 0.0
    assert any('L_s given' in n for n in fit.notes)
    for name in ('torque_constant_nm_per_a', 'rotor_inertia_kgm2'):
        assert fit.values[name] == pytest.approx(TRUE[name](pm), rel=0.01), name


def test_a_locked_rotor_is_detected_and_the_drive_stopped():
    pm = PMSMParameters(rotor_inertia_kgm2=1.0e3)  # the rotor effectively cannot turn
    plant = PMSMPlant(pm, 1.0 / 2000.0)
    lim = limits(pm)
    drive = PlantDrive(plant, 2000.0, lim)
    drive.start()
    with pytest.raises(LockedRotor, match='locked'):
        run_experiments(drive, lim, log=lambda text: None)
    assert not plant.enabled
    assert len(drive.data) > 0


def test_a_slowly_turning_rotor_is_braked_at_0_v_then_identified():
    # what the bridge's current-sense pulse at configure leaves on a light rotor (about 100 rpm
    # on this one): 0 V brakes it through R_s within the current limit, then the sequence runs
    record, drive = experiment(GIMBAL, speed_rad_s=100.0 * math.pi / 30)
    assert abs(drive.data.w[0]) > 9.0  # it was turning at the first sample
    fit = identify(record, GIMBAL.pole_pairs)
    assert fit.values['rotor_inertia_kgm2'] == pytest.approx(GIMBAL.rotor_inertia_kgm2, rel=1e-3)


def test_a_rotor_driven_from_outside_is_refused_and_the_drive_stopped():
    # a torque from outside holds the rotor at T R_s / k_t^2 = 176 rpm against the 0 V brake
    plant = PMSMPlant(GIMBAL, 1.0 / 2000.0, speed_rad_s=18.4, load_schedule=lambda t: -0.01)
    lim = limits(GIMBAL)
    drive = PlantDrive(plant, 2000.0, lim)
    drive.start()
    with pytest.raises(ExperimentAborted, match=r'the rotor turns at 17\d rpm after .* s at 0 V'):
        run_experiments(drive, lim, log=lambda text: None)
    assert not plant.enabled


def test_a_rotor_too_fast_to_brake_within_the_limit_stops_at_the_limit():
    # 0 V at 1150 rpm would draw k_t w / R_s = 1.18 A of the gimbal motor's 1 A: the limit stops it
    plant = PMSMPlant(GIMBAL, 1.0 / 2000.0, speed_rad_s=1150.0 * math.pi / 30)
    lim = limits(GIMBAL)
    drive = PlantDrive(plant, 2000.0, lim)
    drive.start()
    with pytest.raises(LimitReached, match='current limit'):
        run_experiments(drive, lim, log=lambda text: None)
    assert not plant.enabled


def test_a_speed_limit_reached_stops_the_drive_at_once():
    pm = PMSMParameters()
    plant = PMSMPlant(pm, 1.0 / 2000.0)
    lim = limits(pm, speed_rpm=30.0)
    drive = PlantDrive(plant, 2000.0, lim)
    drive.start()
    with pytest.raises(LimitReached, match='speed limit'):
        run_experiments(drive, lim, log=lambda text: None)
    assert not plant.enabled
    assert abs(drive.data.w[-1]) > lim.speed_rad_s  # the sample that passed it was the last


def test_the_rule_gives_the_shipped_design_for_table1():
    d = design(PMSMParameters(), 2000.0)
    p = d.params
    assert p['observer_gains_1'] == [14.0, 5.0, 2.0] and p['observer_bandwidth_1'] == 4500.0
    assert p['observer_gains_2'] == [7.0, 4.0] and p['observer_bandwidth_2'] == 3500.0
    assert (p['high_gain_L'], p['gain_K']) == (3.0, [2.5, 3.0])
    assert (p['epsilon'], p['m'], p['m_bar'], p['current_limit_a']) == (300.0, 0.2, 1.2, 7.0)
    assert d.m_grid == [0.0, 0.1, 0.2, 0.3, 0.4, 0.6, 0.8]
    assert 'satisfies eq. (15)' in d.p_check
    assert d.sampled_loop_radius < 1.0
    assert d.voltage_limit_v == pytest.approx(24.0 / math.sqrt(3.0))


def test_the_sampled_loop_check_finds_the_shipped_gains_unstable_at_1_khz():
    pm = PMSMParameters()
    params = dict(design(pm, 2000.0).params)
    params['sample_rate_hz'] = 1000.0  # the config comment: stable down to 2 kHz, not at 1 kHz
    radius, _ = check_design(pm, params)
    assert radius > 1.0
    slow = design(pm, 1000.0)  # the rule scales the bandwidths with the rate
    assert slow.params['observer_bandwidth_1'] == 2250.0 and slow.sampled_loop_radius < 1.0
