# SPDX-FileCopyrightText: 2026 nt_event_control maintainers
# SPDX-License-Identifier: Apache-2.0

"""
Attach compiled per-sample steps to built objects of the core (what :mod:`..build` calls).

The objects of the core (observer bank, controllers, PMSM plant) call the functions of
:mod:`..kernels` as plain Python.  :func:`attach` gives one of them the same functions compiled
by numba instead: the generic kernels (:func:`.jit.generic_kernels`) and, for the model-specific
steps, the fused step :mod:`.codegen` writes from the model's expressions (one call per
sample).  The object keeps its state arrays; only the function it calls changes.
"""

from __future__ import annotations

import numpy as np

from . import codegen
from . import jit


def attach(obj, compiled=None, warm_up: bool = True):
    """
    Give ``obj`` its compiled per-sample step; returns ``obj``.

    ``compiled``: None -- when numba is available (a failure to compile warns once and leaves
    the plain-Python step); True -- compiled or :class:`.jit.JitUnavailable`; False -- nothing
    attached.  ``warm_up``: compile (or load from the disk cache) now, for the types of the
    nodes' calls, not at the first sample.
    """
    from ..baseline import CommandFilteredBackstepping  # noqa: PLC0415
    from ..controller import EventTriggeredController  # noqa: PLC0415
    from ..observer import ObserverBank  # noqa: PLC0415
    from ..pmsm import PMSMPlant  # noqa: PLC0415

    steps = (
        (ObserverBank, _observer_bank, 'observer bank'),
        (EventTriggeredController, _controller, 'controller'),
        (CommandFilteredBackstepping, _baseline, 'baseline controller'),
        (PMSMPlant, _pmsm_plant, 'PMSM plant'),
    )
    for cls, make, what in steps:
        if isinstance(obj, cls):
            if jit.wanted(compiled):
                jit.attempt(lambda: make(obj, warm_up), compiled, what)
            return obj
    if compiled:
        raise jit.JitUnavailable(f'{type(obj).__name__} has no compiled per-sample step')
    return obj


def _observer_bank(bank, warm_up: bool) -> None:
    gen = codegen.observer_kernels(bank.model)
    step = gen.module.bank_step
    if warm_up:
        x = (0.0,) * bank.n
        exo = (0.0,) * len(bank.model.exogenous)
        step(gen.consts, bank._oc, bank._z.copy(), bank._est.copy(), bank._tmp, x, 0.0, exo)
    bank._mc = gen.consts
    bank._kernel = step


def _controller(ctrl, warm_up: bool) -> None:
    gen = codegen.control_kernels(ctrl.steady_state)
    step = gen.module.controller_step
    if warm_up:
        n = ctrl.law.n
        est = (0.0,) * len(ctrl.steady_state.estimate_symbols)
        exo = (0.0,) * len(ctrl.steady_state.model.exogenous)
        step(
            gen.consts, ctrl._lc, ctrl.stage.copy(), ctrl.trigger.state.copy(),
            np.zeros(n + 1), 0.0, (0.0,) * n, (0.0,) * (n + 1), est, exo,
        )  # fmt: skip
    ctrl._cc = gen.consts
    ctrl._kernel = step


def _baseline(ctrl, warm_up: bool) -> None:
    gen = codegen.observer_kernels(ctrl.model)
    step = gen.module.baseline_step
    if warm_up:
        n = ctrl.n
        exo = (0.0,) * len(ctrl.model.exogenous)
        step(
            gen.consts, ctrl.coefficients, ctrl.state.copy(), ctrl._fv, ctrl.stage.copy(),
            ctrl.trigger.state.copy(), 0.0, (0.0,) * n, (0.0,) * (n + 1), exo,
        )  # fmt: skip
    ctrl._mc = gen.consts
    ctrl._kernel = step


def _pmsm_plant(plant, warm_up: bool) -> None:
    mod = jit.generic_kernels()
    if warm_up:
        mod.pmsm_plant_step(plant.state.copy(), plant.coefficients, 0.0, 0.0)
    plant._step, plant._noise = mod.pmsm_plant_step, mod.noise_table
