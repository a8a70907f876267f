# SPDX-FileCopyrightText: 2026 nt_event_control maintainers
# SPDX-License-Identifier: Apache-2.0

"""
The per-sample functions compiled by numba compute what they compute as plain Python.

The core's steps are written once (core/kernels.py and the model's generated functions); this
checks numba against CPython on the very same functions, which catches numba-specific bugs
(typing, inlining, libm calls), not whether the functions are right (the tests against
independent formulations do that: test_control_law, test_steady_state, test_observer,
test_trigger, test_reproduction).  On every shipped configuration (and the baseline) the whole
compiled run, and the per-sample compiled calls the nodes make, give the interpreted run's
trigger instants exactly and its values within 1e-9 (relative; in practice the same doubles).
The interpreted whole run is the same loop (compiled/loops.py) as plain Python; the per-sample
path steps the objects as the nodes do.
"""

import math
import os
import random
import subprocess
import sys

from conftest import load
from conftest import ROOT
from nt_event_control.core import layouts
from nt_event_control.core.build import build_controller
from nt_event_control.core.build import build_model
from nt_event_control.core.build import build_observer
from nt_event_control.core.build import build_plant
from nt_event_control.core.compiled import jit
from nt_event_control.core.simulator import build_loop
from nt_event_control.core.simulator import simulate
import numpy as np
import pytest


pytestmark = pytest.mark.skipif(not jit.enabled(), reason='numba not available')

# The PMSM scenario compressed to 1 s with its events kept (speed step, load step), so that the
# plain-Python run (about 20,000 samples instead of 240,000) stays short under the
# coverage tracer; test_shipped_numbers_are_unchanged covers the full 12 s compiled run.
PMSM_SHORT = {'duration_s': 1.0, 'reference_times_s': [0.0, 0.4], 'load_times_s': [0.0, 0.7]}
# the paper's 0.5 N m load step on the 2 kHz hardware scenario
HEAVY_LOAD = {'load_torque_nm': [0.0, 0.5]}
CASES = {
    'pmsm': ('pmsm.yaml', PMSM_SHORT),
    'pmsm_paper_literal': ('pmsm_paper_literal.yaml', PMSM_SHORT),
    'robot_arm': ('robot_arm.yaml', {}),
    'robot_arm_baseline': ('robot_arm.yaml', {'controller_type': 'baseline'}),
    # the current limit acting, periodic and event-triggered (7 A cannot hold 0.5 N m: the load
    # pulls the motor backwards, past the DC link's speed, where the diodes' current flows)
    'simplefoc_limit_7A': ('simplefoc.yaml', dict(HEAVY_LOAD, current_limit_a=7.0)),
    'simplefoc_limit_21A_periodic': (
        'simplefoc.yaml',
        dict(HEAVY_LOAD, current_limit_a=21.0, m=0.0, m_bar=0.0),
    ),
    # no limit: 32 A trips the drive at 31.5 A; from then on it coasts
    'simplefoc_tripped': ('simplefoc.yaml', dict(HEAVY_LOAD, current_limit_a=0.0, m=0.0)),
}
FIELDS = ('y', 'y_ref', 'x', 'xstar', 'estimates', 'w', 'u')


def assert_traces_equal(ref, got):
    """Trigger instants identical; every value within 1e-9 of the interpreted run (relative)."""
    assert np.array_equal(ref.fired, got.fired)
    assert np.array_equal(ref.saturated, got.saturated)
    assert ref.meta['trigger_count'] == got.meta['trigger_count'] == int(ref.fired.sum())
    pairs = [(f, getattr(ref, f), getattr(got, f)) for f in FIELDS]
    pairs += [(k, v, got.signals[k]) for k, v in ref.signals.items()]
    assert set(ref.signals) == set(got.signals)
    for name, a, b in pairs:
        assert a.shape == b.shape, name
        both_nan = np.isnan(a) & np.isnan(b)
        err = np.abs(np.where(both_nan, 0.0, a) - np.where(both_nan, 0.0, b))
        size = np.maximum(1.0, np.abs(np.where(both_nan, 0.0, a)))
        assert np.all(err <= 1e-9 * size), (name, float(err.max()))


@pytest.fixture(scope='module')
def runs():
    out = {}
    for name, (cfg, ov) in CASES.items():
        p = load(cfg, **ov)
        out[name] = (p, simulate(p, compiled=False), simulate(p))
    return out


@pytest.mark.parametrize('case', list(CASES))
def test_compiled_run_equals_interpreted_run(runs, case):
    p, ref, got = runs[case]
    assert ref.meta['compiled'] is False and got.meta['compiled'] is True
    assert_traces_equal(ref, got)
    for key in ('current_limited_samples', 'drive_tripped'):
        assert ref.meta.get(key) == got.meta.get(key), key


@pytest.mark.parametrize('cfg', ['pmsm.yaml', 'robot_arm.yaml'])
def test_the_interpreted_run_is_the_same_loop_not_the_objects_stepped(cfg, monkeypatch):
    """``compiled=False`` runs compiled/loops.py as plain Python: no object's step is called."""
    p = load(cfg, duration_s=0.05)
    loop = build_loop(p, compiled=False)

    def stepped(*a, **k):
        raise AssertionError('an object was stepped: the objects loop ran, not loops.py')

    for part, names in (
        (loop.controller, ('step',)),
        (loop.observer, ('step', 'reset')),
        (loop.plant, ('measure', 'advance', 'step')),
    ):
        for name in names:
            if hasattr(type(part), name):
                monkeypatch.setattr(type(part), name, stepped)
    trace = simulate(p, loop=loop, compiled=False)
    assert trace.meta['compiled'] is False and trace.meta['trigger_count'] > 0
    # the objects hold the final state afterwards, as after stepping them
    assert int(loop.controller.trigger.state[layouts.TR_COUNT]) == trace.meta['trigger_count']


def test_the_limit_and_the_trip_cases_exercise_what_they_are_for(runs):
    """The cases above do run the current limit and the coasting drive in both paths."""
    for case in ('simplefoc_limit_7A', 'simplefoc_limit_21A_periodic'):
        meta = runs[case][2].meta
        assert meta['current_limited_samples'] > 10 and not meta['drive_tripped'], case
    meta = runs['simplefoc_tripped'][2].meta
    assert meta['drive_tripped'] and meta['current_limited_samples'] == 0
    assert runs['pmsm'][2].meta['current_limited_samples'] == 0


# The shipped PMSM run's figures over 12 noise seeds (0..11): triggers 85,545 +- 149, speed dip
# 341.5 +- 1.4 rpm (mean +- one standard deviation).  Seed 0 gives 85,748 triggers and 341.8 rpm
# here (the main job prints them); another libm or CPU may round a sine differently in the
# last bit, which makes another noise realization of the same physics, not a wrong run: so the
# test allows 4 standard deviations of the seed-to-seed spread.
SEED_MEAN_TRIGGERS, SEED_STD_TRIGGERS = 85545.0, 149.0
SEED_MEAN_DIP_RPM, SEED_STD_DIP_RPM = 341.5, 1.4


def test_shipped_figures_are_those_of_the_physics(runs):
    """The main job's figures on pmsm.yaml within the spread of the sensor noise's seeds."""
    from nt_event_control.core.metrics import summarize

    p = load('pmsm.yaml')  # the full 12 s scenario, compiled
    got = simulate(p)
    assert got.meta['compiled'] is True
    m = summarize(got, p['metrics_transient_s'], p['metrics_recovery_band_rpm'])
    assert abs(m['triggers'] - SEED_MEAN_TRIGGERS) <= 4 * SEED_STD_TRIGGERS, m['triggers']
    assert abs(m['speed_dip_rpm'] - SEED_MEAN_DIP_RPM) <= 4 * SEED_STD_DIP_RPM
    # triggers = actuation messages: a contract, exact
    assert m['triggers'] == got.meta['trigger_count'] == int(got.fired.sum())
    # the robot arm has no noise: its counts are exact
    assert [runs[c][2].meta['trigger_count'] for c in ('robot_arm', 'robot_arm_baseline')] == [
        187,
        216,
    ]


@pytest.mark.parametrize(
    'case', ['pmsm', 'robot_arm', 'robot_arm_baseline', 'simplefoc_limit_7A', 'simplefoc_tripped']
)
def test_per_sample_compiled_objects_equal_interpreted_objects(case):
    """The nodes' path: one compiled call per part per sample, driven from Python."""
    cfg, ov = CASES[case]
    duration = {'pmsm.yaml': 0.5, 'simplefoc.yaml': 10.05}.get(cfg, 5.0)  # past the load step
    p = load(cfg, **dict(ov, duration_s=duration))
    ref = simulate(p, compiled=False)
    loop = build_loop(p)
    assert loop.observer.compiled and loop.controller.compiled
    got = simulate(p, loop=loop, stepwise=True)
    assert got.meta['compiled'] is False  # the per-sample loop ran, with compiled objects
    assert_traces_equal(ref, got)


def test_live_retuning_applies_the_same_in_both_paths():
    """The controller node swaps the law and trigger.m between samples; both paths follow."""
    p = load('pmsm.yaml', duration_s=0.2)
    traces = []
    for compiled in (False, True):
        loop = build_loop(p, compiled=compiled)
        model, plant, bank, ctrl, ref = (
            loop.model,
            loop.plant,
            loop.observer,
            loop.controller,
            loop.reference,
        )
        from nt_event_control.core.build import build_law
        from nt_event_control.core.build import pmsm_parameters

        state = pmsm_parameters(p).state
        us, fired, est = [], [], []
        x0p = None
        u_prev = 0.0
        for k in range(4001):
            if k == 2000:
                ctrl.law = build_law(dict(p, m=0.4, epsilon=100.0), model)
                ctrl.trigger.m = 0.4
            if k == 3000:
                bank.observers[0].z = [bank.observers[0].z[0], 5.0, 7.0]
                assert bank.estimates[:2] == [5.0, 7.0]  # what the node carries over
            t = k / p['sample_rate_hz']
            exo = ref.exo(t)
            s, i = plant.measure()
            x, x0 = state(s, i, exo[0]), state(s, i, 0.0)
            if x0p is None:
                bank.reset(x0)
            else:
                bank.step(x0p, model.input_gain * u_prev, (0.0,))
            e = bank.estimates
            dec = ctrl.step(t, x, ref.derivatives(t), e, exo)
            u_prev, _ = plant.advance(dec.u, t)
            x0p = x0
            us.append(dec.u)
            fired.append(dec.fired)
            est.append(e)
        traces.append((np.array(us), np.array(fired), np.array(est)))
    (u0, f0, e0), (u1, f1, e1) = traces
    assert np.array_equal(f0, f1) and f0[2000:3000].sum() < f0[1000:2000].sum()
    assert np.allclose(u0, u1, rtol=1e-9, atol=1e-9)
    assert np.allclose(e0, e1, rtol=1e-9, atol=1e-9)


@pytest.mark.parametrize('seed', [0, 1, 12345, 2**40 + 3, -7])
@pytest.mark.parametrize('compiled', [True, False])
def test_noise_table_is_cpythons_random_gauss(seed, compiled):
    """A whole run's sensor noise drawn at once: the doubles of random.Random(seed).gauss."""
    p = load('pmsm.yaml', noise_seed=seed)
    plant = build_plant(p, compiled=compiled)
    assert plant.compiled is compiled
    table = plant.noise_table(3000)
    rng = random.Random(seed)
    sn, cn = plant.speed_noise, plant.current_noise
    expect = [(rng.gauss(0.0, sn), rng.gauss(0.0, cn)) for _ in range(3000)]
    assert table.tolist() == [list(e) for e in expect]
    assert plant.noise_state() == rng.getstate()  # the generator moved on as gauss would
    speed, i_q = plant.speed, plant.i_q
    for _ in range(100):  # and measure() carries on from there
        assert plant.measure() == (speed + rng.gauss(0.0, sn), i_q + rng.gauss(0.0, cn))


def _pmsm_controller(compiled, **ov):
    p = load('pmsm.yaml', **ov)
    return build_controller(p, build_model(p), compiled=compiled)


@pytest.mark.parametrize('bad', [1e308, -1e308, math.nan, math.inf])
@pytest.mark.parametrize('compiled', [False, True])
def test_non_finite_candidate_is_a_fault_never_held_or_sent(compiled, bad):
    """Estimates of +-1e308, NaN or inf: no trigger, last good command kept, counted."""
    ctrl = _pmsm_controller(compiled)
    assert ctrl.compiled is compiled
    x, yr, exo = (5.0, -200.0), (0.0, 0.0, 0.0), (52.36,)
    first = ctrl.step(0.0, x, yr, [0.0, 0.0, 0.0], exo)
    assert first.fired and math.isfinite(first.u)
    for k in range(1, 4):
        dec = ctrl.step(k * 5e-5, x, yr, [bad, -bad, bad], exo)
        assert dec.non_finite and not dec.fired and not dec.saturated
        assert dec.u == first.u  # the last good command stays in force
        assert ctrl.non_finite_count == k and ctrl.trigger_count == 1
        assert ctrl.trigger.u == first.u
    ok = ctrl.step(4 * 5e-5, (50.0, -2.0e5), yr, [0.0, 0.0, 0.0], exo)
    assert not ok.non_finite and math.isfinite(ok.u)
    assert ok.fired and abs(ok.w - first.u) > 0.2  # eq. (12) as before the fault
    assert ctrl.non_finite_count == 3 and ctrl.trigger_count == 2


@pytest.mark.parametrize('compiled', [False, True])
def test_non_finite_first_candidate_holds_zero_and_the_next_good_sample_fires(compiled):
    ctrl = _pmsm_controller(compiled)
    dec = ctrl.step(0.0, (math.nan, 0.0), (0.0, 0.0, 0.0), [0.0] * 3, (0.0,))
    assert dec.non_finite and not dec.fired and dec.u == 0.0 and ctrl.trigger_count == 0
    dec = ctrl.step(5e-5, (1.0, 0.0), (0.0, 0.0, 0.0), [0.0] * 3, (0.0,))
    assert dec.fired and math.isfinite(dec.u) and ctrl.trigger_count == 1


@pytest.mark.parametrize('compiled', [False, True])
def test_non_finite_baseline_candidate_resets_its_filters(compiled):
    p = load('robot_arm.yaml', controller_type='baseline')
    ctrl = build_controller(p, build_model(p), compiled=compiled)
    fresh = build_controller(p, build_model(p), compiled=compiled)
    yr = (0.5, 0.1, 0.0, 0.0)
    for k in range(5):
        ctrl.step(k * 1e-3, (1.0, 0.5, 0.2), yr)
    held = ctrl.trigger.u
    dec = ctrl.step(5e-3, (math.nan, 0.5, 0.2), yr)
    assert dec.non_finite and not dec.fired and dec.u == held and ctrl.non_finite_count == 1
    # the filters restarted: the next sample computes what a fresh controller computes
    a = ctrl.step(6e-3, (1.0, 0.5, 0.2), yr)
    b = fresh.step(6e-3, (1.0, 0.5, 0.2), yr)
    assert a.w == b.w


def test_observer_bank_state_is_shared_with_its_channel_observers():
    p = load('pmsm.yaml')
    bank = build_observer(p)
    assert bank.compiled
    bank.reset((1.0, 2.0))
    assert bank.estimates == [0.0, 0.0, 0.0] and bank.observers[1].z == [2.0, 0.0]
    bank.observers[0].z = [1.0, 5.0, 7.0]
    assert bank.estimates == [5.0, 7.0, 0.0]
    ref = build_observer(p, compiled=False)
    ref.reset((1.0, 2.0))
    ref.observers[0].z = [1.0, 5.0, 7.0]
    for k in range(50):
        x = (1.0 + 0.01 * k, 2.0 - 0.02 * k)
        bank.step(x, 3.0e5, (0.0,))
        ref.step(list(x), 3.0e5, [0.0])
    assert bank.estimates == ref.estimates


def _env(**extra):
    env = dict(os.environ, PYTHONPATH=ROOT + os.pathsep + os.environ.get('PYTHONPATH', ''))
    env.update(extra)
    return env


SHORT_RUN = (
    'from nt_event_control.core.params import read_params_file, resolve\n'
    'from nt_event_control.core.simulator import simulate\n'
    'import sys\n'
    "p = resolve(read_params_file(sys.argv[1]), {'duration_s': 0.05})\n"
    'tr = simulate(p)\n'
    "print(tr.meta['compiled'], int(tr.fired.sum()), repr(float(tr.u[-1])))\n"
)


def test_without_numba_the_same_functions_run_as_python_and_give_the_same_run():
    cfg = os.path.join(ROOT, 'config', 'pmsm.yaml')
    on = subprocess.run(
        [sys.executable, '-c', SHORT_RUN, cfg], env=_env(), capture_output=True, text=True
    )
    off = subprocess.run(
        [sys.executable, '-c', SHORT_RUN, cfg],
        env=_env(NT_EVENT_CONTROL_JIT='0'),
        capture_output=True,
        text=True,
    )
    assert on.returncode == 0 and off.returncode == 0, (on.stderr, off.stderr)
    c_on, n_on, u_on = on.stdout.split()
    c_off, n_off, u_off = off.stdout.split()
    assert (c_on, c_off) == ('True', 'False')
    assert n_on == n_off and u_on == u_off


def test_unwritable_cache_directory_falls_back_to_a_private_one_with_a_warning():
    cfg = os.path.join(ROOT, 'config', 'pmsm.yaml')
    res = subprocess.run(
        [sys.executable, '-W', 'always', '-c', SHORT_RUN, cfg],
        # a cold compile: without the coverage tracer, which slows numba's compiler 8-25x
        env={
            k: v
            for k, v in _env(NT_EVENT_CONTROL_CACHE_DIR='/proc/nt_event_control_cache').items()
            if k != 'COVERAGE_PROCESS_START'
        },
        capture_output=True,
        text=True,
    )
    assert res.returncode == 0, res.stderr
    assert res.stdout.split()[0] == 'True'
    assert 'is not writable' in res.stderr and 'NT_EVENT_CONTROL_CACHE_DIR' in res.stderr


def test_state_layouts_are_consistent():
    assert layouts.TR_SIZE == 8 and layouts.ST_SIZE == layouts.ST_T_PREV + 1 == 8
    assert layouts.PC_SIZE == layouts.PC_COAST_TT + 1 and layouts.PL_SIZE == 8
    assert layouts.PL_DISABLED == layouts.PL_SIZE - 1
