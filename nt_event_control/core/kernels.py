# SPDX-FileCopyrightText: 2026 nt_event_control maintainers
# SPDX-License-Identifier: Apache-2.0

"""
Per-sample kernels of the closed loop that do not depend on the model: compiled once by numba.

Plain Python on float64 arrays, floats and tuples, in the subset numba compiles.  :mod:`.jit`
compiles this file's source (cached on disk) and :mod:`.codegen` adds the model-specific kernels
(f_i, steady states, observer bank, law, baseline) generated from the model's sympy expressions.
The classes of the core call these functions once per sample -- in the offline simulator's loop,
in the sweep and in the ROS nodes' callbacks alike -- and keep their state in the arrays laid out
below, so a call allocates nothing.

Each kernel repeats, operation for operation and in the same order, the reference Python of the
class it serves (``trigger.py``, ``controller.py``, ``pmsm.py``, ``observer.py``), so both give
the same doubles; ``test/test_core_equality.py`` checks that on every shipped configuration.
"""

import math


# not inlined: called from Python once per sample, or big enough that a call costs nothing
# (the others are inlined into their compiled callers)
ENTRY_POINTS = ('pmsm_measure', 'pmsm_plant_step', 'metrics_over_trace', 'account', 'noise_table')

# ---- trigger (trigger.py), eq. (12) and the baseline's eq. (29) ------------------------------
# one float64 array per trigger:
TR_KIND = 0  # KIND_FIXED, KIND_PERIODIC or KIND_RELATIVE_ABSOLUTE
TR_P1 = 1  # m (fixed) or gamma (relative + absolute)
TR_P2 = 2  # sigma (relative + absolute)
TR_P3 = 3  # t_max [s] (relative + absolute)
TR_U = 4  # held value u(t) = w(t_k), transmitted units
TR_STARTED = 5  # 1.0 once the first sample fired
TR_T_LAST = 6  # t_k [s]
TR_COUNT = 7  # trigger instants so far
TR_SIZE = 8
KIND_FIXED = 0.0
KIND_PERIODIC = 1.0
KIND_RELATIVE_ABSOLUTE = 2.0
TIME_TOL_S = 1e-9

# ---- actuator stage (controller.py): saturation, current limit, non-finite guard -------------
ST_LIMIT = 0  # |u| limit in transmitted units (inf: none)
ST_SATURATED = 1  # clipped samples
ST_NON_FINITE = 2  # samples whose candidate was NaN or infinite (never held, never sent)
ST_BAND = 3  # current limit: R I_max in transmitted units (inf: none), |u - back-EMF| <= it - m
ST_LIMITED = 4  # samples whose candidate the current limit moved
ST_LEAD = 5  # the back-EMF is extrapolated this far ahead: half a sample period [s]
ST_EMF_PREV = 6  # back-EMF of the last sample decided (NaN: none yet)
ST_T_PREV = 7  # its time [s]
ST_SIZE = 8

# ---- simulated PMSM (pmsm.py) ---------------------------------------------------------------
PL_SPEED = 0  # omega [rad/s]
PL_IQ = 1  # i_q [A]
PL_THETA = 2  # rotor angle [rad]
PL_TRIPPED = 3  # 1.0 once the over-current trip latched
PL_TRIP_IQ = 4  # i_q that tripped it [A]
PL_CLIPPED = 5  # samples whose u_q was clipped to the voltage limit
PL_TRIP_TIME = 6  # sample instant at which the trip was seen [s] (NaN: not tripped)
PL_DISABLED = 7  # 1.0 while the drive is disabled (PMSMPlant.enabled False): it coasts
PL_SIZE = 8
# coefficients: the 3 x 5 rows of [Ad | Bd] (inputs u_q, T_L), then:
PC_LIMIT = 15  # V_dc / sqrt(3) [V]
PC_TRIP = 16  # trip current [A] (inf: none)
PC_KT = 17  # n_p psi_f [N m / A]
PC_B = 18  # viscous damping [N m s / rad]
PC_J = 19  # rotor inertia [kg m^2]
PC_SPEED_NOISE = 20  # std of the speed sensor noise [rad/s]
PC_CURRENT_NOISE = 21  # std of the current sensor noise [A]
# the drive off (tripped or disabled), i_q = 0 and the diodes blocked: the exact ZOH of
# J omega' = -B omega - T_L and theta' = omega
PC_COAST_WW = 22  # omega <- PC_COAST_WW omega + PC_COAST_WT T_L
PC_COAST_WT = 23
PC_COAST_TW = 24  # theta <- theta + PC_COAST_TW omega + PC_COAST_TT T_L
PC_COAST_TT = 25
PC_SIZE = 26

# ---- sensor noise: CPython's random.Random (Mersenne Twister MT19937) and its gauss() ------
# state: int64[624] words + float64[3] = [index, 1.0 if a second normal is cached, that normal]
MT_N = 624
MT_M = 397
MT_MATRIX_A = 0x9908B0DF
MT_UPPER = 0x80000000
MT_LOWER = 0x7FFFFFFF
TWOPI = 2.0 * math.pi


def trigger_should_fire(tr, t, w):
    """Apply the rule of the trigger in ``tr`` to candidate w at time t (after its first fire)."""
    kind = tr[TR_KIND]
    if kind == KIND_FIXED:
        m = tr[TR_P1]
        return m == 0.0 or abs(w - tr[TR_U]) > m
    if kind == KIND_PERIODIC:
        return True
    u = tr[TR_U]
    return abs(w - u) >= tr[TR_P1] * abs(u) + tr[TR_P2] or t - tr[TR_T_LAST] >= (
        tr[TR_P3] - TIME_TOL_S
    )


def trigger_update(tr, t, w):
    """
    Decide on the sample at t with candidate w (eq. 12); True at a trigger instant.

    A non-finite w never fires and is never held (see :func:`actuate`, which counts it first).
    """
    if not math.isfinite(w):
        return False
    if tr[TR_STARTED] == 0.0 or trigger_should_fire(tr, t, w):
        tr[TR_U] = w
        tr[TR_STARTED] = 1.0
        tr[TR_T_LAST] = t
        tr[TR_COUNT] += 1.0
        return True
    return False


def actuate(st, tr, t, w):
    """
    Saturate the candidate w, then trigger: (fired, held u, saturated w, clipped, non_finite).

    A NaN or infinite candidate is a fault: it is counted, never held and never sent; the last
    good command stays in force (before the first one: 0, and the next good sample fires).
    """
    if not math.isfinite(w):
        st[ST_NON_FINITE] += 1.0
        return False, tr[TR_U], w, False, True
    lim = st[ST_LIMIT]
    clipped = False
    if w > lim:
        w = lim
        clipped = True
    elif w < -lim:
        w = -lim
        clipped = True
    if clipped:
        st[ST_SATURATED] += 1.0
    fired = trigger_update(tr, t, w)
    return fired, tr[TR_U], w, clipped, False


def limit_current(st, tr, w, c):
    """
    Clamp the candidate w to the current band around the back-EMF c: |w - c| <= R I_max - m.

    R I_max is ``st[ST_BAND]`` (inf: no limit); m is the threshold of a fixed-threshold
    trigger (eq. 12; 0 for other rules), by which the held value may differ from the candidate,
    so the held u stays within R I_max of the back-EMF too (see controller.py).
    """
    h = st[ST_BAND]
    if tr[TR_KIND] == KIND_FIXED:
        h = h - tr[TR_P1]
    if w > c + h:
        st[ST_LIMITED] += 1.0
        return c + h
    if w < c - h:
        st[ST_LIMITED] += 1.0
        return c - h
    return w


def back_emf_ahead(st, t, e):
    """
    Extrapolate the back-EMF e at t to the middle of the coming sample (ST_LEAD ahead).

    The slope is taken from the last sample decided (any gap); none before the first, after a
    reset or a step back in time.  The held u then meets the band on average over the sample
    while the speed changes (omega' dt: 1.1 V per 0.5 ms at -45,000 rad/s^2).
    """
    ep = st[ST_EMF_PREV]
    tp = st[ST_T_PREV]
    st[ST_EMF_PREV] = e
    st[ST_T_PREV] = t
    if math.isnan(ep) or not t > tp:
        return e
    return e + (e - ep) * (st[ST_LEAD] / (t - tp))


def actuate_limited(st, tr, t, w, c):
    """:func:`actuate` after the current limit around the back-EMF c (a finite candidate)."""
    if not math.isfinite(w):
        st[ST_NON_FINITE] += 1.0
        return False, tr[TR_U], w, False, True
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


def pmsm_state(pc, speed, i_q, omega_ref):
    """X of eq. (31) from speed [rad/s] and i_q [A] at reference omega_ref [rad/s]."""
    return omega_ref - speed, (-pc[PC_KT] * i_q + pc[PC_B] * omega_ref) / pc[PC_J]


def pmsm_plant_step(pl, pc, u_q, load_torque_nm):
    """Advance the PMSM one sample with u_q [V] and T_L [N m] held; returns the applied u_q."""
    if pl[PL_TRIPPED] != 0.0 or pl[PL_DISABLED] != 0.0:
        return pmsm_coast_step(pl, pc, load_torque_nm)
    lim = pc[PC_LIMIT]
    if u_q > lim:
        u_q = lim
        pl[PL_CLIPPED] += 1.0
    elif u_q < -lim:
        u_q = -lim
        pl[PL_CLIPPED] += 1.0
    w = pl[PL_SPEED]
    i = pl[PL_IQ]
    th = pl[PL_THETA]
    pl[PL_SPEED] = pc[0] * w + pc[1] * i + pc[3] * u_q + pc[4] * load_torque_nm
    pl[PL_IQ] = pc[5] * w + pc[6] * i + pc[8] * u_q + pc[9] * load_torque_nm
    pl[PL_THETA] = th + pc[10] * w + pc[11] * i + pc[13] * u_q + pc[14] * load_torque_nm
    pmsm_trip_check(pl, pc)
    return u_q


def pmsm_trip_check(pl, pc):
    """Latch the over-current trip when |i_q| exceeds the trip level."""
    i = pl[PL_IQ]
    trip = pc[PC_TRIP]
    if (i > trip or i < -trip) and pl[PL_TRIPPED] == 0.0:
        pl[PL_TRIPPED] = 1.0
        pl[PL_TRIP_IQ] = i


def pmsm_coast_step(pl, pc, load_torque_nm):
    """
    One sample of the drive off (all switches open): the motor coasts; returns 0.0 (applied).

    No current while i_q = 0 and the back-EMF is within the DC link (diodes blocked); otherwise
    the winding sees the voltage that brings i_q to 0 at the end of the sample (the plant's own
    ZOH row of i_q solved for u_q), clamped by the freewheeling diodes to +-V_dc/sqrt(3).
    """
    lim = pc[PC_LIMIT]
    w = pl[PL_SPEED]
    i = pl[PL_IQ]
    th = pl[PL_THETA]
    e = pc[PC_KT] * w
    if i == 0.0 and -lim <= e <= lim:
        pl[PL_SPEED] = pc[PC_COAST_WW] * w + pc[PC_COAST_WT] * load_torque_nm
        pl[PL_THETA] = th + pc[PC_COAST_TW] * w + pc[PC_COAST_TT] * load_torque_nm
        return 0.0
    u = -(pc[5] * w + pc[6] * i + pc[9] * load_torque_nm) / pc[8]
    nulled = True
    if u > lim:
        u = lim
        nulled = False
    elif u < -lim:
        u = -lim
        nulled = False
    pl[PL_SPEED] = pc[0] * w + pc[1] * i + pc[3] * u + pc[4] * load_torque_nm
    pl[PL_IQ] = 0.0 if nulled else pc[5] * w + pc[6] * i + pc[8] * u + pc[9] * load_torque_nm
    pl[PL_THETA] = th + pc[10] * w + pc[11] * i + pc[13] * u + pc[14] * load_torque_nm
    pmsm_trip_check(pl, pc)
    return 0.0


def mt_next(mt, rs):
    """Next 32-bit output of MT19937 (CPython's genrand_uint32)."""
    i = int(rs[0])
    if i >= MT_N:
        for kk in range(MT_N - MT_M):
            y = (mt[kk] & MT_UPPER) | (mt[kk + 1] & MT_LOWER)
            mt[kk] = mt[kk + MT_M] ^ (y >> 1) ^ (MT_MATRIX_A if y & 1 else 0)
        for kk in range(MT_N - MT_M, MT_N - 1):
            y = (mt[kk] & MT_UPPER) | (mt[kk + 1] & MT_LOWER)
            mt[kk] = mt[kk + MT_M - MT_N] ^ (y >> 1) ^ (MT_MATRIX_A if y & 1 else 0)
        y = (mt[MT_N - 1] & MT_UPPER) | (mt[0] & MT_LOWER)
        mt[MT_N - 1] = mt[MT_M - 1] ^ (y >> 1) ^ (MT_MATRIX_A if y & 1 else 0)
        i = 0
    y = mt[i]
    rs[0] = i + 1
    y ^= y >> 11
    y ^= (y << 7) & 0x9D2C5680
    y ^= (y << 15) & 0xEFC60000
    y ^= y >> 18
    return y


def rng_random(mt, rs):
    """random.Random.random(): a double in [0, 1) from two 32-bit outputs."""
    a = mt_next(mt, rs) >> 5
    b = mt_next(mt, rs) >> 6
    return (a * 67108864.0 + b) * (1.0 / 9007199254740992.0)


def rng_gauss(mt, rs, mu, sigma):
    """random.Random.gauss(mu, sigma), with its cached second normal."""
    if rs[1] != 0.0:
        z = rs[2]
        rs[1] = 0.0
    else:
        x2pi = rng_random(mt, rs) * TWOPI
        g2rad = math.sqrt(-2.0 * math.log(1.0 - rng_random(mt, rs)))
        z = math.cos(x2pi) * g2rad
        rs[2] = math.sin(x2pi) * g2rad
        rs[1] = 1.0
    return mu + z * sigma


def pmsm_measure(pl, pc, mt, rs):
    """(speed [rad/s], i_q [A]) as the sensors see them: true values plus seeded noise."""
    sn = pc[PC_SPEED_NOISE]
    cn = pc[PC_CURRENT_NOISE]
    if sn != 0.0 or cn != 0.0:
        speed = pl[PL_SPEED] + rng_gauss(mt, rs, 0.0, sn)
        i_q = pl[PL_IQ] + rng_gauss(mt, rs, 0.0, cn)
        return speed, i_q
    return pl[PL_SPEED], pl[PL_IQ]


def noise_table(pc, mt, rs, out):
    """
    Draw the sensor noise :func:`pmsm_measure` adds at each of ``out.shape[0]`` samples.

    out[k] = (speed noise [rad/s], current noise [A]) of sample k, drawn in pmsm_measure's
    order from the generator state (mt, rs), which advances.  Runs that share a seed and the
    noise levels (a sweep) share the table: the loop adds out[k] instead of drawing, the same
    doubles.  Only for noise on (either level non-zero), as pmsm_measure draws only then.
    """
    sn = pc[PC_SPEED_NOISE]
    cn = pc[PC_CURRENT_NOISE]
    for k in range(out.shape[0]):
        out[k, 0] = rng_gauss(mt, rs, 0.0, sn)
        out[k, 1] = rng_gauss(mt, rs, 0.0, cn)


def schedule_index(times, idx, t):
    """Index of the piece of a schedule in force at t, from the index at an earlier time."""
    while idx + 1 < times.shape[0] and times[idx + 1] <= t + 1e-12:
        idx += 1
    return idx


# ---- baseline (baseline.py): command-filtered backstepping, ref. [17] -----------------------
# coefficients bc = [n, dt, 1/b, k_1..k_n, w_1..w_(n-1), 1 - exp(-w_i dt) for i < n]
# state bs = [1.0 before the first sample, x_(2,c)..x_(n,c), xi_1..xi_(n-1), alpha_1..alpha_(n-1)]


def baseline_candidate(bc, bs, fv, x, yr0, yr1):
    """
    Return the baseline's u / b for x, f values fv and y_r, y_r'; advance filters and xi.

    Operation for operation :meth:`.baseline.CommandFilteredBackstepping.step`.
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
# spec ms = [dt, transient_s, recovery_band_rpm, pmsm (1/0), t0 (first load step in the run,
#            NaN: none), t1 (end of its window), pre_window_s, n_starts, start_1..start_n]
MS_DT = 0
MS_TRANSIENT = 1
MS_BAND = 2
MS_PMSM = 3
MS_T0 = 4
MS_T1 = 5
MS_PRE = 6
MS_N_STARTS = 7
MS_STARTS = 8
# accumulators
MA_SAMPLES = 0
MA_TRIGGERS = 1
MA_SATURATED = 2
MA_IAE = 3  # sum |e|
MA_MAX_ERR = 4  # max |e| outside the transient windows
MA_KEPT = 5  # samples outside them
MA_FINAL_ERR = 6
MA_ENERGY = 7  # sum u^2
MA_T_FIRST = 8  # first trigger instant
MA_T_LAST = 9  # last trigger instant
MA_MIN_GAP = 10
MA_SQ_ERR_RPM = 11  # sum of squared speed error (kept samples)
MA_MAX_IQ = 12
MA_PRE_SUM = 13  # speed before the load step
MA_PRE_N = 14
MA_WIN_N = 15  # samples in the load window
MA_PRE = 16  # mean speed before the step (set at the first window sample)
MA_WIN_MIN = 17  # lowest speed in the window
MA_WIN_DIP = 18  # largest shortfall below the reference in the window
MA_OUT_ANY = 19  # some window sample outside the recovery band
MA_OUT_LAST = 20  # the latest window sample was outside it
MA_T_BACK = 21  # time of the sample after the latest outside one
MA_SIZE = 22


def metrics_reset(acc):
    """Start the accumulators of a run."""
    for i in range(MA_SIZE):
        acc[i] = 0.0
    acc[MA_MAX_ERR] = -math.inf
    acc[MA_T_FIRST] = math.nan
    acc[MA_T_LAST] = math.nan
    acc[MA_MIN_GAP] = math.inf
    acc[MA_MAX_IQ] = -math.inf
    acc[MA_WIN_MIN] = math.inf
    acc[MA_WIN_DIP] = -math.inf


def metrics_update(acc, ms, t, e, u, fired, saturated, speed_rpm, speed_ref_rpm, i_q):
    """Add one sample (t [s], error e = y - y_r, held u, ...; PMSM speeds in rpm, i_q [A])."""
    keep, pre, win = metrics_windows(ms, t)
    metrics_add(acc, ms, keep, pre, win, t, e, u, fired, saturated, speed_rpm, speed_ref_rpm, i_q)


def metrics_windows(ms, t):
    """
    Return which windows of the spec ms the sample at t [s] is in: (kept, pre-load, load).

    kept: outside the transient windows after the start and each reference change; pre-load:
    within ``ms[MS_PRE]`` before the first load step; load: from that step to ``ms[MS_T1]``
    (both False without a load step).  The same for every run of a spec: a sweep's lanes share it.
    """
    keep = True
    for j in range(int(ms[MS_N_STARTS])):
        s = ms[MS_STARTS + j]
        if t >= s - 1e-12 and t < s + ms[MS_TRANSIENT] - 1e-12:
            keep = False
    t0 = ms[MS_T0]
    if math.isnan(t0):
        return keep, False, False
    pre = t >= t0 - ms[MS_PRE] - 1e-12 and t < t0 - 1e-12
    win = t >= t0 - 1e-12 and t < ms[MS_T1]
    return keep, pre, win


def metrics_add(
    acc, ms, keep, pre, win, t, e, u, fired, saturated, speed_rpm, speed_ref_rpm, i_q
):  # fmt: skip
    """:func:`metrics_update` of a sample whose windows (:func:`metrics_windows`) are known."""
    acc[MA_SAMPLES] += 1.0
    if fired:
        acc[MA_TRIGGERS] += 1.0
        if math.isnan(acc[MA_T_FIRST]):
            acc[MA_T_FIRST] = t
        else:
            gap = t - acc[MA_T_LAST]
            if gap < acc[MA_MIN_GAP]:
                acc[MA_MIN_GAP] = gap
        acc[MA_T_LAST] = t
    if saturated:
        acc[MA_SATURATED] += 1.0
    ae = abs(e)
    acc[MA_IAE] += ae
    acc[MA_FINAL_ERR] = ae
    acc[MA_ENERGY] += u * u
    if keep:
        acc[MA_KEPT] += 1.0
        if not math.isnan(acc[MA_MAX_ERR]) and not ae <= acc[MA_MAX_ERR]:
            acc[MA_MAX_ERR] = ae  # a NaN stays, as in numpy's max
    if ms[MS_PMSM] == 0.0:
        return
    if keep:
        d = speed_ref_rpm - speed_rpm
        acc[MA_SQ_ERR_RPM] += d * d
    ai = abs(i_q)
    if not math.isnan(acc[MA_MAX_IQ]) and not ai <= acc[MA_MAX_IQ]:
        acc[MA_MAX_IQ] = ai
    if pre:
        acc[MA_PRE_SUM] += speed_rpm
        acc[MA_PRE_N] += 1.0
    if win:
        if acc[MA_WIN_N] == 0.0 and acc[MA_PRE_N] > 0.0:
            acc[MA_PRE] = acc[MA_PRE_SUM] / acc[MA_PRE_N]
        acc[MA_WIN_N] += 1.0
        if speed_rpm < acc[MA_WIN_MIN]:
            acc[MA_WIN_MIN] = speed_rpm
        d = speed_ref_rpm - speed_rpm
        if d > acc[MA_WIN_DIP]:
            acc[MA_WIN_DIP] = d
        outside = abs(speed_rpm - acc[MA_PRE]) > ms[MS_BAND]
        if outside:
            acc[MA_OUT_ANY] = 1.0
        elif acc[MA_OUT_LAST] != 0.0:
            acc[MA_T_BACK] = t
        acc[MA_OUT_LAST] = 1.0 if outside else 0.0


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
# wt = [base bytes, window samples W, n_pos, n_neg, pos_1..pos_n, neg_1..neg_m]: a line is
# base + #{pos_i <= u} bytes for u >= 0 and base + #{neg_j >= u} for u < 0 (sign and integer
# digits; the thresholds come from the protocol's own formatter, see sweep.py).
# wacc = [total bytes, bytes in the last W samples, most bytes in any W samples, triggers in
#         the last W samples, most triggers in any W samples, ring of W bytes, ring of W fired]
WT_BASE = 0
WT_WINDOW = 1
WT_N_POS = 2
WT_N_NEG = 3
WT_THRESHOLDS = 4
WA_TOTAL = 0
WA_WINDOW = 1
WA_PEAK = 2
WA_T_WINDOW = 3
WA_T_PEAK = 4
WA_RING = 5


def wire_bytes(wt, u):
    """Length of the target line for u (transmitted units) [bytes]."""
    n = wt[WT_BASE]
    n_pos = int(wt[WT_N_POS])
    if u >= 0.0:
        for i in range(n_pos):
            if u >= wt[WT_THRESHOLDS + i]:
                n += 1.0
    else:
        for j in range(int(wt[WT_N_NEG])):
            if u <= wt[WT_THRESHOLDS + n_pos + j]:
                n += 1.0
    return n


def wire_update(wt, wacc, k, nbytes):
    """Account sample k's bytes (0: no trigger); the peaks over any W consecutive samples."""
    w = int(wt[WT_WINDOW])
    wire_add(wacc, w, WA_RING + k % w, k >= w - 1, nbytes)


def wire_add(wacc, w, slot, full, nbytes):
    """
    :func:`wire_update` with its window W, the sample's ring slot and whether W samples are in.

    (The same for every run of a sweep at a sample: the lanes compute them once.)
    """
    fired = 1.0 if nbytes > 0.0 else 0.0
    wacc[WA_TOTAL] += nbytes
    wacc[WA_WINDOW] += nbytes - wacc[slot]
    wacc[WA_T_WINDOW] += fired - wacc[slot + w]
    wacc[slot] = nbytes
    wacc[slot + w] = fired
    if full:
        if wacc[WA_WINDOW] > wacc[WA_PEAK]:
            wacc[WA_PEAK] = wacc[WA_WINDOW]
        if wacc[WA_T_WINDOW] > wacc[WA_T_PEAK]:
            wacc[WA_T_PEAK] = wacc[WA_T_WINDOW]


def account(k, t, y, y_ref, dec, speed, i_q, w_ref, acc, ms, wt, wacc):
    """Account one sample for the sweep: metrics and link bytes (nothing recorded)."""
    fired = dec[0]
    u = dec[1]
    if acc.shape[0] > 0:
        rpm = 60.0 / (2.0 * math.pi)
        metrics_update(acc, ms, t, y - y_ref, u, fired, dec[3], speed * rpm, w_ref * rpm, i_q)
    if wt.shape[0] > 0:
        wire_update(wt, wacc, k, wire_bytes(wt, u) if fired else 0.0)
