# SPDX-FileCopyrightText: 2026 nt_event_control maintainers
# SPDX-License-Identifier: Apache-2.0

"""
Figures of merit of a run: resource use (triggers, inter-event times) and tracking.

:func:`summarize` accumulates them sample by sample with the compiled
:func:`.kernels.metrics_update` -- the very function a compiled run (the sweep) calls in its
loop, so a sweep's rows and single runs agree to the last bit.  :func:`summarize_reference` is
the numpy formulation of the same definitions (independent of the kernels, and the fallback
without numba); they agree to rounding (summation order), ``test_core_metrics.py``.
"""

from __future__ import annotations

import math

import numpy as np

from . import layouts as L


def _window_mask(t: np.ndarray, starts, transient_s: float) -> np.ndarray:
    """Return True where t is not within transient_s after any of ``starts``."""
    keep = np.ones(t.shape, dtype=bool)
    for s in starts:
        keep &= ~((t >= s - 1e-12) & (t < s + transient_s - 1e-12))
    return keep


def metrics_spec(
    meta: dict,
    n_samples: int,
    transient_s: float = 1.0,
    recovery_band_rpm: float = 5.0,
    pre_window_s: float = 0.01,
) -> np.ndarray:
    """Return the spec array of :func:`.kernels.metrics_update` for a run of n_samples."""
    dt = meta['dt']
    t_end = (n_samples - 1) * dt
    starts = [0.0] + [float(c) for c in meta.get('reference_changes_s', [])]
    pmsm = 'load_changes_s' in meta
    t0 = t1 = math.nan
    loads = [c for c in meta.get('load_changes_s', []) if c <= t_end]
    if pmsm and loads:
        t0 = loads[0]
        later = [c for c in meta.get('reference_changes_s', []) if c > t0]
        t1 = later[0] if later else t_end + dt
    head = [dt, transient_s, recovery_band_rpm, 1.0 if pmsm else 0.0, t0, t1, pre_window_s]
    return np.array(head + [float(len(starts))] + starts, dtype=float)


def metrics_from_accumulators(acc: np.ndarray, ms: np.ndarray) -> dict:
    """Return the dict of :func:`summarize` from the accumulators of a run."""
    a = acc
    n = int(a[L.MA_SAMPLES])
    dt = float(ms[L.MS_DT])
    trig = int(a[L.MA_TRIGGERS])
    out = {
        'samples': n,
        'triggers': trig,
        'updates_saved_share': float(1.0 - trig / n),
        'min_inter_event_s': float(a[L.MA_MIN_GAP]) if trig >= 2 else None,
        'mean_inter_event_s': (
            float((a[L.MA_T_LAST] - a[L.MA_T_FIRST]) / (trig - 1)) if trig >= 2 else None
        ),
        'iae': float(a[L.MA_IAE] * dt),
        'max_abs_error': float(a[L.MA_MAX_ERR]) if a[L.MA_KEPT] > 0 else None,
        'max_abs_error_window': (
            f'excludes {float(ms[L.MS_TRANSIENT])} s after t=0 and after each reference change'
        ),
        'final_abs_error': float(a[L.MA_FINAL_ERR]),
        'control_energy': float(a[L.MA_ENERGY] * dt),
        'saturated_samples': int(a[L.MA_SATURATED]),
    }
    if not all(
        math.isfinite(v) for v in (out['iae'], out['final_abs_error'], out['control_energy'])
    ):
        out['diverged'] = True
    if ms[L.MS_PMSM] == 0.0:
        return out
    out['speed_dip_rpm'] = None
    out['recovery_time_s'] = None
    if a[L.MA_PRE_N] > 0 and a[L.MA_WIN_N] > 0:
        out['speed_before_load_rpm'] = float(a[L.MA_PRE])
        out['load_response_dip_rpm'] = float(a[L.MA_PRE] - a[L.MA_WIN_MIN])
        out['speed_dip_rpm'] = float(a[L.MA_WIN_DIP])
        if not a[L.MA_OUT_LAST]:
            back = float(a[L.MA_T_BACK] - ms[L.MS_T0]) if a[L.MA_OUT_ANY] else 0.0
            out['recovery_time_s'] = back
    kept = a[L.MA_KEPT]
    out['speed_error_rms_rpm'] = float(math.sqrt(a[L.MA_SQ_ERR_RPM] / kept)) if kept else None
    out['max_abs_i_q_a'] = float(a[L.MA_MAX_IQ])
    return out


def summarize(
    trace, transient_s: float = 1.0, recovery_band_rpm: float = 5.0, pre_window_s: float = 0.01
) -> dict:
    """
    Metrics of a :class:`~.simulator.Trace` as a JSON-ready dict (definitions: below).

    Compiled accumulation when numba is available, else :func:`summarize_reference`.
    """
    from .compiled import jit  # noqa: PLC0415 - the compiled accumulation, when there is numba

    if not jit.enabled():
        return summarize_reference(trace, transient_s, recovery_band_rpm, pre_window_s)
    ms = metrics_spec(trace.meta, trace.t.size, transient_s, recovery_band_rpm, pre_window_s)
    acc = np.zeros(L.MA_SIZE)
    sig = trace.signals
    empty = np.zeros(0)
    jit.generic_kernels().metrics_over_trace(
        acc,
        ms,
        np.ascontiguousarray(trace.t, dtype=float),
        np.ascontiguousarray(trace.y, dtype=float),
        np.ascontiguousarray(trace.y_ref, dtype=float),
        np.ascontiguousarray(trace.u, dtype=float),
        np.ascontiguousarray(trace.fired, dtype=np.bool_),
        np.ascontiguousarray(trace.saturated, dtype=np.bool_),
        np.ascontiguousarray(sig['speed_rpm'], dtype=float) if 'speed_rpm' in sig else empty,
        np.ascontiguousarray(sig['speed_ref_rpm'], dtype=float) if 'speed_rpm' in sig else empty,
        np.ascontiguousarray(sig['i_q_a'], dtype=float) if 'speed_rpm' in sig else empty,
    )
    out = metrics_from_accumulators(acc, ms)
    if 'speed_rpm' in sig:
        out['voltage_clipped_samples'] = int(trace.meta.get('voltage_clipped_samples', 0))
    return out


def summarize_reference(
    trace, transient_s: float = 1.0, recovery_band_rpm: float = 5.0, pre_window_s: float = 0.01
) -> dict:
    """
    Metrics of a :class:`~.simulator.Trace` as a JSON-ready dict (numpy; the reference).

    * ``samples``, ``triggers``, ``updates_saved_share`` (1 - triggers/samples);
    * ``min_inter_event_s``, ``mean_inter_event_s`` (null with fewer than 2 triggers);
    * ``iae``: integral of |y - y_r| dt over the run [output unit x s];
    * ``max_abs_error``: max |y - y_r| outside the first ``transient_s`` after start and
      after each reference change (load steps are inside the window);
    * ``final_abs_error``: |y - y_r| at the last sample;
    * ``control_energy``: integral of u^2 dt of the applied (transmitted) actuation
      [V^2 s for the PMSM];
    * PMSM (true, noise-free speed), in the window from the first load step to the next
      reference change or the end: ``speed_dip_rpm`` = largest shortfall below the
      reference; ``load_response_dip_rpm`` = mean speed over ``pre_window_s`` before the
      step minus the lowest speed after it (the load response without the steady
      offset an event-triggered hold leaves, which can be up to m / (n_p psi_f) rad/s);
      ``recovery_time_s`` = from the load step until the speed stays within
      ``recovery_band_rpm`` of the pre-step speed (null: never).
    """
    t = trace.t
    dt = trace.meta['dt']
    e = trace.y - trace.y_ref
    trig_t = t[trace.fired]
    gaps = np.diff(trig_t)
    keep = _window_mask(t, [0.0] + list(trace.meta.get('reference_changes_s', [])), transient_s)
    out = {
        'samples': int(t.size),
        'triggers': int(trace.fired.sum()),
        'updates_saved_share': float(1.0 - trace.fired.sum() / t.size),
        'min_inter_event_s': float(gaps.min()) if gaps.size else None,
        'mean_inter_event_s': float(gaps.mean()) if gaps.size else None,
        'iae': float(np.abs(e).sum() * dt),
        'max_abs_error': float(np.abs(e[keep]).max()) if keep.any() else None,
        'max_abs_error_window': (
            f'excludes {transient_s} s after t=0 and after each reference change'
        ),
        'final_abs_error': float(abs(e[-1])),
        'control_energy': float(np.square(trace.u).sum() * dt),
        'saturated_samples': int(trace.saturated.sum()),
    }
    if not all(
        math.isfinite(v) for v in (out['iae'], out['final_abs_error'], out['control_energy'])
    ):
        out['diverged'] = True
    sig = trace.signals
    if 'speed_rpm' in sig:
        err_rpm = sig['speed_ref_rpm'] - sig['speed_rpm']
        loads = [c for c in trace.meta.get('load_changes_s', []) if c <= t[-1]]
        out['speed_dip_rpm'] = None
        out['recovery_time_s'] = None
        speed = sig['speed_rpm']
        if loads:
            t0 = loads[0]
            later = [c for c in trace.meta.get('reference_changes_s', []) if c > t0]
            t1 = later[0] if later else t[-1] + dt
            before = (t >= t0 - pre_window_s - 1e-12) & (t < t0 - 1e-12)
            win = (t >= t0 - 1e-12) & (t < t1)
            if before.any() and win.any():
                pre = float(speed[before].mean())
                out['speed_before_load_rpm'] = pre
                out['load_response_dip_rpm'] = float(pre - speed[win].min())
                out['speed_dip_rpm'] = float((sig['speed_ref_rpm'][win] - speed[win]).max())
                outside = np.abs(speed[win] - pre) > recovery_band_rpm
                tw = t[win]
                if not outside[-1]:
                    idx = np.nonzero(outside)[0]
                    out['recovery_time_s'] = float(tw[idx[-1] + 1] - t0) if idx.size else 0.0
        out['speed_error_rms_rpm'] = (
            float(np.sqrt(np.mean(np.square(err_rpm[keep])))) if keep.any() else None
        )
        out['max_abs_i_q_a'] = float(np.abs(sig['i_q_a']).max())
        out['voltage_clipped_samples'] = int(trace.meta.get('voltage_clipped_samples', 0))
    return out
