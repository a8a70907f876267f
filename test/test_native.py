# SPDX-FileCopyrightText: 2026 nt_event_control maintainers
# SPDX-License-Identifier: Apache-2.0

"""
The fast paths give the same doubles: native library, cached prepared runs, shared noise.

* the loop kernel as a native library (core/native.py) against numba's own run of it;
* the offline CLI's second run of a parameter set (core/run_cache.py: no sympy, scipy or
  numba) against its first (built, numba);
* the sweep's shared sensor-noise table against drawing the noise in the loop.
"""

import json
import os
import subprocess
import sys

from conftest import CONFIG
from conftest import load
from conftest import ROOT
from nt_event_control import offline
from nt_event_control.core import compiled_run
from nt_event_control.core import jit
from nt_event_control.core import native
from nt_event_control.core import run_cache
from nt_event_control.core.simulator import build_loop
import numpy as np
import pytest


pytestmark = pytest.mark.skipif(not jit.enabled(), reason='numba not available')
needs_cc = pytest.mark.skipif(native.compiler() is None, reason='no C compiler')

PMSM_SHORT = {'duration_s': 0.3, 'reference_times_s': [0.0, 0.1], 'load_times_s': [0.0, 0.2]}
CASES = {
    'pmsm': ('pmsm.yaml', PMSM_SHORT),
    'pmsm_m0.4_mbar2': ('pmsm.yaml', dict(PMSM_SHORT, m=0.4, m_bar=2.0)),
    'pmsm_baseline': (
        'pmsm.yaml',
        dict(
            PMSM_SHORT,
            controller_type='baseline',
            baseline_gains=[2000.0, 2000.0],
            baseline_filter_bandwidths=[2000.0],
        ),
    ),
    'robot_arm': ('robot_arm.yaml', {'duration_s': 2.0}),
    'robot_arm_baseline': ('robot_arm.yaml', {'duration_s': 2.0, 'controller_type': 'baseline'}),
    'simplefoc_tripped': (
        'simplefoc.yaml',
        {'duration_s': 0.3, 'load_torque_nm': [0.0, 0.5], 'current_limit_a': 0.0, 'm': 0.0},
    ),
}


def _prepared(name, overrides):
    p = load(name, **overrides)
    n = int(round(p['duration_s'] * p['sample_rate_hz'])) + 1
    return p, compiled_run.prepare(build_loop(p, compiled=True), n)


def _assert_same(a, b):
    assert np.array_equal(a.fired, b.fired)
    for f in ('y', 'y_ref', 'x', 'xstar', 'estimates', 'w', 'u', 'saturated'):
        assert np.array_equal(getattr(a, f), getattr(b, f), equal_nan=True), f
    assert a.signals.keys() == b.signals.keys()
    for k in a.signals:
        assert np.array_equal(a.signals[k], b.signals[k], equal_nan=True), k


@needs_cc
@pytest.mark.parametrize('case', sorted(CASES))
def test_native_library_runs_the_same_doubles_as_numba(case):
    name, overrides = CASES[case]
    _, ref = _prepared(name, overrides)
    _, nat = _prepared(name, overrides)
    path = nat.build_native()
    kernel = native.load(path, nat.native_descriptor())
    want, acc_a, _ = ref.run()
    got, acc_b, _ = nat.run(native=kernel)
    assert got.meta['native'] and not want.meta['native']
    _assert_same(want, got)
    assert nat.counts() == ref.counts()
    assert int(want.fired.sum()) == ref.counts()['trigger_count'] > 0
    # chunks (the progress bar's) continue where the last one stopped
    _, chunked = _prepared(name, overrides)
    got2, _, _ = chunked.run(progress=lambda done, total: None, native=kernel)
    _assert_same(want, got2)


def test_native_refuses_arguments_of_another_layout():
    _, run = _prepared('pmsm.yaml', PMSM_SHORT)
    if native.compiler() is None:
        pytest.skip('no C compiler')
    kernel = native.load(run.build_native(), run.native_descriptor())
    with pytest.raises(ValueError, match='arguments'):
        kernel.bind((1.0, 2.0))
    args = list(run.common + run.scenario + run._no_records())
    args[2] = args[2].astype(np.float32)  # lp
    with pytest.raises(TypeError, match='argument 0'):
        kernel.bind(tuple(args))


@pytest.mark.parametrize('case', ['pmsm', 'pmsm_m0.4_mbar2', 'pmsm_baseline'])
def test_shared_noise_table_gives_the_run_drawn_in_the_loop(case):
    name, overrides = CASES[case]
    _, drawn = _prepared(name, overrides)
    _, tabled = _prepared(name, overrides)
    _, other = _prepared(name, dict(overrides, m=0.7, m_bar=1.5))
    assert tabled.noise_key() == other.noise_key() is not None  # m does not change the noise
    table = other.noise_table()
    want, acc_a, _ = drawn.run(metrics=np.zeros(9))
    got, acc_b, _ = tabled.run(metrics=np.zeros(9), noise=table)
    _assert_same(want, got)
    assert np.array_equal(acc_a, acc_b)
    assert tabled.counts() == drawn.counts()
    # the noise is really there: a noise-free run differs and has no key
    _, quiet = _prepared(name, dict(overrides, speed_noise_rpm=0.0, current_noise_a=0.0))
    assert quiet.noise_key() is None
    assert not np.array_equal(quiet.run()[0].y, want.y)
    _, seed = _prepared(name, dict(overrides, noise_seed=12345))
    assert seed.noise_key() != tabled.noise_key()


def test_offline_cli_second_run_comes_from_the_cache_with_the_same_outputs(tmp_path, capsys):
    args = ['--params-file', os.path.join(CONFIG, 'pmsm.yaml')]
    sets = ['--set', 'm=0.35', '--set', 'reference_times_s=[0.0, 0.1]']
    sets += ['--set', 'load_times_s=[0.0, 0.2]', '--duration', '0.3', '--progress', 'off']
    p = offline.resolve_cli(
        args[1], ['m=0.35', 'reference_times_s=[0.0, 0.1]', 'load_times_s=[0.0, 0.2]'], None, 0.3
    )
    key_path = os.path.join(jit.cache_dir(), 'runs', run_cache.entry_key(p, 6001) + '.pkl')
    if os.path.exists(key_path):
        os.unlink(key_path)
    outs = []
    for i in range(2):
        out = tmp_path / f'run{i}'
        assert offline.main(args + sets + ['--out', str(out)]) == 0
        err = capsys.readouterr().err
        outs.append((out, err))
    assert 'build and kernel load' in outs[0][1]
    assert 'prepared run from the cache' in outs[1][1]
    assert os.path.exists(key_path)
    if native.compiler() is not None:
        assert 'samples, native)' in outs[1][1]
    assert outs[0][1].splitlines()[0] == outs[1][1].splitlines()[0]  # the P-check line
    m = [json.loads((o / 'metrics.json').read_text()) for o, _ in outs]
    assert m[0] == m[1] and m[0]['samples'] == 6001 and m[0]['triggers'] > 0
    z = [np.load(o / 'run.npz') for o, _ in outs]
    assert sorted(z[0].files) == sorted(z[1].files)
    for k in z[0].files:
        assert np.array_equal(z[0][k], z[1][k], equal_nan=True), k
    # another value of a parameter is another entry (built and checked again)
    bad = offline.main(args + sets[:-2] + ['--set', 'm=-1', '--out', str(tmp_path / 'bad')])
    assert bad == 2


def test_offline_cli_cached_path_imports_neither_sympy_scipy_nor_numba(tmp_path):
    args = ['--params-file', os.path.join(CONFIG, 'pmsm.yaml'), '--duration', '0.3']
    args += ['--progress', 'off', '--out', str(tmp_path / 'o')]
    env = dict(os.environ, PYTHONPATH=ROOT + os.pathsep + os.environ.get('PYTHONPATH', ''))
    probe = (
        'import sys, runpy; sys.argv = ["offline"] + sys.argv[1:]\n'
        'try:\n'
        '    runpy.run_module("nt_event_control.offline", run_name="__main__")\n'
        'except SystemExit as e:\n'
        '    assert not e.code, e.code\n'
        'heavy = [m for m in ("sympy", "scipy", "numba") if m in sys.modules]\n'
        'print("HEAVY", ",".join(heavy))\n'
    )
    first = subprocess.run(
        [sys.executable, '-c', probe, *args], env=env, capture_output=True, text=True
    )
    assert first.returncode == 0, first.stderr
    second = subprocess.run(
        [sys.executable, '-c', probe, *args], env=env, capture_output=True, text=True
    )
    assert second.returncode == 0, second.stderr
    assert 'prepared run from the cache' in second.stderr
    heavy = second.stdout.strip().splitlines()[-1]
    if native.compiler() is not None:
        assert heavy == 'HEAVY', heavy
    else:
        assert 'sympy' not in heavy and 'scipy' not in heavy, heavy
