# SPDX-FileCopyrightText: 2026 nt_event_control maintainers
# SPDX-License-Identifier: Apache-2.0

"""
The per-sample steps of the closed loop that do not depend on the model: their one implementation.

Plain Python on float64 arrays, floats and tuples, in the subset numba compiles: the trigger
rules (eqs. 12, 29), the actuator stage (non-finite guard, current limit, saturation), one
observer channel's ZOH step (eq. 4), the law (eq. 11), the simulated PMSM, the baseline's
command-filtered backstepping, the figures of merit and the link's bytes.  The classes of the
core call these functions as they are (plain Python), or the same functions compiled by
numba when :mod:`.build` attaches compiled steps (``NT_EVENT_CONTROL_JIT=0``: never); the
compiled closed loop and the sweep's lane loop call them too.  They keep their state in the
arrays laid out in :mod:`.layouts`, so a call allocates nothing.
"""

import math

from nt_event_control.core import layouts as L


# not inlined: called from Python once per sample, or big enough that a call costs nothing
# (the others are inlined into their compiled callers)
ENTRY_POINTS = ('pmsm_plant_step', 'metrics_over_trace', 'account', 'noise_table')


# ---- sensor noise: random.Random(seed).gauss, drawn up front --------------------------------
TWOPI = 2.0 * math.pi


def trigger_should_fire(tr, t, w):
    """Apply the rule of the trigger in ``tr`` to candidate w at time t (after its first fire)."""
    kind = tr[L.TR_KIND]
    if kind == L.KIND_FIXED:
        m = tr[L.TR_P1]
        return m == 0.0 or abs(w - tr[L.TR_U]) > m
    if kind == L.KIND_PERIODIC:
        return True
    u = tr[L.TR_U]
    return abs(w - u) >= tr[L.TR_P1] * abs(u) + tr[L.TR_P2] or t - tr[L.TR_T_LAST] >= (
        tr[L.TR_P3] - L.TIME_TOL_S
    )


def trigger_update(tr, t, w):
    """
    Decide on the sample at t with candidate w (eq. 12); True at a trigger instant.

    A non-finite w never fires and is never held (see :func:`actuate`, which counts it first).
    """
    if not math.isfinite(w):
        return False
    if tr[L.TR_STARTED] == 0.0 or trigger_should_fire(tr, t, w):
        tr[L.TR_U] = w
        tr[L.TR_STARTED] = 1.0
        tr[L.TR_T_LAST] = t
        tr[L.TR_COUNT] += 1.0
        return True
    return False


def actuate(st, tr, t, w):
    """
    Saturate the candidate w, then trigger: (fired, held u, saturated w, clipped, non_finite).

    A NaN or infinite candidate is a fault: it is counted, never held and never sent; the last
    good command stays in force (before the first one: 0, and the next good sample fires).
    """
    if not math.isfinite(w):
        st[L.ST_NON_FINITE] += 1.0
        return False, tr[L.TR_U], w, False, True
    lim = st[L.ST_LIMIT]
    clipped = False
    if w > lim:
        w = lim
        clipped = True
    elif w < -lim:
        w = -lim
        clipped = True
    if clipped:
        st[L.ST_SATURATED] += 1.0
    fired = trigger_update(tr, t, w)
    return fired, tr[L.TR_U], w, clipped, False


def limit_current(st, tr, w, c):
    """
    Clamp the candidate w to the current band around the back-EMF c: |w - c| <= R I_max - m.

    R I_max is ``st[L.ST_BAND]`` (inf: no limit); m is the threshold of a fixed-threshold
    trigger (eq. 12; 0 for other rules), by which the held value may differ from the candidate,
    so the held u stays within R I_max of the back-EMF too (see controller.py).
    """
    h = st[L.ST_BAND]
    if tr[L.TR_KIND] == L.KIND_FIXED:
        h = h - tr[L.TR_P1]
    if w > c + h:
        st[L.ST_LIMITED] += 1.0
        return c + h
    if w < c - h:
        st[L.ST_LIMITED] += 1.0
        return c - h
    return w


def back_emf_ahead(st, t, e):
    """
    Extrapolate the back-EMF e at t to the middle of the coming sample (L.ST_LEAD ahead).

    The slope is taken from the last sample decided (any gap); none before the first, after a
    reset or a step back in time.  The held u then meets the band on average over the sample
    while the speed changes (omega' dt: 1.1 V per 0.5 ms at -45,000 rad/s^2).
    """
    ep = st[L.ST_EMF_PREV]
    tp = st[L.ST_T_PREV]
    st[L.ST_EMF_PREV] = e
    st[L.ST_T_PREV] = t
    if math.isnan(ep) or not t > tp:
        return e
    return e + (e - ep) * (st[L.ST_LEAD] / (t - tp))


def actuate_limited(st, tr, t, w, c):
    """:func:`actuate` after the current limit around the back-EMF c (a finite candidate)."""
    if not math.isfinite(w):
        st[L.ST_NON_FINITE] += 1.0
        return False, tr[L.TR_U], w, False, True
    return actuate(st, tr, t, limit_current(st, tr, w, back_emf_ahead(st, t, c)))


def zoh_channel_step(z, off, r, co, co_off, v, x, tmp):
    """
    One exact ZOH step of one channel's observer (eq. 4): z <- Ad z + Bd [v, x].

    z[off:off+r] is the channel's state; row j of [Ad | Bd] is co[co_off + j (r + 2) + 0..r+1].
    """
    for j in range(r):
        base = co_off + j * (r + 2)
        acc = co[base] * z[off]
        for k in range(1, r):
            acc += co[base + k] * z[off + k]
        tmp[j] = acc + co[base + r] * v + co[base + r + 1] * x
    for j in range(r):
        z[off + j] = tmp[j]


def law_terms(lc, x, xs, n):
    """
    Return the two sums of eq. (11), order n: x*_{n+1} - L^n K eta and eta^T P B / (eps L^{n-1}).

    lc = [n, m_bar_u, 1/b, fb_1..fb_n, pb_1..pb_n] (:class:`.control_law.NonRecursiveLaw`):
    on the errors e_j = x_j - x*_j, -L^n K eta = sum_j fb_j e_j and the tanh's argument is
    sum_j pb_j e_j.  Apart from :func:`law_finish` because the sweep's lanes take the tanh apart.
    """
    acc = xs[n]
    s = 0.0
    for j in range(n):
        e = x[j] - xs[j]
        acc += lc[3 + j] * e
        s += lc[3 + n + j] * e
    return acc, s


def law_finish(lc, acc, th):
    """W / b of eq. (11) from :func:`law_terms`' first sum and the tanh th of its second."""
    if lc[1] != 0.0:
        acc -= lc[1] * th
    return acc * lc[2]


def law_w(lc, x, xs, n):
    """Return the transmitted candidate w / b of eq. (11) at state x with steady states xs."""
    acc, s = law_terms(lc, x, xs, n)
    th = math.tanh(s) if lc[1] != 0.0 else 0.0
    return law_finish(lc, acc, th)


def pmsm_state(pc, speed, i_q, omega_ref):
    """X of eq. (31) from speed [rad/s] and i_q [A] at reference omega_ref [rad/s]."""
    return omega_ref - speed, (-pc[L.PC_KT] * i_q + pc[L.PC_B] * omega_ref) / pc[L.PC_J]


def pmsm_plant_step(pl, pc, u_q, load_torque_nm):
    """Advance the PMSM one sample with u_q [V] and T_L [N m] held; returns the applied u_q."""
    if pl[L.PL_TRIPPED] != 0.0 or pl[L.PL_DISABLED] != 0.0:
        return pmsm_coast_step(pl, pc, load_torque_nm)
    lim = pc[L.PC_LIMIT]
    if u_q > lim:
        u_q = lim
        pl[L.PL_CLIPPED] += 1.0
    elif u_q < -lim:
        u_q = -lim
        pl[L.PL_CLIPPED] += 1.0
    w = pl[L.PL_SPEED]
    i = pl[L.PL_IQ]
    th = pl[L.PL_THETA]
    pl[L.PL_SPEED] = pc[0] * w + pc[1] * i + pc[3] * u_q + pc[4] * load_torque_nm
    pl[L.PL_IQ] = pc[5] * w + pc[6] * i + pc[8] * u_q + pc[9] * load_torque_nm
    pl[L.PL_THETA] = th + pc[10] * w + pc[11] * i + pc[13] * u_q + pc[14] * load_torque_nm
    pmsm_trip_check(pl, pc)
    return u_q


def pmsm_trip_check(pl, pc):
    """Latch the over-current trip when |i_q| exceeds the trip level."""
    i = pl[L.PL_IQ]
    trip = pc[L.PC_TRIP]
    if (i > trip or i < -trip) and pl[L.PL_TRIPPED] == 0.0:
        pl[L.PL_TRIPPED] = 1.0
        pl[L.PL_TRIP_IQ] = i


def pmsm_coast_step(pl, pc, load_torque_nm):
    """
    One sample of the drive off (all switches open): the motor coasts; returns 0.0 (applied).

    No current while i_q = 0 and the back-EMF is within the DC link (diodes blocked); otherwise
    the winding sees the voltage that brings i_q to 0 at the end of the sample (the plant's own
    ZOH row of i_q solved for u_q), clamped by the freewheeling diodes to +-V_dc/sqrt(3).
    """
    lim = pc[L.PC_LIMIT]
    w = pl[L.PL_SPEED]
    i = pl[L.PL_IQ]
    th = pl[L.PL_THETA]
    e = pc[L.PC_KT] * w
    if i == 0.0 and -lim <= e <= lim:
        pl[L.PL_SPEED] = pc[L.PC_COAST_WW] * w + pc[L.PC_COAST_WT] * load_torque_nm
        pl[L.PL_THETA] = th + pc[L.PC_COAST_TW] * w + pc[L.PC_COAST_TT] * load_torque_nm
        return 0.0
    u = -(pc[5] * w + pc[6] * i + pc[9] * load_torque_nm) / pc[8]
    nulled = True
    if u > lim:
        u = lim
        nulled = False
    elif u < -lim:
        u = -lim
        nulled = False
    pl[L.PL_SPEED] = pc[0] * w + pc[1] * i + pc[3] * u + pc[4] * load_torque_nm
    pl[L.PL_IQ] = 0.0 if nulled else pc[5] * w + pc[6] * i + pc[8] * u + pc[9] * load_torque_nm
    pl[L.PL_THETA] = th + pc[10] * w + pc[11] * i + pc[13] * u + pc[14] * load_torque_nm
    pmsm_trip_check(pl, pc)
    return 0.0


def noise_table(pc, uniforms, out):
    """
    Sensor noise of ``out.shape[0]`` samples from the generator's uniforms: random.gauss's pairs.

    ``uniforms[k]`` are the two ``random()`` doubles that ``random.Random.gauss`` draws for
    sample k's pair of normals (Box-Muller: the cosine for the speed, the cached sine for the
    current), so out[k] = (speed noise [rad/s], current noise [A]) are the doubles
    ``gauss(0, sigma_speed)``, ``gauss(0, sigma_current)`` give, in the order of
    :meth:`.pmsm.PMSMPlant.measure`.  Only for noise on (either level non-zero): the plant
    draws only then.
    """
    sn = pc[L.PC_SPEED_NOISE]
    cn = pc[L.PC_CURRENT_NOISE]
    for k in range(out.shape[0]):
        x2pi = uniforms[k, 0] * TWOPI
        g2rad = math.sqrt(-2.0 * math.log(1.0 - uniforms[k, 1]))
        out[k, 0] = 0.0 + math.cos(x2pi) * g2rad * sn
        out[k, 1] = 0.0 + math.sin(x2pi) * g2rad * cn


def schedule_index(times, idx, t):
    """Index of the piece of a schedule in force at t, from the index at an earlier time."""
    while idx + 1 < times.shape[0] and times[idx + 1] <= t + 1e-12:
        idx += 1
    return idx


# ---- baseline (baseline.py): command-filtered backstepping, ref. [17] -----------------------


def baseline_candidate(bc, bs, fv, x, yr0, yr1):
    """
    Return the baseline's u / b for x, f values fv and y_r, y_r'; advance filters and xi.

    The design of :mod:`.baseline` (its docstring has the equations): the candidate from this
    sample's filter outputs, then the filters (exact, first order) and the compensation states
    (forward Euler) advance over the sample.
    """
    n = int(bc[0])
    m = n - 1
    dt = bc[1]
    k_at = 3
    bw_at = 3 + n
    dec_at = 3 + n + m
    xc_at = 1
    xi_at = 1 + m
    al_at = 1 + 2 * m
    first = bs[0] != 0.0
    bs[0] = 0.0
    xc = yr0
    xcd = yr1
    v_prev = 0.0
    u_paper = 0.0
    for i in range(n):
        z = x[i] - xc
        a = -bc[k_at + i] * z + xcd - fv[i] - v_prev
        if i == n - 1:
            u_paper = a
            break
        bs[al_at + i] = a
        v_prev = z - bs[xi_at + i]
        if first:
            bs[xc_at + i] = a
        xc = bs[xc_at + i]
        xcd = bc[bw_at + i] * (a - xc)
    for i in range(m):
        old = bs[xc_at + i]
        al = bs[al_at + i]
        bs[xc_at + i] = old + bc[dec_at + i] * (al - old)
        nxt = bs[xi_at + i + 1] if i + 1 < m else 0.0
        bs[xi_at + i] += dt * (-bc[k_at + i] * bs[xi_at + i] + nxt + (old - al))
    return u_paper * bc[2]


def baseline_reset(bc, bs):
    """Forget the filters and the compensation states (the next sample starts them afresh)."""
    bs[0] = 1.0
    for i in range(1, bs.shape[0]):
        bs[i] = 0.0


# ---- figures of merit (metrics.py), accumulated sample by sample ----------------------------
# The same update runs inside a compiled run (the sweep: nothing recorded) and over a recorded
# trace (metrics.summarize), so both give the same numbers.
def metrics_reset(acc):
    """Start the accumulators of a run."""
    for i in range(L.MA_SIZE):
        acc[i] = 0.0
    acc[L.MA_MAX_ERR] = -math.inf
    acc[L.MA_T_FIRST] = math.nan
    acc[L.MA_T_LAST] = math.nan
    acc[L.MA_MIN_GAP] = math.inf
    acc[L.MA_MAX_IQ] = -math.inf
    acc[L.MA_WIN_MIN] = math.inf
    acc[L.MA_WIN_DIP] = -math.inf


def metrics_update(acc, ms, t, e, u, fired, saturated, speed_rpm, speed_ref_rpm, i_q):
    """Add one sample (t [s], error e = y - y_r, held u, ...; PMSM speeds in rpm, i_q [A])."""
    keep, pre, win = metrics_windows(ms, t)
    metrics_add(acc, ms, keep, pre, win, t, e, u, fired, saturated, speed_rpm, speed_ref_rpm, i_q)


def metrics_windows(ms, t):
    """
    Return which windows of the spec ms the sample at t [s] is in: (kept, pre-load, load).

    kept: outside the transient windows after the start and each reference change; pre-load:
    within ``ms[L.MS_PRE]`` before the first load step; load: from that step to ``ms[L.MS_T1]``
    (both False without a load step).  The same for every run of a spec: a sweep's lanes share it.
    """
    keep = True
    for j in range(int(ms[L.MS_N_STARTS])):
        s = ms[L.MS_STARTS + j]
        if t >= s - 1e-12 and t < s + ms[L.MS_TRANSIENT] - 1e-12:
            keep = False
    t0 = ms[L.MS_T0]
    if math.isnan(t0):
        return keep, False, False
    pre = t >= t0 - ms[L.MS_PRE] - 1e-12 and t < t0 - 1e-12
    win = t >= t0 - 1e-12 and t < ms[L.MS_T1]
    return keep, pre, win


def metrics_add(
    acc, ms, keep, pre, win, t, e, u, fired, saturated, speed_rpm, speed_ref_rpm, i_q
):  # fmt: skip
    """:func:`metrics_update` of a sample whose windows (:func:`metrics_windows`) are known."""
    acc[L.MA_SAMPLES] += 1.0
    if fired:
        acc[L.MA_TRIGGERS] += 1.0
        if math.isnan(acc[L.MA_T_FIRST]):
            acc[L.MA_T_FIRST] = t
        else:
            gap = t - acc[L.MA_T_LAST]
            if gap < acc[L.MA_MIN_GAP]:
                acc[L.MA_MIN_GAP] = gap
        acc[L.MA_T_LAST] = t
    if saturated:
        acc[L.MA_SATURATED] += 1.0
    ae = abs(e)
    acc[L.MA_IAE] += ae
    acc[L.MA_FINAL_ERR] = ae
    acc[L.MA_ENERGY] += u * u
    if keep:
        acc[L.MA_KEPT] += 1.0
        if not math.isnan(acc[L.MA_MAX_ERR]) and not ae <= acc[L.MA_MAX_ERR]:
            acc[L.MA_MAX_ERR] = ae  # a NaN stays, as in numpy's max
    if ms[L.MS_PMSM] == 0.0:
        return
    if keep:
        d = speed_ref_rpm - speed_rpm
        acc[L.MA_SQ_ERR_RPM] += d * d
    ai = abs(i_q)
    if not math.isnan(acc[L.MA_MAX_IQ]) and not ai <= acc[L.MA_MAX_IQ]:
        acc[L.MA_MAX_IQ] = ai
    if pre:
        acc[L.MA_PRE_SUM] += speed_rpm
        acc[L.MA_PRE_N] += 1.0
    if win:
        if acc[L.MA_WIN_N] == 0.0 and acc[L.MA_PRE_N] > 0.0:
            acc[L.MA_PRE] = acc[L.MA_PRE_SUM] / acc[L.MA_PRE_N]
        acc[L.MA_WIN_N] += 1.0
        if speed_rpm < acc[L.MA_WIN_MIN]:
            acc[L.MA_WIN_MIN] = speed_rpm
        d = speed_ref_rpm - speed_rpm
        if d > acc[L.MA_WIN_DIP]:
            acc[L.MA_WIN_DIP] = d
        outside = abs(speed_rpm - acc[L.MA_PRE]) > ms[L.MS_BAND]
        if outside:
            acc[L.MA_OUT_ANY] = 1.0
        elif acc[L.MA_OUT_LAST] != 0.0:
            acc[L.MA_T_BACK] = t
        acc[L.MA_OUT_LAST] = 1.0 if outside else 0.0


def metrics_over_trace(acc, ms, t, y, y_ref, u, fired, saturated, speed_rpm, speed_ref_rpm, i_q):
    """:func:`metrics_update` over a recorded run (speed arrays may be empty: not a PMSM)."""
    metrics_reset(acc)
    pmsm = speed_rpm.shape[0] > 0
    for k in range(t.shape[0]):
        if pmsm:
            metrics_update(
                acc, ms, t[k], y[k] - y_ref[k], u[k], fired[k], saturated[k],
                speed_rpm[k], speed_ref_rpm[k], i_q[k],
            )  # fmt: skip
        else:
            metrics_update(
                acc, ms, t[k], y[k] - y_ref[k], u[k], fired[k], saturated[k], 0.0, 0.0, 0.0
            )


# ---- actuation link load: bytes of the SimpleFOC target line of each trigger ---------------
def wire_bytes(wt, u):
    """Length of the target line for u (transmitted units) [bytes]."""
    n = wt[L.WT_BASE]
    n_pos = int(wt[L.WT_N_POS])
    if u >= 0.0:
        for i in range(n_pos):
            if u >= wt[L.WT_THRESHOLDS + i]:
                n += 1.0
    else:
        for j in range(int(wt[L.WT_N_NEG])):
            if u <= wt[L.WT_THRESHOLDS + n_pos + j]:
                n += 1.0
    return n


def wire_update(wt, wacc, k, nbytes):
    """Account sample k's bytes (0: no trigger); the peaks over any W consecutive samples."""
    w = int(wt[L.WT_WINDOW])
    wire_add(wacc, w, L.WA_RING + k % w, k >= w - 1, nbytes)


def wire_add(wacc, w, slot, full, nbytes):
    """
    :func:`wire_update` with its window W, the sample's ring slot and whether W samples are in.

    (The same for every run of a sweep at a sample: the lanes compute them once.)
    """
    fired = 1.0 if nbytes > 0.0 else 0.0
    wacc[L.WA_TOTAL] += nbytes
    wacc[L.WA_WINDOW] += nbytes - wacc[slot]
    wacc[L.WA_T_WINDOW] += fired - wacc[slot + w]
    wacc[slot] = nbytes
    wacc[slot + w] = fired
    if full:
        if wacc[L.WA_WINDOW] > wacc[L.WA_PEAK]:
            wacc[L.WA_PEAK] = wacc[L.WA_WINDOW]
        if wacc[L.WA_T_WINDOW] > wacc[L.WA_T_PEAK]:
            wacc[L.WA_T_PEAK] = wacc[L.WA_T_WINDOW]


def account(k, t, y, y_ref, dec, speed, i_q, w_ref, acc, ms, wt, wacc):
    """Account one sample for the sweep: metrics and link bytes (nothing recorded)."""
    fired = dec[0]
    u = dec[1]
    if acc.shape[0] > 0:
        rpm = 60.0 / (2.0 * math.pi)
        metrics_update(acc, ms, t, y - y_ref, u, fired, dec[3], speed * rpm, w_ref * rpm, i_q)
    if wt.shape[0] > 0:
        wire_update(wt, wacc, k, wire_bytes(wt, u) if fired else 0.0)
