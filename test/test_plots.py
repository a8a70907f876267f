# SPDX-FileCopyrightText: 2026 nt_event_control maintainers
# SPDX-License-Identifier: Apache-2.0
"""The actuation-rate figure: commands per window, counted from a run's trigger instants."""

import os

from nt_event_control.core.trace import Trace
from nt_event_control.plots import actuation_rate
from nt_event_control.plots import plot_pmsm_runs
import numpy as np


def _trace(fired, dt=1e-3, meta=None):
    n = len(fired)
    t = np.arange(n) * dt
    z = np.zeros(n)
    nanx = np.full((n, 2), np.nan)
    meta = {'dt': dt, 'reference_changes_s': [0.25], 'load_changes_s': [0.35], **(meta or {})}
    signals = {
        'speed_rpm': z,
        'speed_ref_rpm': z,
        'i_q_a': z,
        'u_q_applied_v': z,
        'load_torque_nm': z,
    }
    return Trace(
        t,
        z,
        z,
        np.column_stack([z, z]),
        nanx,
        np.zeros((n, 0)),
        z,
        z,
        np.asarray(fired, dtype=bool),
        np.zeros(n, dtype=bool),
        signals,
        meta,
    )


def test_actuation_rate_counts_the_commands_of_each_whole_window():
    fired = np.zeros(450, dtype=bool)  # 0.45 s at 1 kHz: four whole 100 ms windows and a half
    fired[[0, 5, 99]] = True  # window 0: 3
    fired[100:200] = True  # window 1: every sample, the periodic rate
    fired[250] = True  # window 2: 1 (the reference step)
    fired[420:450] = True  # the half window at the end is left out
    starts, counts, per_window = actuation_rate(_trace(fired))
    assert per_window == 100
    assert counts.tolist() == [3, 100, 1, 0]
    assert np.allclose(starts, [0.0, 0.1, 0.2, 0.3])


def test_a_run_shorter_than_a_window_is_one_window():
    fired = np.array([True, False, True, True, False])
    starts, counts, per_window = actuation_rate(_trace(fired))
    assert (per_window, counts.tolist(), starts.tolist()) == (5, [3], [0.0])


def test_the_triggers_figure_is_written_for_several_runs(tmp_path):
    fired = np.zeros(1000, dtype=bool)
    fired[::3] = True
    runs = {'m = 0 V': _trace(np.ones(1000, dtype=bool)), 'm = 0.2 V': _trace(fired)}
    paths = plot_pmsm_runs(runs, str(tmp_path), prefix='t')
    triggers = os.path.join(str(tmp_path), 't_triggers.png')
    assert triggers in paths and os.path.getsize(triggers) > 10_000


def test_the_step_figures_follow_the_run_not_the_paper():
    from nt_event_control.plots import _step_windows

    n, dt = 1000, 1e-3
    tr = _trace(np.zeros(n, dtype=bool))
    t = np.arange(n) * dt
    tr.signals['speed_ref_rpm'] = np.where(t < 0.25, 490.0, 1170.0)
    tr.signals['load_torque_nm'] = np.where(t < 0.35, 0.0, 0.628)
    windows = _step_windows(tr)
    titles = [w[2] for w in windows]
    assert titles == ['reference step 490 -> 1170 rpm', 'load step 0 -> 0.628 N m']
    assert np.allclose([w[:2] for w in windows], [(0.2, 0.5), (0.3, 0.6)])
    # a run without a step (a constant reference, no load change) has one window: the whole run
    tr.meta['reference_changes_s'], tr.meta['load_changes_s'] = [], []
    assert _step_windows(tr) == [(0.0, t[-1], 'speed')]


def test_a_recording_finds_its_reference_step_in_the_held_reference():
    from nt_event_control.plots import _step_windows

    n, dt = 12_000, 1e-3
    tr = _trace(np.zeros(n, dtype=bool))
    del tr.meta['reference_changes_s'], tr.meta['load_changes_s']  # as plot_bag builds it
    del tr.signals['load_torque_nm']
    t = np.arange(n) * dt
    ref = np.where(t < 8.0, 500.0, 1500.0)
    ref[:30] = np.nan  # before the first state message
    tr.signals['speed_ref_rpm'] = ref
    windows = _step_windows(tr)
    assert windows[0][2] == 'reference step 500 -> 1500 rpm'
    assert np.allclose(windows[0][:2], (7.95, 8.25))
    assert np.allclose(windows[1][:2], (9.95, 10.25))
