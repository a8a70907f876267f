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
from ..kernels import actuate_limited
from ..kernels import law_finish
from ..kernels import law_terms
from ..kernels import metrics_add
from ..kernels import metrics_windows
from ..kernels import pmsm_plant_step
from ..kernels import pmsm_state
from ..kernels import schedule_index
from ..kernels import wire_add
from ..kernels import wire_bytes
from ..layouts import PL_IQ
from ..layouts import PL_SPEED
from ..layouts import PL_TRIP_TIME
from ..layouts import PL_TRIPPED
from ..layouts import WA_RING
from ..layouts import WT_WINDOW


# compiled by codegen.scenario_kernels
FUNCTIONS = ('decide', 'record', 'sf_rhs', 'sf_plant_step', 'loop_pmsm', 'loop_sf')
# called from Python (not inlined)
ENTRY_POINTS = ('loop_pmsm', 'loop_sf')
# provided by the generated modules (stand-ins here name them for the reader and the linter)
GENERATED = (
    'bank_reset',
    'bank_step',
    'controller_step',
    'steady_state',
    'back_emf',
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

# loop state of a configuration, carried between samples and chunks
LP_U_PREV = 0  # input applied over the previous sample (transmitted units)
LP_X0 = 1  # observer-frame state of the previous sample, n entries
# PMSM loop state shared by the configurations of a sweep (their schedules are the same)
UL_REF = 0  # index into the reference schedule
UL_LOAD = 1  # index into the load schedule
UL_SIZE = 2
# PMSM scratch: a sample's values carried from one pass to the next (loop_pmsm)
SC_ACC = 0  # the law's sum before the tanh term
SC_S = 1  # the tanh's argument
SC_TH = 2  # its tanh
SC_X1 = 3  # state x_1 of eq. (31)
SC_X2 = 4  # state x_2
SC_SPEED = 5  # true speed [rad/s] before the plant step
SC_I_Q = 6  # true i_q [A] before the plant step
SC_SIZE = 7
LANES = 1  # configurations per pass: one here; lanes.py writes the loop for more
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


def steady_state(mc, yr, est, exo, out):
    raise NotImplementedError  # generated (codegen.control_kernels)


def back_emf(mc, x, exo):
    raise NotImplementedError  # generated (codegen.control_kernels): a motor's only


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
    cc, lc, bc, bs, fv, st, tr, xs,
    yr, pl, pc, ref_t, ref_rpm, load_t, load_v, noise, ul, sc,
    rec, full, rec_x, rec_e, rec_xs, rec_fired, rec_sat, acc, ms, wt, wacc,
):  # fmt: skip
    """
    Run samples k0..k1-1 of the PMSM loop (eq. 31): sensors, observer, controller, plant.

    ``noise``: the sensor noise of every sample, drawn beforehand (:func:`..kernels.noise_table`,
    shared by the runs of a sweep), or shape (0, 2): noise-free sensors.  ``ul``: the shared
    loop state (``UL_*``); ``sc``: the scratch that carries a sample's values between the passes.

    A sample is three passes ``for _ln in range(LANES)`` over one configuration (LANES = 1):
    sensors, observer (eq. 4), steady states (eq. 9) and the law's sums (eq. 11); the law's tanh;
    the rest of the law, current limit and trigger (eq. 12), record, metrics, link, plant.
    :mod:`.lanes` writes this very function for LANES configurations of a sweep side by side
    (with ``kind``, ``recording``, ``metered`` and ``wired`` fixed), where the first pass is
    straight-line arithmetic the compiler vectorizes across them and the tanh (a libm call) is
    apart.  So a value of one pass that another pass needs goes through ``sc`` (or the state
    arrays), never a local.
    """
    recording = rec.shape[1] > 0
    metered = acc.shape[0] > 0
    wired = wt.shape[0] > 0
    tabled = noise.shape[0] > 0
    dt = 1.0 / fs
    obs_exo = (0.0,)
    rpm = 60.0 / (2.0 * math.pi)
    ri = int(ul[UL_REF])
    li = int(ul[UL_LOAD])
    window = 1
    if wired:
        window = int(wt[WT_WINDOW])
    for k in range(k0, k1):
        t = k / fs
        ri = schedule_index(ref_t, ri, t)
        w_ref = ref_rpm[ri] * (2.0 * math.pi / 60.0)
        exo = (w_ref,)
        noise_speed = 0.0
        noise_i_q = 0.0
        if tabled:
            noise_speed = noise[k, 0]
            noise_i_q = noise[k, 1]
        li = schedule_index(load_t, li, t)
        tl = load_v[li]
        keep = False
        pre = False
        win = False
        if metered:
            keep, pre, win = metrics_windows(ms, t)
        slot = WA_RING + k % window  # kernels.wire_update
        ring_full = k >= window - 1
        first = k == 0
        for _ln in range(LANES):  # sensors, observer (eq. 4), x* (eq. 9), the sums of eq. (11)
            speed = pl[PL_SPEED]
            i_q = pl[PL_IQ]
            speed_m = speed
            i_q_m = i_q
            if tabled:
                speed_m = speed + noise_speed
                i_q_m = i_q + noise_i_q
            x = pmsm_state(pc, speed_m, i_q_m, w_ref)
            x0 = pmsm_state(pc, speed_m, i_q_m, 0.0)
            if first:
                bank_reset(z, est, x0)
            else:
                x0p = (lp[LP_X0], lp[LP_X0 + 1])
                bank_step(mc, oc, z, est, otmp, x0p, b[0] * lp[LP_U_PREV], obs_exo)
            lp[LP_X0] = x0[0]
            lp[LP_X0 + 1] = x0[1]
            if kind == NONRECURSIVE:
                steady_state(cc, yr, est, exo, xs)
                acc0, s = law_terms(lc, x, xs, 2)  # eq. (31): n = 2
                sc[SC_ACC] = acc0
                sc[SC_S] = s
            sc[SC_X1] = x[0]
            sc[SC_X2] = x[1]
            sc[SC_SPEED] = speed
            sc[SC_I_Q] = i_q
        for _ln in range(LANES):  # the law's tanh (libm)
            if kind == NONRECURSIVE:
                if lc[1] != 0.0:
                    sc[SC_TH] = math.tanh(sc[SC_S])
        for _ln in range(LANES):  # law, current limit, trigger (eq. 12), record, plant
            x = (sc[SC_X1], sc[SC_X2])
            if kind == NONRECURSIVE:
                w = law_finish(lc, sc[SC_ACC], sc[SC_TH])
                dec = actuate_limited(st, tr, t, w, back_emf(cc, x, exo))
            else:
                dec = baseline_step(mc, bc, bs, fv, st, tr, t, x, yr, exo)
            if recording:
                record(
                    k, rec, full, rec_x, rec_e, rec_xs, rec_fired, rec_sat, x, est, xs, yr[0], dec
                )
            fired = dec[0]
            u = dec[1]
            if metered:
                metrics_add(
                    acc, ms, keep, pre, win, t, x[0] - yr[0], u, fired, dec[3],
                    sc[SC_SPEED] * rpm, w_ref * rpm, sc[SC_I_Q],
                )  # fmt: skip
            if wired:
                wire_add(wacc, window, slot, ring_full, wire_bytes(wt, u) if fired else 0.0)
            u_prev = pmsm_plant_step(pl, pc, u, tl)
            if pl[PL_TRIPPED] != 0.0 and math.isnan(pl[PL_TRIP_TIME]):
                pl[PL_TRIP_TIME] = t + dt
            lp[LP_U_PREV] = u_prev
            if recording:
                rec[REC_SPEED, k] = sc[SC_SPEED]
                rec[REC_I_Q, k] = sc[SC_I_Q]
                rec[REC_W_REF, k] = w_ref
                rec[REC_LOAD, k] = tl
                rec[REC_U_APPLIED, k] = u_prev
    ul[UL_REF] = ri
    ul[UL_LOAD] = li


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
            bank_step(mc, oc, z, est, otmp, x0p, b[0] * u_prev, ())
        reference_derivs(rc, t, yrb)
        dec = decide(kind, mc, cc, lc, bc, bs, fv, st, tr, xs, t, x, yrb, est, ())
        record(k, rec, full, rec_x, rec_e, rec_xs, rec_fired, rec_sat, x, est, xs, yrb[0], dec)
        if accounting:
            account(k, t, x[0], yrb[0], dec, 0.0, 0.0, 0.0, acc, ms, wt, wacc)
        for j in range(n):
            x0p[j] = x[j]
        sf_plant_step(mc, dc, ps, dt, substeps, b[0] * dec[1], work)
        u_prev = dec[1]
    lp[LP_U_PREV] = u_prev
