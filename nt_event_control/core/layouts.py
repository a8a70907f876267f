# SPDX-FileCopyrightText: 2026 nt_event_control maintainers
# SPDX-License-Identifier: Apache-2.0

"""
The state layouts of the core: where each number lives in the float64 arrays of the steps.

The classes of the core keep their state and coefficients in small arrays (one per trigger,
actuator stage, plant, ...); the per-sample functions of :mod:`.kernels` read and write them by
these indices, compiled or not.  Nothing but integers and floats here (the bottom floor).
"""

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

# ---- baseline (baseline.py): command-filtered backstepping, ref. [17] -----------------------
# coefficients bc = [n, dt, 1/b, k_1..k_n, w_1..w_(n-1), 1 - exp(-w_i dt) for i < n]
# state bs = [1.0 before the first sample, x_(2,c)..x_(n,c), xi_1..xi_(n-1), alpha_1..alpha_(n-1)]

# ---- figures of merit (metrics.py), accumulated sample by sample ----------------------------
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
