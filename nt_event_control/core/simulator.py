"""Offline closed loop: plant -> observer bank -> controller -> (at triggers) actuation.

Per sample k (t_k = k / sample_rate_hz):

1. measure x_k from the plant (controller frame) and x0_k (observer frame);
2. observer: z^_k from z^_{k-1} with the inputs of sample k-1 (x0_{k-1}, applied
   u_{k-1}); at k = 0 it starts at z^_{i,1} = x_i, estimates 0;
3. controller: one :meth:`step` with x_k, y_r(t_k), z^_k -> Decision;
4. the plant advances over [t_k, t_{k+1}) with the held u_k.

The ROS nodes do the same per sample in the same order (the observer node on
the measurement of sample k, which carries the u applied over [t_{k-1}, t_k)).
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Callable

import numpy as np

from .build import Reference, build_controller, build_model, build_observer, build_plant, observer_exo, pmsm_parameters, sample_period
from .reference import rad_s_to_rpm


@dataclass
class Trace:
    """Per-sample record of a run (arrays of length ``samples``)."""

    t: np.ndarray
    y: np.ndarray            # tracked output x_1 (model units)
    y_ref: np.ndarray        # y_r
    x: np.ndarray            # states (samples x n), controller frame
    xstar: np.ndarray        # steady-state estimates x*_1..x*_n (NaN for the baseline)
    estimates: np.ndarray    # observer estimates (samples x size)
    w: np.ndarray            # candidate (transmitted units)
    u: np.ndarray            # applied (held) actuation (transmitted units)
    fired: np.ndarray        # bool, trigger instants
    saturated: np.ndarray    # bool
    signals: dict = field(default_factory=dict)  # model-specific physical signals
    meta: dict = field(default_factory=dict)


def simulate(params, duration_s: float | None = None, progress: Callable[[int, int], None] | None = None) -> Trace:
    """Run the closed loop described by a resolved parameter dict."""
    model = build_model(params)
    dt = sample_period(params)
    duration = params["duration_s"] if duration_s is None else duration_s
    n_samples = int(round(duration / dt)) + 1
    plant = build_plant(params, model)
    bank = build_observer(params, model)
    ctrl = build_controller(params, model)
    ref = Reference(params, model)
    b = model.input_gain
    obs_exo = observer_exo(params)
    n = model.n
    is_pmsm = params["model"] == "pmsm"
    fs = params["sample_rate_hz"]

    t_arr = np.arange(n_samples) / fs
    xs = np.empty((n_samples, n))
    xstar = np.full((n_samples, n), np.nan)
    est = np.empty((n_samples, bank.size))
    w_arr = np.empty(n_samples)
    u_arr = np.empty(n_samples)
    y_ref = np.empty(n_samples)
    fired = np.zeros(n_samples, dtype=bool)
    sat = np.zeros(n_samples, dtype=bool)
    extra = {}
    if is_pmsm:
        pm = pmsm_parameters(params)
        speed = np.empty(n_samples)
        iq = np.empty(n_samples)
        load = np.empty(n_samples)
        u_applied = np.empty(n_samples)
        omega_ref = np.empty(n_samples)

    x0_prev = None
    u_prev = 0.0
    step_every = max(1, n_samples // 100)
    for k in range(n_samples):
        t = k / fs
        exo = ref.exo(t)
        if is_pmsm:
            x = pm.state(plant.speed, plant.i_q, exo[0])
            x0 = pm.state(plant.speed, plant.i_q, 0.0)
        else:
            x = plant.x
            x0 = x
        if x0_prev is None:
            bank.reset(x0)
        else:
            bank.step(x0_prev, b * u_prev, obs_exo)
        e = bank.estimates
        yr = ref.derivatives(t)
        dec = ctrl.step(t, x, yr, e, exo)
        xs[k] = x
        est[k] = e
        y_ref[k] = yr[0]
        w_arr[k] = dec.w
        u_arr[k] = dec.u
        fired[k] = dec.fired
        sat[k] = dec.saturated
        xst = getattr(ctrl, "last_xstar", None)
        if xst is not None:
            xstar[k] = xst[:n]
        if is_pmsm:
            tl = plant.load_schedule(t)
            speed[k] = plant.speed
            iq[k] = plant.i_q
            load[k] = tl
            omega_ref[k] = exo[0]
            u_applied[k] = plant.step(dec.u, tl)
            u_prev = u_applied[k]
        else:
            plant.step(b * dec.u)
            u_prev = dec.u
        x0_prev = x0
        if progress is not None and (k % step_every == 0 or k == n_samples - 1):
            progress(k + 1, n_samples)

    meta = {"model": params["model"], "controller_type": params["controller_type"], "dt": dt,
            "reference_changes_s": ref.change_times, "trigger_count": ctrl.trigger_count,
            "estimate_labels": bank.labels(), "actuation_unit": model.actuation_unit,
            "output_unit": model.output_unit}
    if is_pmsm:
        extra = {"speed_rpm": rad_s_to_rpm(speed), "speed_ref_rpm": rad_s_to_rpm(omega_ref), "i_q_a": iq,
                 "u_q_applied_v": u_applied, "load_torque_nm": load}
        meta["load_changes_s"] = plant.load_schedule.change_times()
        meta["voltage_clipped_samples"] = plant.voltage_clipped
    return Trace(t_arr, xs[:, 0].copy(), y_ref, xs, xstar, est, w_arr, u_arr, fired, sat, extra, meta)
