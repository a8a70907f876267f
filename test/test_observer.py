# SPDX-FileCopyrightText: 2026 nt_event_control maintainers
# SPDX-License-Identifier: Apache-2.0

"""
Observer (eq. 4).

ZOH form matches a fine-step reference and converges on a known disturbance.
"""

import math

from nt_event_control.core.errors import ParameterError
from nt_event_control.core.observer import ChannelObserver
from nt_event_control.core.observer import observer_matrices
from nt_event_control.core.observer import ObserverBank
from nt_event_control.core.pmsm import PMSMParameters
from nt_event_control.core.robot_arm import robot_arm_model
import numpy as np
import pytest
from scipy.integrate import solve_ivp


def test_zoh_matches_fine_step_integration_with_held_inputs():
    gains, ell, dt = [14.0, 5.0, 2.0], 4500.0, 5e-5
    obs = ChannelObserver(1, 2, gains, ell, dt)
    obs.reset(0.3)
    a, b = observer_matrices(gains, ell)
    z = np.array(obs.z)
    rng = np.random.default_rng(1)
    for _ in range(20):
        v, x = rng.normal(size=2) * [100.0, 1.0]
        sol = solve_ivp(
            lambda t, s: a @ s + b @ [v, x], (0, dt), z, method='Radau', rtol=1e-12, atol=1e-12
        )
        z = sol.y[:, -1]
        obs.step(v, x)
        assert np.allclose(obs.z, z, rtol=1e-7, atol=1e-7 * np.abs(z).max())


def test_forward_euler_would_be_unstable_but_zoh_is_stable_at_20khz():
    gains, ell, dt = [14.0, 5.0, 2.0], 4500.0, 5e-5
    a, _ = observer_matrices(gains, ell)
    assert np.max(np.abs(np.linalg.eigvals(np.eye(3) + a * dt))) > 1.0  # Euler diverges
    obs = ChannelObserver(1, 2, gains, ell, dt)
    assert np.max(np.abs(np.linalg.eigvals(obs.ad))) < 1.0


def test_observer_converges_on_known_disturbance_pmsm_channel_1():
    """
    Check that the observer converges on a known disturbance (PMSM, channel 1).

    x1' = x2 - (B/J) x1 + d1 with d1 = T_L/J constant, at a steady state the loop holds
    (x2 = -d1 + (B/J) x1, so x1 is constant and the held-input assumption is exact):
    z_1_2 -> d1 and z_1_3 -> 0 from a zero initial estimate.
    """
    p = PMSMParameters()
    dt = 5e-5
    obs = ChannelObserver(1, 2, [14.0, 5.0, 2.0], 4500.0, dt)
    d1 = 0.5 / p.rotor_inertia_kgm2
    k = p.viscous_damping_nms_per_rad / p.rotor_inertia_kgm2
    x1 = 3.0
    x2 = -d1 + k * x1
    obs.reset(x1)
    for _ in range(2000):  # 100 ms
        obs.step(x2 - k * x1, x1)
    assert obs.estimates[0] == pytest.approx(d1, rel=1e-8)
    assert abs(obs.estimates[1]) < 1e-6 * d1


def test_observer_estimate_stays_close_while_the_state_ramps():
    """
    Check that the observer estimate stays close while the state ramps.

    Open loop, x1 ramping at ~7e4 rad/s^2 (held-input assumption violated within a
    sample): the estimate of d1 stays within 3 % -- the ZOH lag, documented.
    """
    p = PMSMParameters()
    dt = 5e-5
    obs = ChannelObserver(1, 2, [14.0, 5.0, 2.0], 4500.0, dt)
    d1 = 0.5 / p.rotor_inertia_kgm2
    x1, x2 = 0.0, 1000.0
    obs.reset(x1)
    k = -p.viscous_damping_nms_per_rad / p.rotor_inertia_kgm2
    for _ in range(2000):
        obs.step(x2 + k * x1, x1)
        e = math.exp(k * dt)
        x1 = x1 * e + (x2 + d1) * (e - 1.0) / k
    assert obs.estimates[0] == pytest.approx(d1, rel=0.03)


def test_observer_tracks_sinusoidal_disturbance_and_its_derivative():
    dt = 1e-3
    obs = ChannelObserver(2, 3, [12.0, 25.0, 10.0], 3.0, dt)
    # channel x' = v + d(t) with v = 0: x = integral of d
    x, t = 0.0, 0.0
    obs.reset(x)
    errs = []
    for k in range(20000):
        obs.step(0.0, x)
        # integrate x' = 2 + 0.5 cos t exactly over one step
        x += 2.0 * dt + 0.5 * (math.sin(t + dt) - math.sin(t))
        t += dt
        if t > 15:
            errs.append(
                (obs.estimates[0] - (2 + 0.5 * math.cos(t)), obs.estimates[1] + 0.5 * math.sin(t))
            )
    errs = np.abs(np.array(errs))
    assert errs[:, 0].max() < 0.2  # bounded estimation error (practical observer, l = 3)
    assert errs[:, 1].max() < 0.5


def test_bank_layout_and_labels():
    bank = ObserverBank(robot_arm_model(), {2: [12, 25, 10], 3: [20, 12]}, {2: 3.0, 3: 2.0}, 1e-3)
    assert bank.labels() == ['z_2_2', 'z_2_3', 'z_3_2']
    bank.reset([1.0, 2.0, 3.0])
    assert bank.estimates == [0.0, 0.0, 0.0]


@pytest.mark.parametrize(
    'gains,bw,msg',
    [
        ([1.0, -1.0, 2.0], 10.0, 'not Hurwitz'),
        ([14.0, 5.0], 10.0, 'needs exactly 3'),
        ([14.0, 5.0, 2.0], 0.5, '>= 1'),
        ([14.0, 5.0, 2.0], -3.0, '> 0'),
        ([14.0, float('nan'), 2.0], 10.0, 'finite'),
    ],
)
def test_bad_observer_parameters_raise_with_name(gains, bw, msg):
    with pytest.raises(ParameterError) as ei:
        ChannelObserver(1, 2, gains, bw, 5e-5)
    assert 'observer_' in str(ei.value) and msg in str(ei.value)
