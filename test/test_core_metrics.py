# SPDX-FileCopyrightText: 2026 nt_event_control maintainers
# SPDX-License-Identifier: Apache-2.0

"""
The compiled metrics equal the numpy reference; accumulated in a run they equal summarize().

Also: the compiled path falls back to plain Python, with a warning, when a part cannot
be compiled.
"""

import math
import warnings

from conftest import load
from nt_event_control.core.build import build_observer
from nt_event_control.core.compiled import codegen
from nt_event_control.core.compiled import compiled_run
from nt_event_control.core.compiled import jit
from nt_event_control.core.metrics import metrics_from_accumulators
from nt_event_control.core.metrics import metrics_spec
from nt_event_control.core.metrics import summarize
from nt_event_control.core.metrics import summarize_reference
from nt_event_control.core.simulator import build_loop
from nt_event_control.core.simulator import simulate
import numpy as np
import pytest


pytestmark = pytest.mark.skipif(not jit.enabled(), reason='numba not available')

CASES = [
    ('pmsm.yaml', {}),
    ('pmsm.yaml', {'m': 0.4}),
    ('pmsm.yaml', {'m': 0.8, 'noise_seed': 3}),
    ('pmsm.yaml', {'duration_s': 0.3}),  # no load step in the run
    ('pmsm_paper_literal.yaml', {}),
    ('robot_arm.yaml', {}),
    ('robot_arm.yaml', {'controller_type': 'baseline'}),
]


def _args(p):
    return p['metrics_transient_s'], p.get('metrics_recovery_band_rpm', 5.0)


@pytest.mark.parametrize('cfg,ov', CASES)
def test_compiled_metrics_equal_the_numpy_reference(cfg, ov):
    p = load(cfg, **ov)
    tr = simulate(p)
    got, ref = summarize(tr, *_args(p)), summarize_reference(tr, *_args(p))
    assert list(got) == list(ref)
    for key, want in ref.items():
        value = got[key]
        if isinstance(want, float) and isinstance(value, float):
            assert math.isclose(value, want, rel_tol=1e-9, abs_tol=1e-12), (key, value, want)
        else:
            assert value == want, key


@pytest.mark.parametrize('cfg,ov', CASES[:4] + CASES[5:6])
def test_metrics_accumulated_in_a_run_equal_summarize_of_its_trace_exactly(cfg, ov):
    p = load(cfg, **ov)
    tr = simulate(p)
    run = compiled_run.prepare(build_loop(p), tr.t.size)
    ms = metrics_spec(run.meta, tr.t.size, *_args(p))
    none, acc, _ = run.run(record='none', metrics=ms)
    assert none is None
    m = metrics_from_accumulators(acc, ms)
    if run.pmsm:
        m['voltage_clipped_samples'] = run.counts()['voltage_clipped_samples']
    assert m == summarize(tr, *_args(p))


def test_a_part_that_does_not_compile_falls_back_to_the_reference_with_a_warning(monkeypatch):
    p = load('pmsm.yaml', duration_s=0.05)

    def broken(model, *_):
        raise codegen.CodegenError('test: this model cannot be compiled')

    monkeypatch.setattr(codegen, 'observer_kernels', broken)
    jit._state.get('warned', set()).clear()
    with pytest.warns(RuntimeWarning, match='observer bank: compiled path unavailable'):
        bank = build_observer(p)
    assert not bank.compiled
    with pytest.raises(jit.JitUnavailable, match='cannot be compiled'):
        build_observer(p, compiled=True)
    with warnings.catch_warnings():
        warnings.simplefilter('ignore', RuntimeWarning)
        tr = simulate(p)  # the objects loop: no module for this model, compiled or not
    ref = simulate(p, compiled=False)
    assert tr.meta['compiled'] is False
    assert np.array_equal(tr.fired, ref.fired) and np.array_equal(tr.u, ref.u)


def test_a_loop_that_does_not_compile_falls_back_to_the_reference(monkeypatch):
    p = load('pmsm.yaml', duration_s=0.05)
    ref = simulate(p, compiled=False)

    def failing(self, *a, **k):
        raise compiled_run.CompileFailed('test: no loop today')

    monkeypatch.setattr(compiled_run.CompiledRun, 'run', failing)
    jit._state.get('warned', set()).clear()
    loop = build_loop(p)
    with pytest.warns(RuntimeWarning, match='closed loop: compiling failed'):
        tr = simulate(p, loop=loop)
    assert not loop.observer.compiled and not loop.controller.compiled
    assert np.array_equal(tr.fired, ref.fired) and np.array_equal(tr.u, ref.u)
    with pytest.raises(jit.JitUnavailable, match='no loop today'):
        simulate(p, compiled=True)
