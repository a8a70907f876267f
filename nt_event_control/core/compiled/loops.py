# SPDX-FileCopyrightText: 2026 nt_event_control maintainers
# SPDX-License-Identifier: Apache-2.0

"""
The offline closed loop as compiled code: samples k0..k1-1 of a run in one call.

Per sample, in the order of :func:`..simulator.simulate` (its docstring is the specification):
measure, observer (eq. 4) on the previous sample's inputs, controller (eqs. 9, 11, 12), record,
plant.  The per-part kernels are the ones the objects of the core call one sample at a time
(the ROS nodes' path): :mod:`..kernels` and the model's generated functions, which
:mod:`.codegen` binds to the names stood in for below when it compiles this file's source.
All state lives in the arrays of those objects, so a run can be cut into chunks (progress) and
the objects hold the final state afterwards.
"""

import math

from ..kernels import account
from ..kernels import pmsm_plant_step
from ..kernels import pmsm_state
from ..kernels import schedule_index
from ..layouts import PL_IQ
from ..layouts import PL_SPEED
from ..layouts import PL_TRIP_TIME
from ..layouts import PL_TRIPPED


# compiled by codegen.scenario_kernels
FUNCTIONS = ('decide', 'record', 'sf_rhs', 'sf_plant_step', 'loop_pmsm', 'loop_sf')
# called from Python (not inlined)
ENTRY_POINTS = ('loop_pmsm', 'loop_sf')
# provided by the generated modules (stand-ins here name them for the reader and the linter)
GENERATED = (
    'bank_reset',
    'bank_step',
    'controller_step',
    'baseline_step',
    'f_values',
    'reference_derivs',
    'disturbance',
)

# per-sample record: rec[column, sample] for these columns (the rest of the Trace is optional)
REC_Y = 0  # x_1
REC_Y_REF = 1  # y_r
REC_W = 2  # candidate after saturation (transmitted units)
REC_U = 3  # held actuation (transmitted units)
REC_SPEED = 4  # PMSM: true speed [rad/s]
REC_I_Q = 5  # PMSM: true i_q [A]
REC_W_REF = 6  # PMSM: omega_ref [rad/s]
REC_LOAD = 7  # PMSM: T_L [N m]
REC_U_APPLIED = 8  # PMSM: applied u_q [V]
REC_SIZE = 9

# loop state carried between chunks
LP_REF = 0  # index into the reference schedule
LP_LOAD = 1  # index into the load schedule
LP_U_PREV = 2  # input applied over the previous sample (transmitted units)
LP_X0 = 3  # observer-frame state of the previous sample, n entries
NONRECURSIVE = 0
BASELINE = 1


def bank_reset(z, est, x):
    raise NotImplementedError  # generated (codegen.observer_kernels)


def bank_step(mc, oc, z, est, tmp, x, u, exo):
    raise NotImplementedError  # generated (codegen.observer_kernels)


def controller_step(mc, lc, st, tr, xs, t, x, yr, est, exo):
    raise NotImplementedError  # generated (codegen.control_kernels)


def baseline_step(mc, bc, bs, fv, st, tr, t, x, yr, exo):
    raise NotImplementedError  # generated (codegen.observer_kernels)


def f_values(mc, x, exo, out):
    raise NotImplementedError  # generated (codegen.observer_kernels)


def reference_derivs(c, t, out):
    raise NotImplementedError  # generated (codegen.scenario_kernels)


def disturbance(c, t, out):
    raise NotImplementedError  # generated (codegen.scenario_kernels)


def decide(kind, mc, cc, lc, bc, bs, fv, st, tr, xs, t, x, yr, est, exo):
    if kind == NONRECURSIVE:
        return controller_step(cc, lc, st, tr, xs, t, x, yr, est, exo)
    return baseline_step(mc, bc, bs, fv, st, tr, t, x, yr, exo)


def record(k, rec, full, rec_x, rec_e, rec_xs, rec_fired, rec_sat, x, est, xs, yr0, dec):
    if rec.shape[1] == 0:
        return
    fired, u, w, clipped, non_finite = dec
    rec[REC_Y, k] = x[0]
    rec[REC_Y_REF, k] = yr0
    rec[REC_W, k] = w
    rec[REC_U, k] = u
    rec_fired[k] = fired
    rec_sat[k] = clipped
    if full:
        for j in range(rec_x.shape[1]):
            rec_x[k, j] = x[j]
        for j in range(rec_xs.shape[1]):
            rec_xs[k, j] = xs[j]
        for j in range(rec_e.shape[1]):
            rec_e[k, j] = est[j]


def loop_pmsm(
    k0, k1, fs, b, lp, kind,
    mc, oc, z, est, otmp,
    cc, lc, bc, bs, fv, st, tr, xs, yr,
    pl, pc, ref_t, ref_rpm, load_t, load_v, noise,
    rec, full, rec_x, rec_e, rec_xs, rec_fired, rec_sat, acc, ms, wt, wacc,
):  # fmt: skip
    """
    Run samples k0..k1-1 of the PMSM loop (eq. 31): sensors, observer, controller, plant.

    ``noise``: the sensor noise of every sample, drawn beforehand (:func:`..kernels.noise_table`,
    shared by the runs of a sweep), or shape (0, 2): noise-free sensors.
    """
    recording = rec.shape[1] > 0
    tabled = noise.shape[0] > 0
    accounting = acc.shape[0] > 0 or wt.shape[0] > 0
    dt = 1.0 / fs
    ri = int(lp[LP_REF])
    li = int(lp[LP_LOAD])
    u_prev = lp[LP_U_PREV]
    x0p = (lp[LP_X0], lp[LP_X0 + 1])
    obs_exo = (0.0,)
    for k in range(k0, k1):
        t = k / fs
        ri = schedule_index(ref_t, ri, t)
        w_ref = ref_rpm[ri] * (2.0 * math.pi / 60.0)
        exo = (w_ref,)
        speed = pl[PL_SPEED]
        i_q = pl[PL_IQ]
        speed_m = speed
        i_q_m = i_q
        if tabled:
            speed_m = speed + noise[k, 0]
            i_q_m = i_q + noise[k, 1]
        x = pmsm_state(pc, speed_m, i_q_m, w_ref)
        x0 = pmsm_state(pc, speed_m, i_q_m, 0.0)
        if k == 0:
            bank_reset(z, est, x0)
        else:
            bank_step(mc, oc, z, est, otmp, x0p, b * u_prev, obs_exo)
        dec = decide(kind, mc, cc, lc, bc, bs, fv, st, tr, xs, t, x, yr, est, exo)
        record(k, rec, full, rec_x, rec_e, rec_xs, rec_fired, rec_sat, x, est, xs, yr[0], dec)
        if accounting:
            account(k, t, x[0], yr[0], dec, speed, i_q, w_ref, acc, ms, wt, wacc)
        li = schedule_index(load_t, li, t)
        tl = load_v[li]
        u_prev = pmsm_plant_step(pl, pc, dec[1], tl)
        if pl[PL_TRIPPED] != 0.0 and math.isnan(pl[PL_TRIP_TIME]):
            pl[PL_TRIP_TIME] = t + dt
        if recording:
            rec[REC_SPEED, k] = speed
            rec[REC_I_Q, k] = i_q
            rec[REC_W_REF, k] = w_ref
            rec[REC_LOAD, k] = tl
            rec[REC_U_APPLIED, k] = u_prev
        x0p = x0
    lp[LP_REF] = ri
    lp[LP_LOAD] = li
    lp[LP_U_PREV] = u_prev
    lp[LP_X0] = x0p[0]
    lp[LP_X0 + 1] = x0p[1]


def sf_rhs(mc, dc, t, x, u, fv, dv, out):
    """dx/dt of eq. (1) with the simulated disturbances d(t) (StrictFeedbackPlant._rhs)."""
    n = x.shape[0]
    disturbance(dc, t, dv)
    f_values(mc, x, (), fv)
    for i in range(n):
        nxt = x[i + 1] if i + 1 < n else u
        out[i] = nxt + fv[i] + dv[i]


def sf_plant_step(mc, dc, ps, dt, substeps, u, work):
    """
    Advance a strict-feedback plant one sample with u (paper units) held: classic RK4.

    ps = [t, x_1..x_n]; work holds 8 rows of n scratch values.
    """
    n = ps.shape[0] - 1
    x = ps[1:]
    k1 = work[0]
    k2 = work[1]
    k3 = work[2]
    k4 = work[3]
    xt = work[4]
    fv = work[5]
    dv = work[6]
    h = dt / substeps
    t = ps[0]
    for _ in range(substeps):
        sf_rhs(mc, dc, t, x, u, fv, dv, k1)
        for i in range(n):
            xt[i] = x[i] + h / 2 * k1[i]
        sf_rhs(mc, dc, t + h / 2, xt, u, fv, dv, k2)
        for i in range(n):
            xt[i] = x[i] + h / 2 * k2[i]
        sf_rhs(mc, dc, t + h / 2, xt, u, fv, dv, k3)
        for i in range(n):
            xt[i] = x[i] + h * k3[i]
        sf_rhs(mc, dc, t + h, xt, u, fv, dv, k4)
        for i in range(n):
            x[i] = x[i] + h / 6 * (k1[i] + 2 * k2[i] + 2 * k3[i] + k4[i])
        t += h
    ps[0] = t


def loop_sf(
    k0, k1, fs, b, lp, kind,
    mc, oc, z, est, otmp,
    cc, lc, bc, bs, fv, st, tr, xs,
    rc, yrb, dc, ps, dt, substeps, work,
    rec, full, rec_x, rec_e, rec_xs, rec_fired, rec_sat, acc, ms, wt, wacc,
):  # fmt: skip
    """Run samples k0..k1-1 of a strict-feedback loop (eq. 1) with a simulated plant."""
    accounting = acc.shape[0] > 0 or wt.shape[0] > 0
    n = ps.shape[0] - 1
    u_prev = lp[LP_U_PREV]
    end = LP_X0 + n
    x0p = lp[LP_X0:end]
    x = ps[1:]
    for k in range(k0, k1):
        t = k / fs
        if k == 0:
            bank_reset(z, est, x)
        else:
            bank_step(mc, oc, z, est, otmp, x0p, b * u_prev, ())
        reference_derivs(rc, t, yrb)
        dec = decide(kind, mc, cc, lc, bc, bs, fv, st, tr, xs, t, x, yrb, est, ())
        record(k, rec, full, rec_x, rec_e, rec_xs, rec_fired, rec_sat, x, est, xs, yrb[0], dec)
        if accounting:
            account(k, t, x[0], yrb[0], dec, 0.0, 0.0, 0.0, acc, ms, wt, wacc)
        for j in range(n):
            x0p[j] = x[j]
        sf_plant_step(mc, dc, ps, dt, substeps, b * dec[1], work)
        u_prev = dec[1]
    lp[LP_U_PREV] = u_prev
