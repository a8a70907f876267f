# SPDX-FileCopyrightText: 2026 nt_event_control maintainers
# SPDX-License-Identifier: Apache-2.0

"""
The PMSM loop of :func:`.loops.loop_pmsm` for LANES configurations side by side (the sweep).

Source template, never imported to run: :mod:`.lanes` rewrites it and the per-sample kernels it
calls into one compiled function.  Every name of :data:`LANE_ARRAYS` stands for one array per
configuration (what :func:`.loops.loop_pmsm` gets: ``pl``, ``tr``, ...); inside a ``for _ln in
range(LANES)`` loop, ``pl[PL_SPEED]`` is configuration ``_ln``'s.  All of them are rows of one
buffer (row r, lane l at ``r * LANES + l``), so the compiler sees the lanes as independent,
contiguous in memory, and runs several at once in vector registers (AVX2: 4 doubles); the
per-configuration chains of a sample (sensor, observer, law, trigger, plant) then overlap.

Per lane, the operations and their order are those of :func:`.loops.loop_pmsm` with
``record='none'`` and the sweep's accumulators (:func:`..kernels.account`): the same kernels, so
each lane gives the very doubles of a single run.  A sample runs in three passes over the lanes:
sensors, observer, steady states and the law up to its tanh (straight-line arithmetic:
vectorized); the tanh (a libm call, no vector form); the rest of the law, the actuator stage
and trigger, the metrics, the link's bytes and the plant (branches on each lane's data: one
lane at a time, but still without a dependence between them).  Shared by every lane (one value
per sample): time, reference and load schedules, sensor noise (one seed), the metric windows
(:func:`..kernels.metrics_windows`) and the link's window slot.
"""

import math

from .loops import bank_reset
from .loops import bank_step
from .loops import LP_U_PREV
from .loops import LP_X0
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


# one array of these per configuration (rows of the lane buffer, see lanes.py), in the order
# of loop_pmsm_lanes' arguments
LANE_ARRAYS = (
    'lp',  # loop state: loops.LP_* (LP_REF, LP_LOAD unused: the schedules are shared)
    'b',  # [input gain b of the model]
    'mc',  # model constants (codegen.observer_kernels)
    'oc',  # observer coefficients
    'z',  # observer states
    'est',  # observer estimates
    'otmp',  # observer scratch
    'cc',  # control constants (codegen.control_kernels)
    'lc',  # law coefficients
    'st',  # actuator stage: layouts.ST_*
    'tr',  # trigger: layouts.TR_*
    'xs',  # steady states x*
    'pl',  # plant state: layouts.PL_*
    'pc',  # plant coefficients: layouts.PC_*
    'acc',  # metric accumulators: layouts.MA_*
    'sc',  # this loop's scratch: SC_*
    'wacc',  # link accumulators: L.WA_* and the two rings (last: its length varies)
)
SC_ACC = 0  # the law's sum before the tanh term
SC_S = 1  # the tanh's argument
SC_TH = 2  # its tanh
SC_X1 = 3  # state x_1 of eq. (31)
SC_X2 = 4  # state x_2
SC_SPEED = 5  # true speed [rad/s] before the plant step
SC_I_Q = 6  # true i_q [A] before the plant step
SC_SIZE = 7
UL_REF = 0  # shared loop state: index into the reference schedule
UL_LOAD = 1  # index into the load schedule
UL_SIZE = 2
LANES = 16  # the generator's value replaces this


def steady_state(mc, yr, est, exo, out):
    raise NotImplementedError  # generated (codegen.control_kernels)


def back_emf(mc, x, exo):
    raise NotImplementedError  # generated (codegen.control_kernels)


def loop_pmsm_lanes(
    k0, k1, fs, ul, yr, ref_t, ref_rpm, load_t, load_v, noise, ms, wt,
    lp, b, mc, oc, z, est, otmp, cc, lc, st, tr, xs, pl, pc, acc, sc, wacc,
):  # fmt: skip
    """
    Run samples k0..k1-1 of LANES PMSM runs (:func:`.loops.loop_pmsm`), accumulating only.

    The arguments after ``wt`` are the lane arrays (:data:`LANE_ARRAYS`, in that order); the
    generator makes them rows of the lane buffer.  ``noise``: the sensor noise of every sample,
    shared (:func:`..kernels.noise_table`), or shape (0, 2) for noise-free sensors.
    """
    tabled = noise.shape[0] > 0
    dt = 1.0 / fs
    obs_exo = (0.0,)
    rpm = 60.0 / (2.0 * math.pi)
    ri = int(ul[UL_REF])
    li = int(ul[UL_LOAD])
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
        keep, pre, win = metrics_windows(ms, t)
        li = schedule_index(load_t, li, t)
        tl = load_v[li]
        first = k == 0
        slot = WA_RING + k % window  # kernels.wire_update
        full = k >= window - 1
        for _ln in range(LANES):  # sensors, observer (eq. 4), steady states (eq. 9), law (11)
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
            steady_state(cc, yr, est, exo, xs)
            acc0, s = law_terms(lc, x, xs, 2)  # eq. (31): n = 2
            sc[SC_ACC] = acc0
            sc[SC_S] = s
            sc[SC_X1] = x[0]
            sc[SC_X2] = x[1]
            sc[SC_SPEED] = speed
            sc[SC_I_Q] = i_q
        for _ln in range(LANES):  # the law's tanh (libm, one lane at a time)
            if lc[1] != 0.0:
                sc[SC_TH] = math.tanh(sc[SC_S])
        for _ln in range(LANES):  # law, current limit, saturation, trigger (eq. 12), plant
            x = (sc[SC_X1], sc[SC_X2])
            w = law_finish(lc, sc[SC_ACC], sc[SC_TH])
            dec = actuate_limited(st, tr, t, w, back_emf(cc, x, exo))
            fired = dec[0]
            u = dec[1]
            metrics_add(
                acc, ms, keep, pre, win, t, x[0] - yr[0], u, fired, dec[3],
                sc[SC_SPEED] * rpm, w_ref * rpm, sc[SC_I_Q],
            )  # fmt: skip
            wire_add(wacc, window, slot, full, wire_bytes(wt, u) if fired else 0.0)
            u_prev = pmsm_plant_step(pl, pc, u, tl)
            if pl[PL_TRIPPED] != 0.0 and math.isnan(pl[PL_TRIP_TIME]):
                pl[PL_TRIP_TIME] = t + dt
            lp[LP_U_PREV] = u_prev
    ul[UL_REF] = ri
    ul[UL_LOAD] = li
