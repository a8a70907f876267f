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
from dataclasses import field
import functools
import gc
import time
from typing import Callable

import numpy as np

from . import jit
from . import loops
from .baseline import CommandFilteredBackstepping
from .build import build_controller
from .build import build_model
from .build import build_observer
from .build import build_plant
from .build import observer_exo
from .build import pmsm_parameters
from .build import Reference
from .build import sample_period
from .reference import rad_s_to_rpm


@dataclass
class Trace:
    """Per-sample record of a run (arrays of length ``samples``)."""

    t: np.ndarray
    y: np.ndarray  # tracked output x_1 (model units)
    y_ref: np.ndarray  # y_r
    x: np.ndarray  # states (samples x n), controller frame
    xstar: np.ndarray  # steady-state estimates x*_1..x*_n (NaN for the baseline)
    estimates: np.ndarray  # observer estimates (samples x size)
    w: np.ndarray  # candidate (transmitted units)
    u: np.ndarray  # applied (held) actuation (transmitted units)
    fired: np.ndarray  # bool, trigger instants
    saturated: np.ndarray  # bool
    signals: dict = field(default_factory=dict)  # model-specific physical signals
    meta: dict = field(default_factory=dict)


@dataclass
class ClosedLoop:
    """Everything one run needs, built (and so validated) before anything runs."""

    params: dict
    model: object
    plant: object
    observer: object
    controller: object
    reference: Reference


def build_loop(params, compiled=None) -> ClosedLoop:
    """
    Build every part of the loop; raises ParameterError naming the first bad parameter.

    ``compiled``: see :func:`.build.build_observer` (None: compiled when numba is available).
    """
    model = build_model(params)
    return ClosedLoop(
        params,
        model,
        build_plant(params, model, compiled),
        build_observer(params, model, compiled),
        build_controller(params, model, compiled),
        Reference(params, model),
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

    With compiled objects (the default when numba is available) the whole run is one compiled
    call (:mod:`.loops`, in chunks when ``progress`` is given); otherwise the loop below calls
    the objects once per sample, as the nodes do.  ``record``: ``'full'`` (every column of
    :class:`Trace`) or ``'metrics'`` (what :func:`.metrics.summarize` reads: ``x``,
    ``xstar`` and ``estimates`` are then empty, shape (samples, 0)).  ``stepwise``: call the
    objects once per sample even when they are compiled (the nodes' path; slower).
    """
    if record not in (RECORD_FULL, RECORD_METRICS):
        raise ValueError(f'record must be {RECORD_FULL!r} or {RECORD_METRICS!r}, got {record!r}')
    loop = loop or build_loop(params, compiled)
    dt = sample_period(params)
    duration = params['duration_s'] if duration_s is None else duration_s
    n_samples = int(round(duration / dt)) + 1
    runner = _compiled_runner(loop) if compiled is not False and not stepwise else None
    with gc_paused():
        if runner is not None:
            return runner(params, n_samples, progress, record == RECORD_FULL)
        return _simulate_objects(loop, params, n_samples, progress, record == RECORD_FULL)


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
    """The per-sample loop through the objects' own step methods (the nodes' path)."""
    model, plant, bank, ctrl, ref = (
        loop.model,
        loop.plant,
        loop.observer,
        loop.controller,
        loop.reference,
    )
    dt = sample_period(params)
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
    """Assemble a :class:`Trace` (both loops)."""
    model, plant, bank, ctrl, ref = (
        loop.model,
        loop.plant,
        loop.observer,
        loop.controller,
        loop.reference,
    )
    fs = params['sample_rate_hz']
    t_arr = np.arange(y.size) / fs
    meta = {
        'model': params['model'],
        'controller_type': params['controller_type'],
        'dt': sample_period(params),
        'reference_changes_s': ref.change_times,
        'trigger_count': ctrl.trigger_count,
        'non_finite_candidates': ctrl.non_finite_count,
        'estimate_labels': bank.labels(),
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
    return Trace(t_arr, y, y_ref, xs, xstar, est, w, u, fired, sat, extra, meta)


def _compiled_runner(loop: ClosedLoop):
    """A function running the whole loop compiled, or None when a part has no compiled step."""
    plant, bank, ctrl = loop.plant, loop.observer, loop.controller
    if not getattr(bank, 'compiled', False) or not getattr(ctrl, 'compiled', False):
        return None
    is_pmsm = loop.params['model'] == 'pmsm'
    if is_pmsm and not getattr(plant, 'compiled', False):
        return None
    if any(name in vars(plant) for name in ('measure', 'advance', 'step')):
        return None  # someone hooked the plant's methods (e.g. bench_serial records through them)
    try:
        from . import codegen  # noqa: PLC0415

        gen_f = codegen.observer_kernels(loop.model)
        steady = getattr(ctrl, 'steady_state', None)
        gen_c = codegen.control_kernels(steady) if steady is not None else None
        scen = codegen.scenario_kernels(
            gen_f,
            gen_c,
            reference=loop.reference.expression,
            plant=None if is_pmsm else plant,
        )
    except jit.JitUnavailable:
        return None
    return functools.partial(_run_compiled, loop, gen_f, gen_c, scen)


def _run_compiled(loop, gen_f, gen_c, scen, params, n_samples, progress, full) -> Trace:
    model, plant, bank, ctrl = loop.model, loop.plant, loop.observer, loop.controller
    n = model.n
    fs = float(params['sample_rate_hz'])
    b = float(model.input_gain)
    is_pmsm = params['model'] == 'pmsm'
    baseline = isinstance(ctrl, CommandFilteredBackstepping)
    rows = n_samples if full else 0
    rec = np.empty((loops.REC_SIZE, n_samples))
    rec_x = np.empty((rows, n))
    rec_xs = np.empty((rows, 0 if baseline else n))
    rec_e = np.empty((rows, bank.size))
    rec_fired = np.empty(n_samples, dtype=np.bool_)
    rec_sat = np.empty(n_samples, dtype=np.bool_)
    lp = np.zeros(loops.LP_X0 + n)
    dummy = np.zeros(1)
    if baseline:
        kind = loops.BASELINE
        cc, lc, xs = dummy, dummy, np.zeros(n + 1)
        bc, bs, fv = ctrl.coefficients, ctrl.state, ctrl._fv
    else:
        kind = loops.NONRECURSIVE
        cc, lc, xs = ctrl._cc, ctrl._lc, ctrl.last_xstar
        bc, bs, fv = dummy, dummy, np.zeros(n)
    common = (
        fs,
        b,
        lp,
        kind,
        gen_f.consts,
        bank._oc,
        bank._z,
        bank._est,
        bank._tmp,
        cc,
        lc,
        bc,
        bs,
        fv,
        ctrl.stage,
        ctrl.trigger.state,
        xs,
    )
    records = (rec, full, rec_x, rec_e, rec_xs, rec_fired, rec_sat)
    if is_pmsm:
        sched = loop.reference.speed_schedule_rpm
        load = plant.load_schedule
        scenario = (
            loop.reference._zero,
            plant.state,
            plant.coefficients,
            plant.rng_words,
            plant.rng_state,
            np.array(sched.times, dtype=float),
            np.array(sched.values, dtype=float),
            np.array(load.times if load is not None else [0.0], dtype=float),
            np.array(load.values if load is not None else [0.0], dtype=float),
        )
        kernel = scen.module.loop_pmsm
    else:
        ps = np.array([plant.t] + list(plant.x), dtype=float)
        scenario = (
            scen.consts,
            np.zeros(n + 1),
            scen.consts,
            ps,
            float(plant.dt),
            int(plant.substeps),
            np.zeros((8, n)),
        )
        kernel = scen.module.loop_sf
    t0 = time.perf_counter()
    kernel(0, 0, *common, *scenario, *records)  # compile or load from the disk cache
    load_s = time.perf_counter() - t0
    chunks = 100 if progress is not None else 1
    edges = np.linspace(0, n_samples, chunks + 1).astype(int)
    for k0, k1 in zip(edges[:-1], edges[1:]):
        if k1 > k0:
            kernel(int(k0), int(k1), *common, *scenario, *records)
            if progress is not None:
                progress(int(k1), n_samples)
    if not is_pmsm:
        plant.t = float(ps[0])
        plant.x = ps[1:].tolist()
    pm = {}
    if is_pmsm:
        pm = {
            'speed': rec[loops.REC_SPEED],
            'w_ref': rec[loops.REC_W_REF],
            'i_q_a': rec[loops.REC_I_Q],
            'u_q_applied_v': rec[loops.REC_U_APPLIED],
            'load_torque_nm': rec[loops.REC_LOAD],
        }
    if baseline:
        rec_xs = np.full((rows, n), np.nan)
    elif not full:
        rec_xs = np.empty((0, n))
    return _trace(
        loop,
        params,
        rec[loops.REC_Y],
        rec[loops.REC_Y_REF],
        rec_x if full else np.empty((n_samples, 0)),
        rec_xs if full else np.empty((n_samples, 0)),
        rec_e if full else np.empty((n_samples, 0)),
        rec[loops.REC_W],
        rec[loops.REC_U],
        rec_fired,
        rec_sat,
        pm,
        {'compiled': True, 'kernel_load_s': load_s, **jit.stats(scen.module)},
    )
