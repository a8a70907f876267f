# SPDX-FileCopyrightText: 2026 nt_event_control maintainers
# SPDX-License-Identifier: Apache-2.0

"""
The sweep's lanes (core/compiled/lanes.py): every configuration gets the doubles of its own run.

Each case runs a group of configurations side by side in one compiled call and one at a time
in the compiled loop (:meth:`.CompiledRun.run` with the sweep's accumulators), and compares
what the sweep keeps -- metric accumulators, link accumulators, counters -- exactly.
"""

from conftest import load
from nt_event_control import sweep
from nt_event_control.core import layouts as L
from nt_event_control.core.compiled import compiled_run
from nt_event_control.core.compiled import jit
from nt_event_control.core.compiled import lanes
from nt_event_control.core.metrics import metrics_spec
from nt_event_control.core.simulator import build_loop
from nt_event_control.simplefoc.protocol import CommanderConfig
import numpy as np
import pytest


pytestmark = pytest.mark.skipif(not jit.enabled(), reason='numba not available')

# the PMSM scenario in 0.6 s: speed step at 0.2 s, load step at 0.4 s
SHORT = {
    'duration_s': 0.6,
    'reference_times_s': [0.0, 0.2],
    'load_times_s': [0.0, 0.4],
    'metrics_transient_s': 0.1,
}
CASES = {
    # more than one batch (the last one with spare lanes); motors and gains differ per lane
    'pmsm': (
        'pmsm.yaml',
        SHORT,
        [
            {'m': m, 'm_bar': mb, 'epsilon': eps, 'rotor_inertia_kgm2': j}
            for m in (0.0, 0.05, 0.2, 0.8)
            for mb, eps in ((1.2, 300.0), (2.0, 100.0))
            for j in (7.066e-6, 1.4e-5)
        ]
        + [{'m': 0.0, 'm_bar': 0.0}],  # no tanh term
    ),
    'pmsm_noise_free': (
        'pmsm.yaml',
        dict(SHORT, speed_noise_rpm=0.0, current_noise_a=0.0),
        [{'m': 0.1}, {'m': 0.4}],
    ),
    # the current limit acting, a drive that trips and coasts, and one that does not
    'simplefoc': (
        'simplefoc.yaml',
        {'load_torque_nm': [0.0, 0.5], 'duration_s': 11.0},
        [
            {'current_limit_a': 7.0},
            {'current_limit_a': 21.0, 'm': 0.0, 'm_bar': 0.0},
            {'current_limit_a': 0.0, 'm': 0.0},
            {'current_limit_a': 0.0, 'm': 0.2},
        ],
    ),
}


def _prepared(name, base, configs):
    cache: dict = {}
    runs = []
    for config in configs:
        p = load(name, **{**base, **config})
        n = int(round(p['duration_s'] * p['sample_rate_hz'])) + 1
        runs.append(compiled_run.prepare(build_loop(p, compiled=True, cache=cache), n))
    ms = metrics_spec(runs[0].meta, runs[0].n_samples, p['metrics_transient_s'], 20.0)
    window = int(round(0.1 * p['sample_rate_hz']))
    return runs, ms, sweep.wire_thresholds(CommanderConfig(), window)


@pytest.mark.parametrize('case', sorted(CASES))
def test_lanes_give_each_configuration_its_own_run_exactly(case):
    name, base, configs = CASES[case]
    runs, ms, wt = _prepared(name, base, configs)
    keys = {lanes.lane_key(r, ms, wt) for r in runs}
    assert len(keys) == 1 and None not in keys
    noise = runs[0].noise_table() if runs[0].noise_key() is not None else None
    batches = lanes.make_batches(runs, ms, wt)
    assert len(batches) == -(-len(runs) // lanes.LANES)
    got = [r for b in batches for r in lanes.run_lanes(b, noise)]
    want = []
    for run in runs:  # after the lanes: they must not have changed the runs' arrays
        _, acc, wacc = run.run(record='none', metrics=ms, wire=wt, noise=noise)
        want.append((acc, wacc[: L.WA_RING], run.counts()))
    assert len(got) == len(want) == len(configs)
    for i, ((acc, wacc, counts), (acc2, wacc2, counts2)) in enumerate(zip(want, got)):
        assert counts2 == counts, (i, configs[i])
        assert np.array_equal(acc2, acc, equal_nan=True), (i, configs[i], acc2 - acc)
        assert np.array_equal(wacc2, wacc), (i, configs[i])
    triggers = [c['trigger_count'] for _, _, c in want]
    assert len(set(triggers)) > 1  # the configurations differ
    if case == 'simplefoc':
        assert want[0][2]['current_limited_samples'] > 0
        assert [c['drive_tripped'] for _, _, c in want] == [False, False, True, True]


def test_lanes_are_grouped_by_what_they_share():
    runs, ms, wt = _prepared('pmsm.yaml', SHORT, [{'m': 0.2}, {'reference_times_s': [0.0, 0.3]}])
    assert lanes.lane_key(runs[0], ms, wt) != lanes.lane_key(runs[1], ms, wt)
    baseline = {
        'controller_type': 'baseline',
        'baseline_gains': [2000.0, 2000.0],
        'baseline_filter_bandwidths': [2000.0],
    }
    base, _, _ = _prepared('pmsm.yaml', SHORT, [baseline])
    assert lanes.lane_key(base[0], ms, wt) is None  # the baseline runs one at a time
    arm, ms_arm, _ = _prepared('robot_arm.yaml', {'duration_s': 0.1}, [{}])
    assert lanes.lane_key(arm[0], ms_arm, wt) is None


@pytest.mark.parametrize(
    'body,words',
    [
        ('    return a.shape[0]\n', 'used other than indexed'),
        ('    return a[1:3]\n', 'single index'),
        ('    a = i\n    return 0.0\n', 'assigned'),
        ('    return len(a)\n', 'passed to len()'),
    ],
)
def test_a_kernel_the_rewrite_cannot_handle_is_refused(body, words):
    gen = lanes._Generator(lanes._functions([f'def f(a, i):\n{body}']))
    with pytest.raises(lanes.LaneUnsupported, match=words):
        gen.variant('f', (True, False))


def _loop_source():
    from nt_event_control.core.compiled import loops

    return jit.kernel_source(loops)


def test_the_lane_loop_is_the_single_runs_loop_specialized():
    """The sweep writes loops.loop_pmsm for its lanes: the record and the baseline folded away."""
    runs, ms, wt = _prepared('pmsm.yaml', SHORT, [{}])
    rows = lanes.layout(runs[0], int(wt[L.WT_WINDOW]))
    text, _ = lanes.lane_source(runs[0].modules, rows)
    loop = lanes._functions([text])[lanes.ROOT]
    body = _names_in(loop)
    assert 'record' not in body and 'baseline_step' not in body and 'tanh' in body
    # what the lanes do not share went into the buffer; what they share stayed an argument
    params = [a.arg for a in loop.args.args]
    assert params[:2] == ['k0', 'k1'] and params[-1] == lanes.BUFFER
    assert not set(params) & set(lanes.LANE_ARRAYS)
    assert 'kind' not in params and 'rec' not in params


def _names_in(fdef):
    import ast

    return {n.id for n in ast.walk(fdef) if isinstance(n, ast.Name)} | {
        n.attr for n in ast.walk(fdef) if isinstance(n, ast.Attribute)
    }


@pytest.mark.parametrize(
    'old,new,words',
    [
        # a pass-1 local read in pass 3: with 16 lanes it would be the last lane's speed
        ('sc[SC_SPEED] * rpm', 'speed * rpm', "'speed'"),
        # and read after the passes
        ('    ul[UL_REF] = ri\n', '    ul[UL_REF] = ri\n    ul[UL_LOAD] = x0[0]\n', "'x0'"),
    ],
)
def test_a_value_carried_between_passes_in_a_local_is_refused(old, new, words):
    text = _loop_source()
    assert old in text
    loop = lanes._functions([text.replace(old, new, 1)])[lanes.ROOT]
    lanes._check_passes(lanes._functions([text])[lanes.ROOT])  # the shipped loop passes
    with pytest.raises(lanes.LaneUnsupported, match=words):
        lanes._check_passes(loop)
