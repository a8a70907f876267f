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

from dataclasses import dataclass
from dataclasses import field
from typing import Callable

import numpy as np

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


def build_loop(params) -> ClosedLoop:
    """Build every part of the loop; raises ParameterError naming the first bad parameter."""
    model = build_model(params)
    return ClosedLoop(
        params,
        model,
        build_plant(params, model),
        build_observer(params, model),
        build_controller(params, model),
        Reference(params, model),
    )


def simulate(
    params,
    duration_s: float | None = None,
    progress: Callable[[int, int], None] | None = None,
    loop: ClosedLoop | None = None,
) -> Trace:
    """Run the closed loop described by a resolved parameter dict (or a prebuilt ``loop``)."""
    loop = loop or build_loop(params)
    model, plant, bank, ctrl, ref = (
        loop.model,
        loop.plant,
        loop.observer,
        loop.controller,
        loop.reference,
    )
    dt = sample_period(params)
    duration = params['duration_s'] if duration_s is None else duration_s
    n_samples = int(round(duration / dt)) + 1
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
            rec_xstar.append(ctrl.last_xstar[:n])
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

    t_arr = np.arange(n_samples) / fs
    xs = np.asarray(rec_x, dtype=float).reshape(n_samples, n)
    est = np.asarray(rec_e, dtype=float).reshape(n_samples, bank.size)
    xstar = (
        np.asarray(rec_xstar, dtype=float).reshape(n_samples, n)
        if has_xstar
        else np.full((n_samples, n), np.nan)
    )
    w_arr, u_arr, y_ref = np.asarray(rec_w), np.asarray(rec_u), np.asarray(rec_yr, dtype=float)
    fired, sat = np.asarray(rec_fired, dtype=bool), np.asarray(rec_sat, dtype=bool)
    extra = {}
    meta = {
        'model': params['model'],
        'controller_type': params['controller_type'],
        'dt': dt,
        'reference_changes_s': ref.change_times,
        'trigger_count': ctrl.trigger_count,
        'estimate_labels': bank.labels(),
        'actuation_unit': model.actuation_unit,
        'output_unit': model.output_unit,
    }
    if is_pmsm:
        extra = {
            'speed_rpm': rad_s_to_rpm(np.asarray(rec_speed)),
            'speed_ref_rpm': rad_s_to_rpm(np.asarray(rec_wref)),
            'i_q_a': np.asarray(rec_iq),
            'u_q_applied_v': np.asarray(rec_uapp),
            'load_torque_nm': np.asarray(rec_load),
        }
        meta['load_changes_s'] = plant.load_schedule.change_times()
        meta['voltage_clipped_samples'] = plant.voltage_clipped
    return Trace(
        t_arr, xs[:, 0].copy(), y_ref, xs, xstar, est, w_arr, u_arr, fired, sat, extra, meta
    )
