# SPDX-FileCopyrightText: 2026 nt_event_control maintainers
# SPDX-License-Identifier: Apache-2.0

"""
A whole closed-loop run as one compiled call, packed so that any process can run it.

:func:`prepare` takes a built :class:`~..simulator.ClosedLoop` and returns a :class:`CompiledRun`:
the source text of the compiled modules (:mod:`.jit`, :mod:`.codegen`) and the objects' own
state and coefficient arrays.  :meth:`CompiledRun.run` runs :mod:`.loops` on them -- in this
process, where the arrays are the objects' (so they hold the final state afterwards, as after
stepping them), or pickled to a worker of the sweep (local pool or a Dask cluster), which needs
numba and this package but neither sympy nor the parameter files.  A run can record every
sample (:class:`~..simulator.Trace`) or only accumulate the metrics and the link bytes (the
sweep: :func:`..kernels.account`).
"""

from __future__ import annotations

from dataclasses import dataclass
import math
import random
import time

import numpy as np

from . import jit
from . import loops
from .. import kernels as K
from .. import layouts as L
from ..pmsm import noise_uniforms
from ..trace import Trace


NOISE_ARG = 7  # index of the noise table in the PMSM kernel's scenario arguments


class CompileFailed(Exception):
    """The whole-run kernel did not compile (numba's message)."""


@dataclass
class CompiledRun:
    """Sources, arrays and static facts of one run (picklable)."""

    modules: list  # [(name, text)] in import order
    kernel: str  # 'loop_pmsm' or 'loop_sf'
    n_samples: int
    n: int  # model order
    n_estimates: int
    baseline: bool
    common: tuple  # arguments of the loop shared by both kernels
    scenario: tuple  # the kernel's own arguments
    meta: dict  # static facts of the Trace (units, labels, change times, ...)
    fs: float
    noise_state: tuple | None = None  # the PMSM's noise generator (random.Random) at the start
    noise_state_after: tuple | None = None  # and after a run that drew its noise
    python: bool = False  # the modules run as plain Python (not compiled)

    @property
    def pmsm(self) -> bool:
        return self.kernel == 'loop_pmsm'

    def _kernel(self):
        mod = None
        for name, text in self.modules:
            mod = jit.load_named(name, text)
        return getattr(mod, self.kernel)

    @property
    def kernel_id(self) -> str:
        """Return the name of the loop kernel: generated module and entry point."""
        return f'{self.modules[-1][0]}.{self.kernel}'

    def noise_key(self):
        """
        Return what the sensor noise depends on (None: a noise-free or non-PMSM run).

        Runs with equal keys draw the same noise at every sample: the generator's state, the
        two levels and the length.
        """
        if self.noise_state is None:
            return None
        pc = self.scenario[2]
        sn, cn = float(pc[L.PC_SPEED_NOISE]), float(pc[L.PC_CURRENT_NOISE])
        if sn == 0.0 and cn == 0.0:
            return None
        return (self.noise_state, sn, cn, self.n_samples)

    def noise_table(self) -> np.ndarray:
        """Sensor noise of every sample (:func:`..kernels.noise_table`), this run's state kept."""
        return self._draw_noise()[0]

    def _draw_noise(self):
        rng = random.Random()
        rng.setstate(self.noise_state)
        uniforms = noise_uniforms(rng, self.n_samples)
        out = np.empty((self.n_samples, 2))
        jit.generic_kernels(self.python).noise_table(self.scenario[2], uniforms, out)
        return out, rng.getstate()

    def run(self, progress=None, record: str = 'full', metrics=None, wire=None, noise=None):
        """
        Run all samples; returns (Trace or None, metric accumulators, link accumulators).

        ``record``: 'full', 'metrics' (the Trace columns summarize reads) or 'none'.
        ``metrics``: spec array of :func:`..kernels.metrics_update` to accumulate in the loop;
        ``wire``: thresholds of :func:`..kernels.wire_bytes` to count the link's bytes.
        ``noise``: the PMSM's sensor noise drawn beforehand (:meth:`noise_table` of a run with
        the same :meth:`noise_key`: a sweep shares one); None: drawn here from the run's
        generator (:attr:`noise_state`), the doubles of the plant's ``measure()``.
        """
        n, ns = self.n, self.n_samples
        cols = ns if record != 'none' else 0
        rows = ns if record == 'full' else 0
        rec = np.empty((loops.REC_SIZE, cols))
        rec_x = np.empty((rows, n))
        rec_xs = np.empty((rows, 0 if self.baseline else n))
        rec_e = np.empty((rows, self.n_estimates))
        rec_fired = np.empty(cols, dtype=np.bool_)
        rec_sat = np.empty(cols, dtype=np.bool_)
        acc = np.zeros(L.MA_SIZE if metrics is not None else 0)
        ms = np.asarray(metrics if metrics is not None else np.zeros(1), dtype=float)
        if metrics is not None:
            K.metrics_reset(acc)
        wt = np.asarray(wire if wire is not None else np.zeros(0), dtype=float)
        wacc = np.zeros(L.WA_RING + 2 * int(wt[L.WT_WINDOW]) if wire is not None else 1)
        records = (
            rec,
            record == 'full',
            rec_x,
            rec_e,
            rec_xs,
            rec_fired,
            rec_sat,
            acc,
            ms,
            wt,
            wacc,
        )
        t0 = time.perf_counter()
        scenario = self.scenario
        if noise is None and self.noise_key() is not None:
            noise, self.noise_state_after = self._draw_noise()
        if noise is not None:
            after = NOISE_ARG + 1
            scenario = scenario[:NOISE_ARG] + (noise,) + scenario[after:]
        args = (*self.common, *scenario, *records)
        kernel = self._kernel()
        try:
            kernel(0, 0, *args)  # compile or load the cache
        except jit.compile_errors() as exc:
            raise CompileFailed(' '.join(str(exc).split())[:400]) from None

        load_s = time.perf_counter() - t0
        chunks = 100 if progress is not None else 1
        edges = np.linspace(0, ns, chunks + 1).astype(int)
        for k0, k1 in zip(edges[:-1], edges[1:]):
            if k1 > k0:
                kernel(int(k0), int(k1), *args)
                if progress is not None:
                    progress(int(k1), ns)
        if record == 'none':
            return None, acc, wacc
        meta = dict(self.meta)
        meta.update(self.counts())
        meta.update({'compiled': not self.python, 'kernel_load_s': load_s})
        signals = {}
        if self.pmsm:
            rpm = 60.0 / (2.0 * math.pi)
            signals = {
                'speed_rpm': rec[loops.REC_SPEED] * rpm,
                'speed_ref_rpm': rec[loops.REC_W_REF] * rpm,
                'i_q_a': rec[loops.REC_I_Q],
                'u_q_applied_v': rec[loops.REC_U_APPLIED],
                'load_torque_nm': rec[loops.REC_LOAD],
            }
        if self.baseline and rows:
            rec_xs = np.full((rows, n), np.nan)
        empty = np.empty((ns, 0))
        trace = Trace(
            np.arange(ns) / self.fs,
            rec[loops.REC_Y],
            rec[loops.REC_Y_REF],
            rec_x if rows else empty,
            rec_xs if rows else empty,
            rec_e if rows else empty,
            rec[loops.REC_W],
            rec[loops.REC_U],
            rec_fired,
            rec_sat,
            signals,
            meta,
        )
        return trace, acc, wacc

    def compile_kernel(self) -> float:
        """Compile the run's kernel (or load it from the disk cache) without running; seconds."""
        t0 = time.perf_counter()
        self.run_samples(0, 0)
        return time.perf_counter() - t0

    def _no_records(self) -> tuple:
        rec = np.empty((loops.REC_SIZE, 0))
        e2 = np.empty((0, self.n))
        records = (rec, False, e2, np.empty((0, self.n_estimates)), e2, np.empty(0, np.bool_))
        return records + (
            np.empty(0, np.bool_),
            np.zeros(0),
            np.zeros(1),
            np.zeros(0),
            np.zeros(1),
        )

    def run_samples(self, k0: int, k1: int) -> None:
        """Run samples k0..k1-1, recording and accumulating nothing (k0 = k1: compile only)."""
        records = self._no_records()
        try:
            self._kernel()(k0, k1, *self.common, *self.scenario, *records)
        except jit.compile_errors() as exc:
            raise CompileFailed(' '.join(str(exc).split())[:400]) from None

    def counts(self) -> dict:
        """Counters after the run: triggers, non-finite and current-limited candidates, plant."""
        st, tr = self.common[14], self.common[15]
        out = {
            'trigger_count': int(tr[L.TR_COUNT]),
            'non_finite_candidates': int(st[L.ST_NON_FINITE]),
            'current_limited_samples': int(st[L.ST_LIMITED]),
        }
        if self.pmsm:
            out['voltage_clipped_samples'] = int(self.scenario[1][L.PL_CLIPPED])
            out['drive_tripped'] = bool(self.scenario[1][L.PL_TRIPPED])
        return out


def prepare(loop, n_samples: int, python: bool = False) -> CompiledRun | None:
    """
    Pack ``loop`` for one call of the loop, or None when it cannot run there.

    None: a part has no compiled step (unless ``python``), the plant is wrapped or hooked, or
    the code generator cannot write the model.

    The arrays are the objects' own: a compiled run advances them.  ``python``: the same
    modules as plain Python (numba not needed; the objects may be compiled or not, their
    arrays are the same).
    """
    from . import codegen  # noqa: PLC0415
    from ..baseline import CommandFilteredBackstepping  # noqa: PLC0415

    params, model, plant, bank, ctrl = (
        loop.params,
        loop.model,
        loop.plant,
        loop.observer,
        loop.controller,
    )
    is_pmsm = params['model'] == 'pmsm'
    parts = (bank, ctrl, plant) if is_pmsm else (bank, ctrl)
    if not python and not all(getattr(part, 'compiled', False) for part in parts):
        return None
    from ..pmsm import PMSMPlant  # noqa: PLC0415
    from ..robot_arm import StrictFeedbackPlant  # noqa: PLC0415

    if type(plant) not in (PMSMPlant, StrictFeedbackPlant):
        return None  # a plant wrapped by someone (a delayed actuator, say): its objects run it
    if any(name in vars(plant) for name in ('measure', 'advance', 'step')):
        return None  # someone hooked the plant's methods (bench_serial records through them)
    try:
        gen_f = codegen.observer_kernels(model, python)
        steady = getattr(ctrl, 'steady_state', None)
        gen_c = codegen.control_kernels(steady, python) if steady is not None else None
        scen = codegen.scenario_kernels(
            gen_f,
            gen_c,
            reference=loop.reference.expression,
            plant=None if is_pmsm else plant,
            python=python,
        )
    except jit.JitUnavailable:
        return None
    n = model.n
    baseline = isinstance(ctrl, CommandFilteredBackstepping)
    dummy = np.zeros(1)
    if baseline:
        kind = loops.BASELINE
        cc, lc, xs = dummy, dummy, np.zeros(n + 1)
        bc, bs, fv = ctrl.coefficients, ctrl.state, ctrl._fv
    else:
        kind = loops.NONRECURSIVE
        cc, lc, xs = gen_c.consts, ctrl._lc, ctrl.last_xstar  # cc: the literals of x*
        bc, bs, fv = dummy, dummy, np.zeros(n)
    common = (
        float(params['sample_rate_hz']),
        np.array([float(model.input_gain)]),
        np.zeros(loops.LP_X0 + n),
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
    ref = loop.reference
    meta = {
        'model': params['model'],
        'controller_type': params['controller_type'],
        'dt': 1.0 / float(params['sample_rate_hz']),
        'reference_changes_s': ref.change_times,
        'estimate_labels': bank.labels(),
        'actuation_unit': model.actuation_unit,
        'output_unit': model.output_unit,
    }
    if is_pmsm:
        sched = ref.speed_schedule_rpm
        load = plant.load_schedule
        scenario = (
            ref._zero,
            plant.state,
            plant.coefficients,
            np.array(sched.times, dtype=float),
            np.array(sched.values, dtype=float),
            np.array(load.times if load is not None else [0.0], dtype=float),
            np.array(load.values if load is not None else [0.0], dtype=float),
            np.zeros((0, 2)),  # noise-free, or the table run() draws (a sweep shares one)
            np.zeros(loops.UL_SIZE),
            np.zeros(loops.SC_SIZE),
        )
        meta['load_changes_s'] = load.change_times() if load is not None else []
        kernel = 'loop_pmsm'
    else:
        scenario = (
            scen.consts,
            np.zeros(n + 1),
            scen.consts,
            np.array([plant.t] + list(plant.x), dtype=float),
            float(plant.dt),
            int(plant.substeps),
            np.zeros((8, n)),
        )
        kernel = 'loop_sf'
    mods = [jit.generic_kernels(python), gen_f.module] + ([gen_c.module] if gen_c else [])
    mods.append(scen.module)
    return CompiledRun(
        modules=[(m.__name__, jit.module_text(m)) for m in mods],
        kernel=kernel,
        n_samples=n_samples,
        n=n,
        n_estimates=bank.size,
        baseline=baseline,
        common=common,
        scenario=scenario,
        meta=meta,
        fs=float(params['sample_rate_hz']),
        noise_state=plant.noise_state() if is_pmsm else None,
        python=python,
    )


def write_back(loop, run: CompiledRun) -> None:
    """Copy what is not shared by reference back into the objects (the strict-feedback plant)."""
    if run.noise_state_after is not None:
        loop.plant.skip_noise(run.noise_state_after)
    if not run.pmsm:
        ps = run.scenario[3]
        loop.plant.t = float(ps[0])
        loop.plant.x = ps[1:].tolist()
