# SPDX-FileCopyrightText: 2026 nt_event_control maintainers
# SPDX-License-Identifier: Apache-2.0

"""
The simulated PMSM against an independent integration of its dq model (paper eq. 30).

The plant advances by the exact zero-order-hold step of :func:`.kernels.pmsm_plant_step`; here
scipy's ``solve_ivp`` integrates J omega' = n_p psi_f i_q - B omega - T_L,
L_s i_q' = -R_s i_q - n_p psi_f omega + u_q, theta' = omega with the inputs held per sample.
"""

from conftest import load
from nt_event_control.core.build import pmsm_parameters
from nt_event_control.core.compiled.attach import attach
from nt_event_control.core.pmsm import PMSMPlant
import numpy as np
import pytest
from scipy.integrate import solve_ivp


def dq_model(pm, u_q, t_l):
    kt, j, ls, r, b = (
        pm.torque_constant,
        pm.rotor_inertia_kgm2,
        pm.stator_inductance_h,
        pm.stator_resistance_ohm,
        pm.viscous_damping_nms_per_rad,
    )

    def rhs(_t, s):
        w, i, _ = s
        return [(kt * i - b * w - t_l) / j, (-r * i - kt * w + u_q) / ls, w]

    return rhs


@pytest.mark.parametrize('compiled', [False, True])
def test_plant_step_equals_the_integrated_dq_model(compiled):
    pm = pmsm_parameters(load('pmsm.yaml'))
    fs = 20000.0
    plant = attach(PMSMPlant(pm, 1 / fs, 100.0, 0.0), compiled)
    assert plant.compiled is compiled
    rng = np.random.default_rng(3)
    inputs = [(float(rng.uniform(-10, 10)), float(rng.uniform(-0.3, 0.3))) for _ in range(400)]
    s = [plant.speed, plant.i_q, plant.theta]
    worst = 0.0
    for u_q, t_l in inputs:  # |u_q| below V_dc / sqrt(3): no clipping
        applied = plant.step(u_q, t_l)
        assert applied == u_q
        sol = solve_ivp(dq_model(pm, u_q, t_l), (0.0, 1 / fs), s, rtol=1e-11, atol=1e-12)
        s = list(sol.y[:, -1])
        got = [plant.speed, plant.i_q, plant.theta]
        scale = [max(1.0, abs(v)) for v in s]
        worst = max(worst, max(abs(a - b) / c for a, b, c in zip(got, s, scale)))
    assert worst < 1e-8, worst  # the ZOH step is exact; solve_ivp's tolerance is the bound
    assert plant.voltage_clipped == 0


def test_plant_clips_to_the_voltage_limit_and_counts_it():
    pm = pmsm_parameters(load('pmsm.yaml'))
    plant = PMSMPlant(pm, 5e-5, 0.0, 0.0)
    lim = pm.voltage_limit_v
    assert plant.step(100.0, 0.0) == lim and plant.step(-100.0, 0.0) == -lim
    assert plant.voltage_clipped == 2
