# SPDX-FileCopyrightText: 2026 nt_event_control maintainers
# SPDX-License-Identifier: Apache-2.0

"""P and eq. (15); the control law (11) in transmitted units, and in matrix form."""

import math

from nt_event_control.core.control_law import NonRecursiveLaw
from nt_event_control.core.errors import ParameterError
from nt_event_control.core.lyapunov import check_p
from nt_event_control.core.lyapunov import companion_matrix
from nt_event_control.core.lyapunov import lyapunov_p
import numpy as np
import pytest


@pytest.mark.parametrize('k', [[2.5, 3.0], [6.0, 8.0, 8.0], [1.0, 4.0, 6.0, 4.0]])
def test_default_p_solves_eq15(k):
    p = lyapunov_p(k)
    a = companion_matrix(k)
    assert np.allclose(a.T @ p + p @ a, -np.eye(len(k)), atol=1e-9)
    chk = check_p(p, k)
    assert chk.positive_definite and chk.eq15_holds


def test_papers_pmsm_p_is_accepted_but_fails_eq15_and_says_so():
    chk = check_p(np.array([[200.0, 0.5], [0.5, 200.0]]), [2.5, 3.0])
    assert chk.positive_definite and not chk.eq15_holds
    assert 'does NOT satisfy eq. (15)' in chk.report()


def test_papers_robot_arm_p_as_extracted_is_rejected_as_indefinite():
    with pytest.raises(ParameterError, match='positive definite'):
        NonRecursiveLaw(3.0, [6.0, 8.0, 8.0], [6, 2, 4, 2, 2, 4, 4, 4, 2], 0.1, 0.5, 1.0, 1.0)


@pytest.mark.parametrize(
    'kwargs,name,rule',
    [
        ({'K': [2.5, -3.0]}, 'gain_K', 'not Hurwitz'),
        ({'L': 0.5}, 'high_gain_L', '>= 1'),
        ({'epsilon': 0.0}, 'epsilon', '> 0'),
        ({'m': 0.4, 'm_bar': 0.4}, 'm_bar', '> m'),
        ({'P': [1.0, 0.2, 0.3, 1.0]}, 'lyapunov_P', 'symmetric'),
        ({'P': [1.0, 2.0, 2.0, 1.0]}, 'lyapunov_P', 'positive definite'),
        ({'P': [1.0, 0.0, 0.0]}, 'lyapunov_P', 'needs 4'),
    ],
)
def test_bad_law_parameters(kwargs, name, rule):
    args = {
        'L': 3.0,
        'K': [2.5, 3.0],
        'P': None,
        'epsilon': 0.3,
        'm': 0.2,
        'm_bar': 0.3,
        'input_gain': -1.8e7,
    }
    args.update(kwargs)
    with pytest.raises(ParameterError) as ei:
        NonRecursiveLaw(**args)
    assert f"'{name}'" in str(ei.value) and rule in str(ei.value)


def test_law_value_matches_eq11_written_out():
    L, K, eps, mbar, b = 3.0, [6.0, 8.0, 8.0], 0.1, 1.0, 2.0
    law = NonRecursiveLaw(L, K, None, eps, 0.5, mbar, b)
    x = [0.3, -0.2, 0.5]
    xs = [0.1, 0.1, -0.4, 2.0]
    eta = np.array([(x[i] - xs[i]) / L**i for i in range(3)])
    pb = law.P[:, 2]
    w_u = -(L**3) * np.dot(K, eta) + xs[3] - abs(b) * mbar * math.tanh(eta @ pb / (eps * L**2))
    assert law.w(x, xs) == pytest.approx(w_u / b, rel=1e-12)
    assert law.eta(x, xs) == pytest.approx(list(eta))


def test_thresholds_are_in_transmitted_units():
    """With b = -1.8e7 (PMSM), m_bar in volts: compensation moves w/b by at most m_bar volts."""
    law = NonRecursiveLaw(3.0, [2.5, 3.0], None, 0.3, 0.2, 0.3, -1.8e7)
    law0 = NonRecursiveLaw(3.0, [2.5, 3.0], None, 0.3, 0.0, 0.0, -1.8e7)
    x, xs = [50.0, 1e4], [0.0, 0.0, 0.0]
    assert abs(law.w(x, xs) - law0.w(x, xs)) == pytest.approx(0.3, rel=1e-6)


@pytest.mark.parametrize('compiled', [False, True])
def test_pmsm_controller_candidate_is_eq11_in_matrix_form(compiled):
    """The controller's w on a PMSM sample: eqs. (9)-(11) as matrices (equations.md, sec. 6)."""
    from conftest import load
    from nt_event_control.core.build import build_controller
    from nt_event_control.core.build import build_model
    from nt_event_control.core.build import pmsm_parameters

    p = load('pmsm.yaml')
    pm = pmsm_parameters(p)
    ctrl = build_controller(p, build_model(p), compiled=compiled)
    assert ctrl.compiled is compiled
    kt, j, ls, r, bv = (
        pm.torque_constant,
        pm.rotor_inertia_kgm2,
        pm.stator_inductance_h,
        pm.stator_resistance_ohm,
        pm.viscous_damping_nms_per_rad,
    )
    b = pm.input_gain
    n, L, eps, mbar = 2, p['high_gain_L'], p['epsilon'], p['m_bar']
    K = np.array(p['gain_K'])
    P = ctrl.law.P
    D = np.diag([L**i for i in range(n)])  # eta = D^-1 (x - x*), eq. (10)
    B = np.array([0.0, 1.0])
    rng = np.random.default_rng(11)
    checked = 0
    for k in range(200):
        w_ref = float(rng.uniform(50.0, 160.0))
        x = np.array([rng.uniform(-2.0, 2.0), rng.uniform(-2e3, 2e3)])
        z12, z13, z22 = rng.uniform(-500.0, 500.0, 3)
        # eq. (9), the PMSM's steady states (equations.md section 6)
        xs2 = -z12
        f2 = (-(kt**2) * 0.0 - r * j * xs2 + (kt**2 + r * bv) * w_ref) / (j * ls)
        xstar = np.array([0.0, xs2])
        xs3 = -z13 - f2 - z22
        eta = np.linalg.solve(D, x - xstar)
        arg = eta @ P @ B / (eps * L ** (n - 1))
        w_u = -(L**n) * K @ eta + xs3 - abs(b) * mbar * math.tanh(arg)
        dec = ctrl.step(k * 5e-5, tuple(x), (0.0, 0.0, 0.0), (z12, z13, z22), (w_ref,))
        if dec.saturated:
            continue
        checked += 1
        assert dec.w == pytest.approx(w_u / b, rel=1e-9, abs=1e-9)
    assert checked > 50
