# SPDX-FileCopyrightText: 2026 nt_event_control maintainers
# SPDX-License-Identifier: Apache-2.0

"""
Property-based tests (hypothesis) of the numerical core.

* Random valid parameter sets: the law of eq. (11) gives finite values that match a
  direct evaluation of eq. (11), saturation holds |w| <= u_limit, and the trigger of
  eq. (12) fires exactly when it should and holds u in between.
* Random valid observers (eq. 4): the ZOH matrix is a contraction in spectrum, the
  continuous equilibrium is the discrete fixed point, and outputs stay finite.
* Random invalid parameter sets, directly and through ``resolve`` + ``build_loop``
  with config/pmsm.yaml: exactly one ParameterError, one line, naming the parameter.
"""

import copy
import functools
import math
import os

from conftest import CONFIG
from conftest import load
from hypothesis import assume
from hypothesis import event
from hypothesis import given
from hypothesis import HealthCheck
from hypothesis import settings
from hypothesis import strategies as st
from nt_event_control.core.compiled import jit
from nt_event_control.core.compiled.attach import attach
from nt_event_control.core.control_law import NonRecursiveLaw
from nt_event_control.core.controller import EventTriggeredController
from nt_event_control.core.errors import ParameterError
from nt_event_control.core.lyapunov import companion_matrix
from nt_event_control.core.model import StrictFeedbackModel
from nt_event_control.core.observer import ChannelObserver
from nt_event_control.core.params import FLOAT
from nt_event_control.core.params import FLOATS
from nt_event_control.core.params import INT
from nt_event_control.core.params import NODE_SECTIONS
from nt_event_control.core.params import read_params_file
from nt_event_control.core.params import resolve
from nt_event_control.core.params import SHARED
from nt_event_control.core.params import specs_for
from nt_event_control.core.params import STR
from nt_event_control.core.simulator import build_loop
from nt_event_control.core.steady_state import SteadyState
from nt_event_control.core.trigger import FixedThresholdTrigger
import numpy as np
import pytest


PROPS = {'deadline': None, 'suppress_health_check': [HealthCheck.too_slow]}
PMSM_SECTIONS = read_params_file(os.path.join(CONFIG, 'pmsm.yaml'))
PMSM_SPECS = specs_for('pmsm')
NON_FINITE = st.sampled_from([math.nan, math.inf, -math.inf])


# ---------------------------------------------------------------- strategies


def log_floats(lo, hi):
    """10**e with e uniform-ish in [lo, hi]: covers every magnitude in between."""
    return st.floats(lo, hi).map(lambda e: 10.0**e)


@st.composite
def monic_poly(draw, order, unstable=False):
    """
    [c_1..c_r] of s^r + c_1 s^(r-1) + ... + c_r from random roots (closed under conjugation).

    Stable: every real part in [-8, -0.2].  Unstable: one root (and its conjugate) moved to
    real part in [0.05, 8], so the polynomial is clearly not Hurwitz.
    """
    roots = []
    while len(roots) < order:
        re = -draw(st.floats(0.2, 8.0))
        if order - len(roots) >= 2 and draw(st.booleans()):
            im = draw(st.floats(0.05, 8.0))
            roots += [complex(re, im), complex(re, -im)]
        else:
            roots.append(complex(re, 0.0))
    if unstable:
        pick = roots[draw(st.integers(0, order - 1))]
        moved = draw(st.floats(0.05, 8.0))
        roots = [
            complex(moved, r.imag) if (r.real, abs(r.imag)) == (pick.real, abs(pick.imag)) else r
            for r in roots
        ]
    return [float(c) for c in np.poly(roots).real[1:]]


@st.composite
def negative_coefficient_poly(draw, order):
    """Draw a monic polynomial with one coefficient < 0: never Hurwitz (all must be > 0)."""
    c = draw(monic_poly(order))
    c[draw(st.integers(0, order - 1))] = -draw(st.floats(0.1, 10.0))
    return c


def non_hurwitz_poly(order):
    return st.one_of(monic_poly(order, unstable=True), negative_coefficient_poly(order))


def k_from_poly(c):
    """
    Return NonRecursiveLaw's K = [k_1..k_n] for s^n + k_n s^(n-1) + ... + k_1.

    The polynomial is given as [c_1..c_n], high to low.
    """
    return c[::-1]


@st.composite
def orthogonal(draw, n):
    a = np.array(draw(st.lists(st.floats(-1.0, 1.0), min_size=n * n, max_size=n * n))).reshape(
        n, n
    )
    q, _ = np.linalg.qr(a + 3.0 * np.eye(n))  # + 3 I: never singular
    return q


@st.composite
def symmetric_with_eigs(draw, eigs):
    q = draw(orthogonal(len(eigs)))
    p = q @ np.diag(eigs) @ q.T
    return 0.5 * (p + p.T)  # exactly symmetric


def _not_a_float(s):
    try:
        float(s)
    except (TypeError, ValueError):
        return True
    return False


NOT_A_NUMBER = st.one_of(
    st.booleans(),
    st.none(),
    st.text(max_size=6).filter(_not_a_float),
    st.lists(st.floats(-1.0, 1.0), max_size=2),
)


def f_options(i):
    """
    Known f_i of eq. (1) in x1..xi: zero, linear and bilinear terms.

    They are cheap to derive for n <= 4.
    """
    opts = ['0', f'x{i}', f'-0.5*x{i}', '2*x1**2', '-x1**2']
    if i > 1:
        opts += [f'x{i - 1}', f'0.5*x1*x{i}', f'-x1*x{i}']
    return opts


def vec(size, bound):
    return st.lists(st.floats(-bound, bound), min_size=size, max_size=size)


@st.composite
def valid_setups(draw):
    n = draw(st.integers(1, 4))
    kind = draw(st.sampled_from(['plain', 'm_zero', 'event', 'event']))
    if kind == 'plain':  # the plain non-recursive controller, Remark 5
        m = m_bar = 0.0
    elif kind == 'm_zero':  # periodic trigger with tanh compensation
        m, m_bar = 0.0, draw(log_floats(-3, 2))
    else:
        m = draw(log_floats(-4, 1))
        m_bar = m + draw(log_floats(-3, 2))
        assume(m_bar > m)
    disturbed = tuple(draw(st.booleans()) for _ in range(n))
    n_est = sum(n - i + 1 for i in range(1, n + 1) if disturbed[i - 1])
    new = st.tuples(st.just('new'), vec(n, 1e3), vec(n + 1, 1e2), vec(n_est, 1e2))
    later = st.sampled_from(['new', 'repeat', 'nudge', 'nudge', 'reset']).flatmap(
        lambda a: {
            'new': new,
            'repeat': st.just(('repeat',)),
            'reset': st.just(('reset',)),
            'nudge': st.tuples(st.just('nudge'), st.one_of(vec(n, 1e-3), vec(n, 1e-9))),
        }[a]
    )
    return {
        'n': n,
        'K': k_from_poly(draw(monic_poly(n))),
        'L': draw(st.floats(1.0, 10.0)),
        'epsilon': draw(log_floats(-4, 4)),
        'm': m,
        'm_bar': m_bar,
        'b': draw(st.sampled_from([-1.0, 1.0])) * draw(log_floats(-6, 8)),
        'u_limit': draw(st.none() | log_floats(-3, 3)),
        'f': tuple(draw(st.sampled_from(f_options(i))) for i in range(1, n + 1)),
        'disturbed': disturbed,
        'samples': [draw(new)] + draw(st.lists(later, min_size=3, max_size=24)),
    }


@functools.lru_cache(maxsize=None)
def steady_state(f, disturbed):
    """
    Derive the steady state of eq. (8) for f and the disturbed flags (cached).

    The sympy derivation of eq. (8) is the slow part; it depends on f and the disturbed flags only.
    """
    return SteadyState(StrictFeedbackModel(name='prop', f=list(f), disturbed=list(disturbed)))


def eq11(law, x, xstar):
    """
    W / b of eq. (11) evaluated directly from eta, and the size of its terms.

    The size is for a tolerance.
    """
    n, L, K, P, b = law.n, law.L, np.asarray(law.K), law.P, law.b
    eta = np.array([(x[i] - xstar[i]) / L**i for i in range(n)])
    arg = float(eta @ P[:, n - 1]) / (law.epsilon * L ** (n - 1))
    w = -(L**n) * float(K @ eta) + xstar[n] - abs(b) * law.m_bar * math.tanh(arg)
    size = (
        L**n * float(np.abs(K) @ np.abs(eta))
        + abs(xstar[n])
        + abs(b)
        * law.m_bar
        * (1.0 + float(np.abs(eta) @ np.abs(P[:, n - 1])) / (law.epsilon * L ** (n - 1)))
    )
    return w / b, size / abs(b)


def expect_parameter_error(fn, name, *keywords):
    """
    Check that fn() raises exactly ParameterError, one line, 'parameter '<name>': ...'.

    With one of keywords.
    """
    try:
        fn()
    except Exception as exc:  # noqa: BLE001 - any other type is what this checks against
        assert type(exc) is ParameterError, (
            f'expected ParameterError for {name!r}, got {type(exc).__name__}: {exc}'
        )
        msg = str(exc)
        assert msg.startswith(f"parameter '{name}': "), msg
        assert (
            exc.name == name and len(msg.splitlines()) == 1 and '\n' not in msg and '\r' not in msg
        ), msg
        assert not keywords or any(k in exc.rule for k in keywords), (keywords, msg)
        return exc
    raise AssertionError(f'no error; expected ParameterError for {name!r}')


# ---------------------------------------------------------------- valid parameters


@settings(max_examples=150, **PROPS)
@given(valid_setups())
def test_valid_parameters_give_finite_w_and_the_trigger_semantics_of_eq12(s):
    n = s['n']
    model = StrictFeedbackModel(
        name='prop',
        f=list(s['f']),
        disturbed=list(s['disturbed']),
        input_gain=s['b'],
        u_limit=s['u_limit'],
    )
    law = NonRecursiveLaw(
        L=s['L'],
        K=s['K'],
        P=None,
        epsilon=s['epsilon'],
        m=s['m'],
        m_bar=s['m_bar'],
        input_gain=model.input_gain,
    )
    # the default P solves eq. (15) with equality: symmetric positive definite, A^T P + P A = -I
    assert law.p_source == 'lyapunov' and law.p_check.positive_definite
    a = companion_matrix(s['K'])
    resid = np.abs(a.T @ law.P + law.P @ a + np.eye(n)).max()
    assert resid <= 1e-8 * (1.0 + np.abs(a).max() * np.abs(law.P).max()), resid
    ctrl = EventTriggeredController(
        steady_state(s['f'], s['disturbed']),
        law,
        FixedThresholdTrigger(s['m']),
        model.u_limit,
    )  # plain Python: every example is a new model; the compiled path: the test below
    limit = model.u_limit
    u_prev, fired, clipped = None, 0, 0
    x = yr = est = None
    for k, sample in enumerate(s['samples']):
        if sample[0] == 'new':
            _, x, yr, est = sample
        elif sample[0] == 'nudge':
            x = [xi + d for xi, d in zip(x, sample[1])]
        elif sample[0] == 'reset':  # same inputs, but the held value is forgotten
            ctrl.reset()
            u_prev, fired, clipped = None, 0, 0
        dec = ctrl.step(1e-3 * k, x, yr, est)
        xstar = ctrl.last_xstar
        assert len(xstar) == n + 1 and all(math.isfinite(v) for v in xstar), xstar
        w_raw = law.w(x, xstar)
        assert math.isfinite(w_raw)
        ref, size = eq11(law, x, xstar)
        assert abs(w_raw - ref) <= 1e-9 * size + 1e-300, (w_raw, ref, size)
        # saturation
        want_w = w_raw if limit is None else min(max(w_raw, -limit), limit)
        assert dec.w == want_w and dec.saturated == (limit is not None and abs(w_raw) > limit)
        assert math.isfinite(dec.w) and math.isfinite(dec.u)
        if limit is not None:
            assert abs(dec.w) <= limit and abs(dec.u) <= limit
        # eq. (12): first sample (after a reset) fires; m = 0 always fires; else iff |w - u| > m
        assert dec.fired == (u_prev is None or s['m'] == 0.0 or abs(dec.w - u_prev) > s['m'])
        assert dec.u == (dec.w if dec.fired else u_prev)  # held value changes only at a trigger
        if s['m'] > 0.0:
            assert abs(dec.w - dec.u) <= s['m']
        event('fired' if dec.fired else 'held')
        if dec.saturated:
            event('saturated')
        fired += dec.fired
        clipped += dec.saturated
        assert ctrl.trigger_count == fired and ctrl.saturation_count == clipped
        u_prev = dec.u


@pytest.mark.skipif(not jit.enabled(), reason='numba not available')
@settings(max_examples=6, derandomize=True, **PROPS)
@given(valid_setups())
def test_compiled_controller_equals_reference_on_random_models(s):
    """
    Random models, laws and samples: the compiled step decides as the reference does.

    Few examples, the same ones every run: each is a new model, so a new compilation
    (seconds), which the disk cache then keeps.  Values agree within
    1e-9 of their size; a decision is compared unless the candidate sits within that
    tolerance of the threshold (a last-bit difference may then legitimately decide otherwise).
    """
    model = StrictFeedbackModel(
        name='prop', f=list(s['f']), disturbed=list(s['disturbed']), input_gain=s['b'],
        u_limit=s['u_limit'],
    )  # fmt: skip
    ctrls = []
    for compiled in (False, True):
        law = NonRecursiveLaw(s['L'], s['K'], None, s['epsilon'], s['m'], s['m_bar'], s['b'])
        ss = SteadyState(
            StrictFeedbackModel(name='prop', f=list(s['f']), disturbed=list(s['disturbed']))
        )
        ctrls.append(
            attach(
                EventTriggeredController(ss, law, FixedThresholdTrigger(s['m']), model.u_limit),
                compiled,
            )
        )
    ref, comp = ctrls
    assert comp.compiled and not ref.compiled
    x = yr = est = None
    for k, sample in enumerate(s['samples']):
        if sample[0] == 'new':
            _, x, yr, est = sample
        elif sample[0] == 'nudge':
            x = [xi + d for xi, d in zip(x, sample[1])]
        elif sample[0] == 'reset':
            ref.reset()
            comp.reset()
        held = ref.trigger.u if ref.trigger.t_last is not None else None
        a = ref.step(1e-3 * k, x, yr, est)
        b = comp.step(1e-3 * k, x, yr, est)
        size = 1e-9 * max(1.0, abs(a.w))
        assert abs(a.w - b.w) <= size, (a, b)
        assert np.allclose(ref.last_xstar, comp.last_xstar, rtol=1e-9, atol=1e-9)
        if held is not None and abs(abs(a.w - held) - s['m']) <= 2 * size:
            return  # knife-edge: the paths may part here
        assert (a.fired, a.saturated) == (b.fired, b.saturated)
        assert abs(a.u - b.u) <= size
        assert ref.trigger_count == comp.trigger_count
        assert ref.saturation_count == comp.saturation_count


@settings(max_examples=150, **PROPS)
@given(
    m=st.one_of(st.just(0.0), log_floats(-6, 3)),
    w0=st.floats(-1e6, 1e6),
    steps=st.lists(
        st.one_of(st.floats(-3.0, 3.0), st.sampled_from([-1.0, 1.0, 0.0])), max_size=40
    ),
)
def test_fixed_threshold_fires_iff_deviation_exceeds_m(m, w0, steps):
    """W sequences built around the held value, in multiples of m (incl. exactly +-m)."""
    trig = FixedThresholdTrigger(m)
    assert trig.update(0.0, w0) == (True, w0)
    fired = 1
    for k, step in enumerate(steps, start=1):
        before = trig.u
        w = before + step * (m if m > 0.0 else 1.0)
        got = trig.update(1e-3 * k, w)
        should = m == 0.0 or abs(w - before) > m
        event('fired' if should else 'held')
        assert got == (should, w if should else before)
        assert trig.u == got[1] and abs(w - trig.u) <= m
        fired += should
        assert trig.count == fired


# ---------------------------------------------------------------- observer


@st.composite
def observer_setups(draw):
    r = draw(st.integers(2, 4))
    channel = draw(st.integers(1, 3))
    return {
        'channel': channel,
        'n': channel + r - 2,
        'r': r,
        'gains': draw(monic_poly(r)),
        'bandwidth': draw(log_floats(0, 4)),
        'dt': draw(log_floats(-5, -2)),
        'amp': draw(log_floats(-3, 3)),
        'seed': draw(st.integers(0, 2**32 - 1)),
    }


@settings(max_examples=100, **PROPS)
@given(observer_setups())
def test_observer_zoh_is_stable_and_outputs_stay_finite(o):
    obs = ChannelObserver(o['channel'], o['n'], o['gains'], o['bandwidth'], o['dt'])
    assert obs.order == o['r'] and obs.ad.shape == (o['r'], o['r'])
    assert np.all(np.isfinite(obs.ad)) and np.all(np.isfinite(obs.bd))
    rho = float(np.max(np.abs(np.linalg.eigvals(obs.ad))))
    assert rho < 1.0, rho
    inputs = np.random.default_rng(o['seed']).uniform(-o['amp'], o['amp'], size=(200, 2))
    obs.reset(float(inputs[0, 1]))
    for v, x in inputs:
        obs.step(float(v), float(x))
        assert all(math.isfinite(z) for z in obs.z), obs.z
    assert len(obs.estimates) == o['r'] - 1


@settings(max_examples=100, **PROPS)
@given(observer_setups(), st.floats(-1e3, 1e3), st.floats(-1e3, 1e3))
def test_observer_continuous_equilibrium_is_the_zoh_fixed_point(o, v, x):
    """
    With (v, x_i) constant, z = [x_i, -v, 0, ..] is the equilibrium of eq. (4); ZOH is exact there.

    Tolerance per entry: z_j is of order l^(j-1) (z = diag(1, l, l^2, ..) zeta with zeta of order
    |x| + |v| / l in the time scale l t), so the error is compared with that size.
    """
    obs = ChannelObserver(o['channel'], o['n'], o['gains'], o['bandwidth'], o['dt'])
    z_eq = [x, -v] + [0.0] * (o['r'] - 2)
    obs.z = list(z_eq)
    obs.step(v, x)
    ell = o['bandwidth']
    size = np.array([ell**j for j in range(o['r'])]) * (abs(x) + abs(v) / ell)
    assert np.all(np.abs(np.array(obs.z) - z_eq) <= 1e-9 * size + 1e-300), (obs.z, z_eq)


# ---------------------------------------------------------------- invalid parameters, direct

LAW_RULES = [
    'K not Hurwitz',
    'K not finite',
    'K not a number',
    'K empty',
    'L < 1',
    'epsilon <= 0',
    'm < 0',
    'm_bar <= m',
    'm_bar < 0',
    'P not symmetric',
    'P indefinite',
    'P wrong length',
    'P not finite',
]


@st.composite
def invalid_law(draw, rule, n=None):
    n = n or draw(st.integers(2 if rule == 'P not symmetric' else 1, 4))
    m = draw(st.just(0.0) | log_floats(-4, 1))
    kw = {
        'L': draw(st.floats(1.0, 10.0)),
        'K': k_from_poly(draw(monic_poly(n))),
        'P': None,
        'epsilon': draw(log_floats(-4, 4)),
        'm': m,
        'm_bar': m + draw(log_floats(-3, 2)),
        'input_gain': draw(st.sampled_from([-1.0, 1.0])) * draw(log_floats(-6, 8)),
    }
    assume(kw['m_bar'] > m)
    if rule == 'K not Hurwitz':
        kw['K'] = k_from_poly(draw(non_hurwitz_poly(n)))
        return kw, 'gain_K', ('not Hurwitz',)
    if rule == 'K not finite':
        kw['K'][draw(st.integers(0, n - 1))] = draw(NON_FINITE)
        return kw, 'gain_K', ('finite',)
    if rule == 'K not a number':
        kw['K'][draw(st.integers(0, n - 1))] = draw(NOT_A_NUMBER)
        return kw, 'gain_K', ('number',)
    if rule == 'K empty':
        kw['K'] = []
        return kw, 'gain_K', ('at least one',)
    if rule == 'L < 1':
        kw['L'] = draw(st.floats(max_value=1.0, exclude_max=True) | st.just(math.nan))
        return kw, 'high_gain_L', ('>= 1', '> 0', 'finite')
    if rule == 'epsilon <= 0':
        kw['epsilon'] = draw(st.floats(max_value=0.0) | NON_FINITE)
        return kw, 'epsilon', ('> 0', 'finite')
    if rule == 'm < 0':
        kw['m'] = draw(st.floats(max_value=-5e-324) | st.just(math.nan))
        return kw, 'm', ('>= 0', 'finite')
    if rule == 'm_bar <= m':
        kw['m'] = draw(log_floats(-4, 3))
        kw['m_bar'] = kw['m'] * draw(st.floats(0.0, 1.0))
        return kw, 'm_bar', ('> m',)
    if rule == 'm_bar < 0':
        kw['m_bar'] = draw(st.floats(max_value=-5e-324) | NON_FINITE)
        return kw, 'm_bar', ('>= 0', 'finite')
    if rule == 'P not symmetric':
        s = draw(symmetric_with_eigs([draw(st.floats(0.1, 100.0)) for _ in range(n)]))
        skew = np.triu(
            np.array(draw(st.lists(st.floats(-1.0, 1.0), min_size=n * n, max_size=n * n))).reshape(
                n, n
            ),
            1,
        )
        i = draw(st.integers(0, n - 2))
        skew[i, draw(st.integers(i + 1, n - 1))] = draw(st.sampled_from([-1.0, 1.0])) * draw(
            st.floats(0.01, 1.0)
        )
        skew = (skew - skew.T) * np.abs(s).max()  # P - P^T = 2 skew: far above the 1e-9 tolerance
        kw['P'] = (s + skew).ravel().tolist()
        return kw, 'lyapunov_P', ('symmetric',)
    if rule == 'P indefinite':
        eigs = [draw(st.floats(-100.0, 100.0)) for _ in range(n)]
        eigs[draw(st.integers(0, n - 1))] = -draw(st.floats(0.01, 100.0))
        kw['P'] = draw(symmetric_with_eigs(eigs)).ravel().tolist()
        return kw, 'lyapunov_P', ('positive definite',)
    if rule == 'P wrong length':
        size = draw(st.integers(1, 19))
        size += size >= n * n  # any length but n * n (and 0: that is "solve eq. 15")
        kw['P'] = draw(st.lists(st.floats(-10.0, 10.0), min_size=size, max_size=size))
        return kw, 'lyapunov_P', (f'needs {n * n} numbers',)
    assert rule == 'P not finite'
    p = draw(symmetric_with_eigs([1.0] * n)).ravel().tolist()
    p[draw(st.integers(0, n * n - 1))] = draw(NON_FINITE)
    kw['P'] = p
    return kw, 'lyapunov_P', ('finite',)


@pytest.mark.parametrize('rule', LAW_RULES)
@settings(max_examples=30, **PROPS)
@given(data=st.data())
def test_invalid_law_parameters_give_one_parameter_error_naming_them(rule, data):
    kw, name, keywords = data.draw(invalid_law(rule))
    expect_parameter_error(lambda: NonRecursiveLaw(**kw), name, *keywords)


OBSERVER_RULES = [
    'gains not Hurwitz',
    'gains wrong length',
    'gains not finite',
    'bandwidth < 1',
    'dt <= 0',
]


@st.composite
def invalid_observer(draw, rule, shapes=None):
    """shapes: (channel, r) pairs to choose from (default: any channel 1..3, r 2..4)."""
    if shapes:
        channel, r = draw(st.sampled_from(shapes))
    else:
        r, channel = draw(st.integers(2, 4)), draw(st.integers(1, 3))
    kw = {
        'channel': channel,
        'n': channel + r - 2,
        'gains': draw(monic_poly(r)),
        'bandwidth': draw(log_floats(0, 4)),
        'dt': draw(log_floats(-5, -2)),
    }
    gains_name, bw_name = f'observer_gains_{channel}', f'observer_bandwidth_{channel}'
    if rule == 'gains not Hurwitz':
        kw['gains'] = draw(non_hurwitz_poly(r))
        return kw, gains_name, ('not Hurwitz',)
    if rule == 'gains wrong length':
        size = draw(st.integers(0, 6))
        size += size >= r
        kw['gains'] = draw(st.lists(st.floats(0.1, 10.0), min_size=size, max_size=size))
        return kw, gains_name, (f'exactly {r}',)
    if rule == 'gains not finite':
        kw['gains'][draw(st.integers(0, r - 1))] = draw(NON_FINITE)
        return kw, gains_name, ('finite',)
    if rule == 'bandwidth < 1':
        kw['bandwidth'] = draw(st.floats(max_value=1.0, exclude_max=True) | st.just(math.nan))
        return kw, bw_name, ('>= 1', '> 0', 'finite')
    kw['dt'] = draw(st.floats(max_value=0.0) | st.just(math.nan))
    return kw, 'sample_rate_hz', ('> 0',)


@pytest.mark.parametrize('rule', OBSERVER_RULES)
@settings(max_examples=30, **PROPS)
@given(data=st.data())
def test_invalid_observer_parameters_give_one_parameter_error_naming_them(rule, data):
    kw, name, keywords = data.draw(invalid_observer(rule))
    expect_parameter_error(lambda: ChannelObserver(**kw), name, *keywords)


# ------------------------------------------------------------ invalid parameters through the files


def _build_from_pmsm(overrides=None, extra=None):
    """resolve(config/pmsm.yaml [+ extra {section: {name: value}}], overrides) then build_loop."""
    sections = copy.deepcopy(PMSM_SECTIONS)
    for section, body in (extra or {}).items():
        sections.setdefault(section, {}).update(body)
    return build_loop(resolve(sections, overrides))


def _place(draw, name, value):
    """Either a --set style override or an entry in the parameter's own section of the file."""
    if draw(st.booleans()):
        return {'overrides': {name: value}}
    section = (
        PMSM_SPECS[name].section
        if name in PMSM_SPECS
        else draw(st.sampled_from((SHARED,) + NODE_SECTIONS))
    )
    return {'extra': {section: {name: value}}}


def _with_bad_element(t):
    i = t[2]  # insert t[1] into the list t[0] at index i
    return t[0][:i] + [t[1]] + t[0][i:]


_TEXT = st.text(max_size=12)
_SCALAR_NOT_NUMBER = st.one_of(_TEXT, st.booleans(), st.none())
_BAD_ELEMENT_LIST = st.tuples(
    st.lists(st.floats(-1e3, 1e3), max_size=3),
    st.one_of(_SCALAR_NOT_NUMBER, st.lists(st.floats(-1.0, 1.0), max_size=2)),
    st.integers(0, 3),
).map(_with_bad_element)
WRONG_TYPE = {
    FLOAT: st.one_of(
        _SCALAR_NOT_NUMBER,
        st.lists(st.floats(-1e3, 1e3), max_size=3),
        st.dictionaries(_TEXT, st.integers(), max_size=2),
    ),
    INT: st.one_of(_SCALAR_NOT_NUMBER, st.floats(), st.lists(st.integers(), max_size=3)),
    STR: st.one_of(
        st.booleans(), st.none(), st.integers(), st.floats(), st.lists(_TEXT, max_size=3)
    ),
    FLOATS: st.one_of(
        _SCALAR_NOT_NUMBER,
        st.floats(),
        st.integers(),
        _BAD_ELEMENT_LIST,
        st.dictionaries(_TEXT, st.floats(-1.0, 1.0), max_size=2),
    ),
}


@st.composite
def wrong_type_case(draw):
    name = draw(st.sampled_from(sorted(PMSM_SPECS)))
    value = draw(WRONG_TYPE[PMSM_SPECS[name].kind])
    return _place(draw, name, value), name


@settings(max_examples=150, **PROPS)
@given(wrong_type_case())
def test_wrong_types_in_pmsm_yaml_or_overrides_name_the_parameter(case):
    where, name = case
    event(PMSM_SPECS[name].kind)
    expect_parameter_error(lambda: _build_from_pmsm(**where), name, 'must be')


@st.composite
def unknown_name_case(draw):
    name = draw(
        st.from_regex(r'[A-Za-z][A-Za-z0-9_]{0,24}', fullmatch=True).filter(
            lambda s: s not in PMSM_SPECS and s != 'use_sim_time'
        )
    )
    return _place(draw, name, draw(st.one_of(st.floats(-1e3, 1e3), _TEXT, st.booleans()))), name


@settings(max_examples=100, **PROPS)
@given(unknown_name_case())
def test_unknown_names_in_pmsm_yaml_or_overrides_are_rejected_by_name(case):
    where, name = case
    expect_parameter_error(lambda: _build_from_pmsm(**where), name, 'unknown parameter')


@settings(max_examples=60, **PROPS)
@given(st.data())
def test_known_name_in_another_nodes_section_is_rejected_by_name(data):
    name = data.draw(st.sampled_from(sorted(PMSM_SPECS)))
    section = data.draw(
        st.sampled_from([s for s in NODE_SECTIONS if s != PMSM_SPECS[name].section])
    )
    value = load('pmsm.yaml')[name]
    expect_parameter_error(
        lambda: _build_from_pmsm(extra={section: {name: value}}), name, 'belongs in section'
    )


@settings(max_examples=40, **PROPS)
@given(st.floats(max_value=0.0) | NON_FINITE, st.booleans())
def test_nonpositive_or_nonfinite_sample_rate_is_rejected_by_build_loop(rate, in_file):
    where = (
        {'extra': {SHARED: {'sample_rate_hz': rate}}}
        if in_file
        else {'overrides': {'sample_rate_hz': rate}}
    )
    expect_parameter_error(lambda: _build_from_pmsm(**where), 'sample_rate_hz', '> 0', 'finite')


PMSM_RULES = (
    [('law', r) for r in LAW_RULES if r != 'K empty']
    + [('K wrong length', None)]
    + [('observer', r) for r in OBSERVER_RULES[:4]]
)


@st.composite
def pmsm_rule_case(draw, kind, rule):
    """One law / observer rule broken through the PMSM file (n = 2; observer orders 3 and 2)."""
    if kind == 'law':
        law_kw, name, keywords = draw(invalid_law(rule, n=2))
        if name in ('m', 'm_bar'):
            return {'m': law_kw['m'], 'm_bar': law_kw['m_bar']}, name, keywords
        arg = {'gain_K': 'K', 'high_gain_L': 'L', 'epsilon': 'epsilon', 'lyapunov_P': 'P'}[name]
        return {name: law_kw[arg]}, name, keywords
    if kind == 'K wrong length':
        k = k_from_poly(draw(monic_poly(draw(st.sampled_from([1, 3, 4])))))
        return {'gain_K': draw(st.just(k) | st.just([]))}, 'gain_K', ('needs 2 entries',)
    obs_kw, name, keywords = draw(invalid_observer(rule, shapes=[(1, 3), (2, 2)]))
    return {name: obs_kw['gains' if 'gains' in name else 'bandwidth']}, name, keywords


@pytest.mark.parametrize('kind,rule', PMSM_RULES)
@settings(max_examples=15, **PROPS)
@given(data=st.data())
def test_law_and_observer_rules_through_pmsm_yaml_name_the_parameter(kind, rule, data):
    overrides, name, keywords = data.draw(pmsm_rule_case(kind, rule))
    expect_parameter_error(lambda: _build_from_pmsm(overrides=overrides), name, *keywords)


# ------------------------------------------------------ core bugs the properties found (now fixed)


def _law(**kw):
    return NonRecursiveLaw(
        **{
            **{
                'L': 1.0,
                'K': [2.5, 3.0],
                'P': None,
                'epsilon': 1.0,
                'm': 0.0,
                'm_bar': 0.0,
                'input_gain': 1.0,
            },
            **kw,
        }
    )


@pytest.mark.filterwarnings(
    'ignore::RuntimeWarning'
)  # scipy's Lyapunov solver: eigenvalue pair summing to 0
@pytest.mark.parametrize(
    'K',
    [
        [1.44, 1.44, 1.0],  # (s + 1)(s^2 + 1.44): poles -1, +-1.2j; accepted, P ~ 2e15
        [
            0.14,
            0.0,
            1.5000000000000002,
            0.0,
        ],  # (s^2 + 0.1)(s^2 + 1.4): error names lyapunov_P, not gain_K
    ],
)
def test_fixed_marginally_stable_K_is_not_hurwitz(K):
    expect_parameter_error(lambda: _law(K=K), 'gain_K', 'not Hurwitz')


@pytest.mark.parametrize(
    'channel,n,gains',
    [
        (1, 2, [1.0, 1.44, 1.44]),  # spectral radius of Ad = 1: the estimates never settle
        (1, 3, [0.0, 1.5000000000000002, 0.0, 0.14]),
    ],
)
def test_fixed_marginally_stable_observer_gains_are_not_hurwitz(channel, n, gains):
    expect_parameter_error(
        lambda: ChannelObserver(channel, n, gains, 10.0, 1e-3),
        f'observer_gains_{channel}',
        'not Hurwitz',
    )


@pytest.mark.parametrize('b', [math.inf, -math.inf])
def test_fixed_infinite_input_gain_is_rejected(b):
    expect_parameter_error(
        lambda: build_loop(
            load(
                'robot_arm.yaml',
                model='strict_feedback',
                f_expressions=['0', '0', '0'],
                disturbed_channels=[False, True, True],
                input_gain=b,
            )
        ),
        'input_gain',
        'finite',
    )


@pytest.mark.parametrize(
    'kw,name',
    [
        ({'input_gain': 0.0}, 'input_gain'),  # ZeroDivisionError
        ({'input_gain': math.nan}, 'input_gain'),  # accepted, w is NaN
        ({'P': [[1.0, 0.0], [0.0]]}, 'lyapunov_P'),  # ValueError from numpy
        ({'P': ['a', 0.0, 0.0, 1.0]}, 'lyapunov_P'),  # ValueError from numpy
    ],
)
def test_fixed_law_checks_its_own_input_gain_and_P(kw, name):
    expect_parameter_error(lambda: _law(**kw), name)


def test_fixed_default_lyapunov_P_is_reported_as_satisfying_eq15():
    K = [1601.5625, 396.875, 92.0625, 6.5]  # poles -0.25 +- 8j, -3 +- 4j
    law = _law(K=K)
    assert law.p_source == 'lyapunov' and law.p_check.eq15_holds, law.p_check.report()
