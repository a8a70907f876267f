# SPDX-FileCopyrightText: 2026 nt_event_control maintainers
# SPDX-License-Identifier: Apache-2.0

"""The sweep: grids, rows equal to single offline runs, link figures, bad input, Dask."""

import json
import math
import os
import socket

from conftest import CONFIG
from conftest import load
from nt_event_control import offline
from nt_event_control import sweep
from nt_event_control.core.compiled import jit
from nt_event_control.core.simulator import simulate
from nt_event_control.simplefoc.protocol import CommanderConfig
import numpy as np
import pytest


pytestmark = pytest.mark.skipif(not jit.enabled(), reason='numba not available')

PMSM = os.path.join(CONFIG, 'pmsm.yaml')
# 0.6 s with the speed step at 0.2 s and the load step at 0.4 s: every metric has a value
SHORT = [
    '--duration',
    '0.6',
    '--set',
    'reference_times_s=[0.0, 0.2]',
    '--set',
    'load_times_s=[0.0, 0.4]',
    '--set',
    'metrics_transient_s=0.1',
]
# 8 configurations: enough for one batch of lanes (core/compiled/lanes.py, MIN_BATCH)
GRID = ['--grid', 'm=0.2,0.4', '--grid', 'm_bar=1.2,2.0', '--grid', 'epsilon=100,300']


def _sweep(tmp_path, *args, name='sw'):
    out = tmp_path / name
    rc = sweep.main(['--params-file', PMSM, '--out', str(out), '--progress', 'off', *args])
    return rc, out


def test_grid_syntax():
    name, values = sweep.parse_grid('m=0:0.8:0.05')
    assert name == 'm' and len(values) == 17 and values[0] == 0.0 and values[-1] == 0.8
    assert values[3] == 0.15  # no 0.15000000000000002
    assert sweep.parse_grid('m_bar=1.2,2.0') == ('m_bar', [1.2, 2.0])
    assert sweep.parse_grid('gain_K=[[2.5, 3.0], [4, 4]]') == ('gain_K', [[2.5, 3.0], [4, 4]])
    assert sweep.parse_grid('noise_seed=0,1,2') == ('noise_seed', [0, 1, 2])
    grid = sweep.configurations([('m', [0.1, 0.2]), ('m_bar', [1.0, 2.0])], None)
    assert grid == [
        {'m': 0.1, 'm_bar': 1.0},
        {'m': 0.1, 'm_bar': 2.0},
        {'m': 0.2, 'm_bar': 1.0},
        {'m': 0.2, 'm_bar': 2.0},
    ]
    with_list = sweep.configurations([('m', [0.1])], [{'epsilon': 1.0}, {'epsilon': 2.0}])
    assert with_list == [{'epsilon': 1.0, 'm': 0.1}, {'epsilon': 2.0, 'm': 0.1}]


def test_wire_thresholds_count_exactly_the_protocols_target_lines():
    from nt_event_control.core import kernels
    from nt_event_control.core import layouts

    for cfg in (CommanderConfig(), CommanderConfig(motor_letter='A', eol='\r', target_decimals=1)):
        wt = sweep.wire_thresholds(cfg, 10)
        first = layouts.WT_THRESHOLDS
        thresholds = wt[first:]
        edges = [x for th in thresholds for x in (th, np.nextafter(th, 0.0))]
        vals = list(np.random.default_rng(1).uniform(-120.0, 120.0, 5000)) + edges + [0.0, -0.0]
        for v in vals:
            assert kernels.wire_bytes(wt, float(v)) == len(cfg.target(float(v))), v


@pytest.fixture(scope='module')
def small(tmp_path_factory):
    tmp = tmp_path_factory.mktemp('small')
    rc, out = _sweep(tmp, *GRID, *SHORT, '--jobs', '2')
    assert rc == 0
    return tmp, json.loads((out / 'sweep.json').read_text())


def test_small_sweep_rows_equal_single_offline_runs_exactly(small):
    tmp, doc = small
    rows = doc['rows']
    assert [(r['m'], r['m_bar'], r['epsilon']) for r in rows] == [
        (m, mb, eps) for m in (0.2, 0.4) for mb in (1.2, 2.0) for eps in (100, 300)
    ]
    assert doc['configurations_in_lanes'] == 8  # side by side in one call (core/compiled/lanes.py)
    cfg = CommanderConfig()
    for r in rows:
        out = tmp / f"single{r['index']}"
        sets = ['--set', f"m={r['m']}", '--set', f"m_bar={r['m_bar']}"]
        sets += ['--set', f"epsilon={r['epsilon']}"]
        assert offline.main(['--params-file', PMSM, *SHORT, *sets, '--out', str(out)]) == 0
        single = json.loads((out / 'metrics.json').read_text())
        single.pop('max_abs_error_window')
        for key, value in single.items():
            if key in ('controller_type', 'model'):
                continue
            assert r[key] == value, (r['index'], key, r[key], value)
        assert single['speed_dip_rpm'] is not None and 'recovery_time_s' in single
        # link figures, from the single run's trace with the protocol's own formatter
        p = load(
            'pmsm.yaml',
            m=r['m'],
            m_bar=r['m_bar'],
            epsilon=r['epsilon'],
            duration_s=0.6,
            reference_times_s=[0.0, 0.2],
            load_times_s=[0.0, 0.4],
        )
        tr = simulate(p)
        per_sample = np.array(
            [len(cfg.target(float(u))) if f else 0 for u, f in zip(tr.u, tr.fired)]
        )
        span = tr.t.size / p['sample_rate_hz']
        assert r['h2d_bytes'] == int(per_sample.sum())
        assert r['updates_per_s'] == int(tr.fired.sum()) / span
        assert r['h2d_bit_s'] == 10 * int(per_sample.sum()) / span
        w = 2000
        csum = np.concatenate(([0], np.cumsum(per_sample)))
        assert r['h2d_peak_bit_s_100ms'] == 10 * float(np.max(csum[w:] - csum[:-w])) / 0.1
        fsum = np.concatenate(([0], np.cumsum(tr.fired)))
        assert r['updates_per_s_peak_100ms'] == float(np.max(fsum[w:] - fsum[:-w])) / 0.1


def test_outputs_table_figure_and_pareto(small):
    tmp, doc = small
    out = tmp / 'sw'
    header = (out / 'sweep.csv').read_text().splitlines()[0].split(',')
    assert header[:3] == ['index', 'm', 'm_bar'] and 'h2d_bit_s' in header
    assert (out / 'tradeoff.png').stat().st_size > 10000
    rows = doc['rows']
    front = [r for r in rows if r['pareto_speed_error_rms_rpm']]
    assert front
    for r in front:  # nobody is at least as good in both and better in one
        for o in rows:
            better = (
                o['h2d_peak_bit_s_100ms'] <= r['h2d_peak_bit_s_100ms']
                and o['speed_error_rms_rpm'] <= r['speed_error_rms_rpm']
                and (o['h2d_peak_bit_s_100ms'], o['speed_error_rms_rpm'])
                != (r['h2d_peak_bit_s_100ms'], r['speed_error_rms_rpm'])
            )
            assert not better


def test_budget_recommends_the_best_tracking_that_fits(tmp_path, small, capsys):
    _, doc = small
    rows = doc['rows']
    budget = sorted(r['h2d_peak_bit_s_100ms'] for r in rows)[1]  # two configurations fit
    rc, out = _sweep(
        tmp_path, *GRID, *SHORT, '--budget-bps',
        str(budget), '--jobs', '1',
    )  # fmt: skip
    assert rc == 0
    rec = json.loads((out / 'sweep.json').read_text())['recommendations'][0]
    fits = [r for r in rows if r['h2d_peak_bit_s_100ms'] <= budget]
    best = min(fits, key=lambda r: r['speed_error_rms_rpm'])
    assert rec['met'] and rec['index'] == best['index']
    assert 'best speed_error_rms_rpm' in capsys.readouterr().out


def test_budget_nobody_meets_reports_the_closest_and_exits_2(tmp_path, small, capsys):
    _, doc = small
    rc, out = _sweep(
        tmp_path, *GRID, *SHORT,
        '--budget-updates-per-s', '1', '--jobs', '1',
    )  # fmt: skip
    assert rc == 2
    err = capsys.readouterr().err
    closest = min(doc['rows'], key=lambda r: r['updates_per_s_peak_100ms'])
    assert 'no configuration meets it; the closest is' in err
    assert f"m={closest['m']!r}, m_bar={closest['m_bar']!r}, epsilon={closest['epsilon']!r}" in err
    rec = json.loads((out / 'sweep.json').read_text())['recommendations'][0]
    assert not rec['met'] and rec['index'] == closest['index']  # the table is complete


@pytest.mark.parametrize(
    'args,words',
    [
        (['--grid', 'm=0.2,0.3,-0.1'], ["'m'", '-0.1', 'configuration 2']),
        (['--grid', 'm=0.2,1.5'], ["'m_bar'", 'm=1.5']),
        (['--grid', 'm=0.2,abc'], ["'m'", "'abc'"]),
        (['--grid', 'mm=1,2'], ["'mm'", 'unknown parameter']),
        (['--grid', 'epsilon=1:0:0.1'], ['epsilon', 'empty grid']),
        (['--grid', 'm='], ['m', 'empty grid']),
        (['--grid', 'm=0:1:0'], ['m', 'step must be > 0']),
        (['--grid', 'm=0.2', '--grid', 'm=0.3'], ['m', 'given twice']),
        ([], ['nothing to sweep']),
        (['--grid', 'm=0.2', '--budget-bps', '-5'], ['--budget-bps', '> 0']),
        (['--grid', 'm=0.2', '--objective', 'speed'], ['--objective', 'speed_error_rms_rpm']),
    ],
)
def test_bad_input_exits_2_naming_it_and_writes_nothing(tmp_path, capsys, args, words):
    rc, out = _sweep(tmp_path, *args, '--duration', '0.05')
    assert rc == 2
    err = capsys.readouterr().err
    assert len(err.strip().splitlines()) == 1 and err.startswith('error: '), err
    for w in words:
        assert w in err, (w, err)
    assert not out.exists()


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(('127.0.0.1', 0))
        return s.getsockname()[1]


def test_unreachable_scheduler_exits_2_and_writes_nothing(tmp_path, capsys):
    pytest.importorskip('distributed')
    address = f'tcp://127.0.0.1:{_free_port()}'
    rc, out = _sweep(
        tmp_path, '--grid', 'm=0.2', '--duration', '0.05', '--scheduler', address,
        '--scheduler-timeout', '2',
    )  # fmt: skip
    assert rc == 2
    err = capsys.readouterr().err
    assert err.startswith('error: --scheduler') and address in err and 'cannot reach' in err
    assert not out.exists()


def test_sweep_on_a_local_dask_cluster_gives_the_same_rows(tmp_path, small):
    distributed = pytest.importorskip('distributed')
    _, doc = small
    with distributed.LocalCluster(
        n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None
    ) as cluster:
        rc, out = _sweep(
            tmp_path, *GRID, *SHORT,
            '--scheduler', cluster.scheduler_address,
        )  # fmt: skip
    assert rc == 0
    got = json.loads((out / 'sweep.json').read_text())
    assert got['workers'].startswith('dask ')
    assert got['rows'] == doc['rows']


def test_non_pmsm_sweep_uses_iae(tmp_path):
    out = tmp_path / 'arm'
    rc = sweep.main(
        ['--params-file', os.path.join(CONFIG, 'robot_arm.yaml'), '--grid', 'm=0.5,1.0',
         '--duration', '2', '--out', str(out), '--progress', 'off', '--jobs', '1'],
    )  # fmt: skip
    assert rc == 0
    doc = json.loads((out / 'sweep.json').read_text())
    assert doc['objective'] == 'iae' and all(math.isfinite(r['iae']) for r in doc['rows'])
    assert doc['configurations_in_lanes'] == 0  # one at a time in the compiled loop
