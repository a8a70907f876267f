# SPDX-FileCopyrightText: 2026 nt_event_control maintainers
# SPDX-License-Identifier: Apache-2.0

"""
Offline closed loop: plant -> observer bank -> controller -> (at triggers) actuation.

Per sample k (t_k = k / sample_rate_hz):

1. measure x_k from the plant (controller frame) and x0_k (observer frame),
   with the plant's sensor noise (the recorded speed and current are the true ones);
2. observer: z^_k from z^_{k-1} with the inputs of sample k-1 (x0_{k-1}, applied
   u_{k-1}); at k = 0 it starts at z^_{i,1} = x_i, estimates 0;
3. controller: one :meth:`step` with x_k, y_r(t_k), z^_k -> Decision;
4. the plant advances over [t_k, t_{k+1}) with the held u_k.

The ROS nodes do the same per sample in the same order (the observer node on
the measurement of sample k, which carries the u applied over [t_{k-1}, t_k)).
"""

from __future__ import annotations

import contextlib
from dataclasses import dataclass
import gc
from typing import Callable

import numpy as np

from .build import build_controller
from .build import build_model
from .build import build_observer
from .build import build_plant
from .build import observer_exo
from .build import PMSM_FIELDS
from .build import pmsm_parameters
from .build import Reference
from .build import sample_period
from .compiled import compiled_run
from .compiled import jit
from .reference import rad_s_to_rpm
from .steady_state import SteadyState
from .trace import Trace


@dataclass
class ClosedLoop:
    """Everything one run needs, built (and so validated) before anything runs."""

    params: dict
    model: object
    plant: object
    observer: object
    controller: object
    reference: Reference


def build_loop(params, compiled=None, warm_up=False, cache: dict | None = None) -> ClosedLoop:
    """
    Build every part of the loop; raises ParameterError naming the first bad parameter.

    ``compiled``, ``warm_up``: see :func:`.build.build_observer` (None: compiled when numba is
    available; the per-sample steps compile at their first call: a whole run compiles the
    loop instead).  ``cache``: a dict kept between calls (a sweep) to reuse the model and its
    steady states (sympy) for parameter sets that define the same model; every rule is still
    checked for every set.
    """
    key = model_key(params)
    hit = cache.get(key) if cache is not None else None
    if hit is None:
        model = build_model(params)
        hit = (model, SteadyState(model) if params['controller_type'] == 'nonrecursive' else None)
        if cache is not None:
            cache[key] = hit
    model, steady = hit
    if steady is None and params['controller_type'] == 'nonrecursive':
        steady = SteadyState(model)
        if cache is not None:
            cache[key] = (model, steady)
    return ClosedLoop(
        params,
        model,
        build_plant(params, model, compiled, warm_up),
        build_observer(params, model, compiled, warm_up),
        build_controller(params, model, compiled, warm_up, steady_state=steady),
        Reference(params, model),
    )


def model_key(params) -> tuple:
    """Return what defines the model of a parameter set (the rest feeds objects built on it)."""
    if params['model'] == 'pmsm':
        return ('pmsm',) + tuple(params[k] for k in PMSM_FIELDS)
    return (
        params['model'],
        tuple(params['f_expressions']),
        tuple(params['disturbed_channels']),
        params['input_gain'],
        params['u_limit'],
    )


RECORD_FULL = 'full'
RECORD_METRICS = 'metrics'


def simulate(
    params,
    duration_s: float | None = None,
    progress: Callable[[int, int], None] | None = None,
    loop: ClosedLoop | None = None,
    compiled=None,
    record: str = RECORD_FULL,
    stepwise: bool = False,
) -> Trace:
    """
    Run the closed loop described by a resolved parameter dict (or a prebuilt ``loop``).

    The whole run is one call of the loop of :mod:`.compiled.loops` (in chunks when
    ``progress`` is given) on the objects' state arrays: compiled with compiled objects (the
    default when numba is available), else the same functions as plain Python.  ``record``:
    ``'full'`` (every column of :class:`Trace`) or ``'metrics'`` (what
    :func:`.metrics.summarize` reads: ``x``, ``xstar`` and ``estimates`` are then empty, shape
    (samples, 0)).  ``stepwise``: call the objects' own step methods once per sample instead,
    as the nodes do (slower); a plant someone wrapped or whose methods were replaced (a delayed
    actuator, a recording hook) always runs that way.
    """
    if record not in (RECORD_FULL, RECORD_METRICS):
        raise ValueError(f'record must be {RECORD_FULL!r} or {RECORD_METRICS!r}, got {record!r}')
    loop = loop or build_loop(params, compiled)
    dt = sample_period(params)
    duration = params['duration_s'] if duration_s is None else duration_s
    n_samples = int(round(duration / dt)) + 1
    run = None
    if not stepwise:
        # the loop of compiled/loops.py, compiled when the objects are, else the same functions
        # as plain Python; None for a plant someone wrapped or hooked, or a model the code
        # generator cannot write (its objects then run on sympy's own functions)
        if compiled is not False:
            run = compiled_run.prepare(loop, n_samples)
        if run is None:
            run = compiled_run.prepare(loop, n_samples, python=True)
    with gc_paused():
        while run is not None:
            try:
                return _run_packed(loop, run, progress, record)
            except compiled_run.CompileFailed as exc:
                if compiled:
                    raise jit.JitUnavailable(f'closed loop: {exc}') from None
                jit.warn_once(
                    f'closed loop: compiling failed, running the kernels as plain Python ({exc})'
                )
                for part in (loop.plant, loop.observer, loop.controller):
                    if hasattr(part, 'use_python'):
                        part.use_python()
                run = None if run.python else compiled_run.prepare(loop, n_samples, python=True)
        return _simulate_objects(loop, params, n_samples, progress, record == RECORD_FULL)


def _run_packed(loop, run, progress, record) -> Trace:
    trace, _, _ = run.run(progress, record)
    compiled_run.write_back(loop, run)
    return trace


@contextlib.contextmanager
def gc_paused():
    """
    Pause Python's cyclic garbage collector for a run (restored afterwards).

    A run allocates many small objects and frees none in cycles; collections found nothing
    and cost ~45 % of the Python-level loop.  Reference counting still frees everything.
    """
    was = gc.isenabled()
    gc.disable()
    try:
        yield
    finally:
        if was:
            gc.enable()


def _simulate_objects(loop: ClosedLoop, params, n_samples: int, progress, full: bool) -> Trace:
    """Run the per-sample loop through the objects' own step methods (the nodes' path)."""
    model, plant, bank, ctrl, ref = (
        loop.model,
        loop.plant,
        loop.observer,
        loop.controller,
        loop.reference,
    )
    b = model.input_gain
    obs_exo = observer_exo(params)
    n = model.n
    is_pmsm = params['model'] == 'pmsm'
    fs = params['sample_rate_hz']

    rec_x, rec_e, rec_yr, rec_w, rec_u, rec_fired, rec_sat, rec_xstar = (
        [],
        [],
        [],
        [],
        [],
        [],
        [],
        [],
    )
    rec_speed, rec_iq, rec_load, rec_uapp, rec_wref = [], [], [], [], []
    if is_pmsm:
        pm = pmsm_parameters(params)
        state = pm.state
    exo_at, yr_at = ref.exo, ref.derivatives
    bank_step, ctrl_step = bank.step, ctrl.step
    has_xstar = hasattr(ctrl, 'last_xstar')

    x0_prev = None
    u_prev = 0.0
    step_every = max(1, n_samples // 100)
    for k in range(n_samples):
        t = k / fs
        exo = exo_at(t)
        if is_pmsm:
            speed, iq = plant.speed, plant.i_q
            speed_m, iq_m = plant.measure()
            x = state(speed_m, iq_m, exo[0])
            x0 = state(speed_m, iq_m, 0.0)
        else:
            x = plant.x
            x0 = x
        if x0_prev is None:
            bank.reset(x0)
        else:
            bank_step(x0_prev, b * u_prev, obs_exo)
        e = bank.estimates
        yr = yr_at(t)
        dec = ctrl_step(t, x, yr, e, exo)
        rec_x.append(x)
        rec_e.append(e)
        rec_yr.append(yr[0])
        rec_w.append(dec.w)
        rec_u.append(dec.u)
        rec_fired.append(dec.fired)
        rec_sat.append(dec.saturated)
        if has_xstar:
            rec_xstar.append(list(ctrl.last_xstar[:n]))
        if is_pmsm:
            rec_speed.append(speed)
            rec_iq.append(iq)
            rec_wref.append(exo[0])
            u_prev, tl = plant.advance(dec.u, t)
            rec_load.append(tl)
            rec_uapp.append(u_prev)
        else:
            plant.step(b * dec.u)
            u_prev = dec.u
        x0_prev = x0
        if progress is not None and (k % step_every == 0 or k == n_samples - 1):
            progress(k + 1, n_samples)

    xs = np.asarray(rec_x, dtype=float).reshape(n_samples, n)
    est = np.asarray(rec_e, dtype=float).reshape(n_samples, bank.size)
    xstar = (
        np.asarray(rec_xstar, dtype=float).reshape(n_samples, n)
        if has_xstar
        else np.full((n_samples, n), np.nan)
    )
    signals = {}
    if is_pmsm:
        signals = {
            'speed': np.asarray(rec_speed, dtype=float),
            'w_ref': np.asarray(rec_wref, dtype=float),
            'i_q_a': np.asarray(rec_iq, dtype=float),
            'u_q_applied_v': np.asarray(rec_uapp, dtype=float),
            'load_torque_nm': np.asarray(rec_load, dtype=float),
        }
    return _trace(
        loop,
        params,
        xs[:, 0].copy(),
        np.asarray(rec_yr, dtype=float),
        xs if full else xs[:, :0],
        xstar if full else xstar[:, :0],
        est if full else est[:, :0],
        np.asarray(rec_w, dtype=float),
        np.asarray(rec_u, dtype=float),
        np.asarray(rec_fired, dtype=bool),
        np.asarray(rec_sat, dtype=bool),
        signals,
        {'compiled': False},
    )


def _trace(loop, params, y, y_ref, xs, xstar, est, w, u, fired, sat, pm, meta_extra) -> Trace:
    """Assemble the :class:`Trace` of the per-sample loop."""
    model, plant, ctrl = loop.model, loop.plant, loop.controller
    fs = params['sample_rate_hz']
    t_arr = np.arange(y.size) / fs
    meta = {
        'model': params['model'],
        'controller_type': params['controller_type'],
        'dt': sample_period(params),
        'reference_changes_s': loop.reference.change_times,
        'trigger_count': ctrl.trigger_count,
        'non_finite_candidates': ctrl.non_finite_count,
        'current_limited_samples': ctrl.current_limited_count,
        'estimate_labels': loop.observer.labels(),
        'actuation_unit': model.actuation_unit,
        'output_unit': model.output_unit,
    }
    meta.update(meta_extra)
    extra = {}
    if pm:
        extra = {
            'speed_rpm': rad_s_to_rpm(pm['speed']),
            'speed_ref_rpm': rad_s_to_rpm(pm['w_ref']),
            'i_q_a': pm['i_q_a'],
            'u_q_applied_v': pm['u_q_applied_v'],
            'load_torque_nm': pm['load_torque_nm'],
        }
        meta['load_changes_s'] = plant.load_schedule.change_times()
        meta['voltage_clipped_samples'] = plant.voltage_clipped
        meta['drive_tripped'] = plant.tripped
    return Trace(t_arr, y, y_ref, xs, xstar, est, w, u, fired, sat, extra, meta)
