# SPDX-FileCopyrightText: 2026 nt_event_control maintainers
# SPDX-License-Identifier: Apache-2.0

"""Steady-state estimates (eqs. 8-9) derived symbolically equal the hand-derived forms."""

import math

from nt_event_control.core.model import StrictFeedbackModel
from nt_event_control.core.pmsm import PMSMParameters
from nt_event_control.core.robot_arm import robot_arm_model
from nt_event_control.core.steady_state import SteadyState
import pytest
import sympy as sp


def test_robot_arm_matches_equations_md():
    ss = SteadyState(robot_arm_model())
    yr = [0.7, -0.3, 0.2, 0.9]  # y_r, y_r', y_r'', y_r'''
    z22, z23, z32 = 1.3, -0.4, 0.25  # estimates of d_2, d_2', d_3
    x = ss.values(yr, [z22, z23, z32])
    x2 = yr[1]
    x3 = yr[2] + yr[1] + 10 * math.sin(yr[0]) - z22
    x4 = yr[3] + yr[2] + 10 * math.cos(yr[0]) * yr[1] - z23 + 0.2 * x2 + x3 - z32
    assert x == pytest.approx([yr[0], x2, x3, x4], rel=1e-12)


def test_pmsm_matches_equations_md():
    p = PMSMParameters()
    ss = SteadyState(p.model())
    j, ls, rs, b, c = (
        p.rotor_inertia_kgm2,
        p.stator_inductance_h,
        p.stator_resistance_ohm,
        p.viscous_damping_nms_per_rad,
        p.torque_constant**2,
    )
    z12, z13, z22 = 7.0e4, -3.0e3, 250.0
    w_ref = 157.0
    x = ss.values([0.0, 0.0, 0.0], [z12, z13, z22], [w_ref])
    x2s = -z12

    def f(x1, x2):
        return (-c * x1 - rs * j * x2 + (c + rs * b) * w_ref) / (j * ls)

    assert x[0] == 0.0
    assert x[1] == pytest.approx(x2s, rel=1e-12)
    assert x[2] == pytest.approx(-z13 - f(0.0, x2s) - z22, rel=1e-12)


def test_general_fourth_order_derivation_by_independent_recursion():
    """N = 4 with nonlinear f: compare with a direct sympy implementation of eq. (8)."""
    x1, x2, x3, x4 = sp.symbols('x1 x2 x3 x4', real=True)
    f = [x1**2, sp.sin(x1) * x2, x3 * x1, sp.cos(x4)]
    model = StrictFeedbackModel(name='t', f=f, disturbed=[True, False, True, False])
    ss = SteadyState(model)
    t = sp.Symbol('t')
    yr = sp.sin(2 * t)
    d1 = sp.exp(-t) * 3
    d3 = sp.cos(t)
    s = [yr]
    dist = {1: d1, 3: d3}
    xs = [x1, x2, x3, x4]
    for i in range(2, 6):
        fi = f[i - 2].subs({xs[k]: s[k] for k in range(i - 1)})
        s.append(sp.diff(s[-1], t) - fi - dist.get(i - 1, 0))
    t0 = 0.37
    want = [float(e.subs(t, t0)) for e in s]
    yr_d = [float(sp.diff(yr, t, k).subs(t, t0)) for k in range(5)]
    est = [float(sp.diff(d1, t, k).subs(t, t0)) for k in range(4)] + [
        float(sp.diff(d3, t, k).subs(t, t0)) for k in range(2)
    ]
    assert ss.values(yr_d, est) == pytest.approx(want, rel=1e-10)


def test_estimate_labels_match_the_observer_bank_layout():
    from nt_event_control.core.observer import ObserverBank

    for model, gains, bws in [
        (PMSMParameters().model(), {1: [14, 5, 2], 2: [7, 4]}, {1: 4500.0, 2: 3500.0}),
        (robot_arm_model(), {2: [12, 25, 10], 3: [20, 12]}, {2: 3.0, 3: 2.0}),
    ]:
        bank = ObserverBank(model, gains, bws, 1e-4)
        assert SteadyState(model).estimate_labels() == bank.labels()
