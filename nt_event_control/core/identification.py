# SPDX-FileCopyrightText: 2026 nt_event_control maintainers
# SPDX-License-Identifier: Apache-2.0

r"""
Identify a surface PMSM's R_s, L_s, psi_f, J, B (and Coulomb friction) from u_q, i_q, speed.

The model is the plant's own (:class:`~.pmsm.PMSMPlant`, paper eq. 30 with i_d = 0), discretized
exactly (zero-order hold, :func:`~.observer.zoh_discretize`) at the sample period dt:

    J omega'  = k_t i_q - B omega - T_c sign(omega),      k_t = n_p psi_f
    L_s i_q'  = -R_s i_q - k_t omega + u_q

so that over samples with u_q held, x = (omega, i_q) moves as x_{k+1} = Phi x_k + Gamma (u_q, T_c)
and, from any x_0 of such a run, x_j = x_ss + Phi^j (x_0 - x_ss) with the fixed point x_ss.
With the drive disabled (coasting, i_q = 0): omega_j = omega_ss + phi^j (omega_0 - omega_ss),
phi = exp(-B dt / J), omega_ss = -T_c sign(omega) / B.

**Segments.**  A record is cut where the reported u_q changes or the drive is switched: a new
target reaches the board between two samples at an instant the samples do not show, so the
interval in which it changed is left out.  Each segment then starts at its first sample with its
state x_0 unknown (a nuisance parameter): the fit is a multiple-shooting output-error fit in which
every x_0 is solved by linear least squares for the current motor parameters (variable
projection), so the noise on the measured states is never fed back into the model.  The
residuals are weighted by each channel's noise (estimated from the residuals of a first pass,
floored at the monitor's quantization) and minimized by :func:`scipy.optimize.least_squares` over
the logarithms of R_s, L_s, k_t, J, B (positive by construction).

**Intervals.**  95 % intervals from the Gauss-Newton covariance s^2 (J^T J)^-1 at the solution
(J the Jacobian of the projected, weighted residuals: the nuisance states are accounted for),
s^2 the weighted residual variance, on the log scale: value x (1 +- 1.96 sigma).  They assume
white noise and the model being right; the fit also reports each channel's residual RMS and the
share of the signal variance it leaves (1 - R^2).

**What a sample rate can identify.**  L_s is seen only through the current's transient after a
step, a = exp(-R_s dt / L_s) per sample: at 2 kHz Table 1's motor (L/R = 0.56 ms, a = 0.41) and
a gimbal motor (L/R ~ 0.3 ms, a ~ 0.2) are identifiable; when L/R is much below dt / 3
(a < 0.05) the transient is gone within a sample and L_s's interval says so (:attr:`Fit.poor`
names it).  R_s and k_t come from the quasi-static balance u_q = R_s i_q + k_t omega, J from the
accelerations, B and T_c from the coast-down (and the steady currents), at any rate that resolves
the mechanical time constant.
"""

from __future__ import annotations

from dataclasses import dataclass
from dataclasses import field
import math

import numpy as np
from scipy.optimize import least_squares

from .observer import zoh_discretize


NAMES = (
    'stator_resistance_ohm',
    'stator_inductance_h',
    'torque_constant_nm_per_a',
    'rotor_inertia_kgm2',
    'viscous_damping_nms_per_rad',
    'coulomb_friction_nm',
)
UNITS = {
    'stator_resistance_ohm': 'ohm',
    'stator_inductance_h': 'H',
    'torque_constant_nm_per_a': 'N m/A',
    'flux_linkage_wb': 'Wb',
    'rotor_inertia_kgm2': 'kg m^2',
    'viscous_damping_nms_per_rad': 'N m s/rad',
    'coulomb_friction_nm': 'N m',
}
Z95 = 1.959963984540054
MIN_SEGMENT = 4  # samples; shorter runs of one u_q carry almost nothing but two nuisance states
DRIVE, COAST = 'drive', 'coast'
NOISE_MARGIN = 1.5  # residual RMS allowed over the noise measured at rest
NEGLIGIBLE_SHARE = 1e-3  # of a channel's variance: a residual this small is no misfit
START_AGREEMENT = 1.5  # k_t, J within this factor of the segment-average estimates


class IdentificationError(ValueError):
    """The record cannot be fitted (too short, no excitation); the message says what is missing."""


@dataclass
class Record:
    """
    Samples at ``sample_rate_hz``: applied u_q [V], i_q [A], speed [rad/s], drive enabled.

    ``quantization``: the monitor's resolution (speed rad/s, current A), floors of the noise.
    """

    sample_rate_hz: float
    u_q: np.ndarray
    i_q: np.ndarray
    speed: np.ndarray
    enabled: np.ndarray
    quantization: tuple = (1e-3, 1e-6)
    rest_noise: tuple | None = None  # (speed rad/s, current A) std at rest, if measured

    def __post_init__(self):
        self.u_q = np.asarray(self.u_q, dtype=float)
        self.i_q = np.asarray(self.i_q, dtype=float)
        self.speed = np.asarray(self.speed, dtype=float)
        self.enabled = np.asarray(self.enabled, dtype=bool)
        n = self.u_q.size
        if not (self.i_q.size == self.speed.size == self.enabled.size == n):
            raise IdentificationError('u_q, i_q, speed and enabled must have the same length')

    def __len__(self) -> int:
        return int(self.u_q.size)


@dataclass(frozen=True)
class Segment:
    """Samples [start, stop) with one held input: ``kind`` DRIVE (u_q) or COAST (drive off)."""

    start: int
    stop: int
    kind: str
    u_q: float
    sign: float  # sign of the speed (Coulomb friction's direction)


def segments(record: Record, coast_skip: int = 2) -> list[Segment]:
    """
    Cut a record into runs of one held input (see the module docstring).

    A drive segment starts at the first sample that shows the new u_q (the change fell in the
    interval before it); a coast segment starts ``coast_skip`` samples after the drive went off
    (the current decays through the diodes first).  Segments in which the speed changes sign or
    shorter than MIN_SEGMENT samples are left out.
    """
    u, en, w = record.u_q, record.enabled, record.speed
    n = len(record)
    out = []
    k = 0
    while k < n:
        j = k + 1
        while j < n and en[j] == en[k] and (not en[k] or u[j] == u[k]):
            j += 1
        start = k if en[k] else k + coast_skip
        if j - start >= MIN_SEGMENT:
            s = np.sign(w[start:j])
            if np.all(s == s[0]) and s[0] != 0:
                out.append(Segment(start, j, DRIVE if en[k] else COAST, float(u[k]), float(s[0])))
        k = j
    return out


def continuous_model(theta) -> tuple[np.ndarray, np.ndarray]:
    """
    Return (A, B) of d(omega, i_q)/dt = A (omega, i_q) + B (u_q, T), theta = (R, L, k_t, J, B).

    The same matrices as :class:`~.pmsm.PMSMPlant` (without its angle row); T is a load torque.
    """
    r, ls, kt, j, bv = theta[:5]
    a = np.array([[-bv / j, kt / j], [-kt / ls, -r / ls]])
    b = np.array([[0.0, -1.0 / j], [1.0 / ls, 0.0]])
    return a, b


@dataclass
class Fit:
    """The identified motor: values, 95 % half-widths, residuals and the verdict."""

    values: dict
    half_width: dict
    residual_rms: dict  # per channel, in its unit
    unexplained: dict  # 1 - R^2 per channel
    samples: int
    segments: int
    coulomb_included: bool
    pole_pairs: float
    poor: list = field(default_factory=list)  # why the fit is not good enough (empty: good)
    notes: list = field(default_factory=list)
    fitted: dict = field(default_factory=dict)  # per-sample model outputs (nan outside)

    def relative_half_width(self, name: str) -> float:
        v = self.values[name]
        return abs(self.half_width[name] / v) if v else math.inf


class _Problem:
    """The projected, weighted residuals of a record for a parameter vector (vectorized)."""

    def __init__(self, record: Record, segs: list[Segment], coulomb: bool, fixed_log_l=None):
        self.fixed_log_l = fixed_log_l  # log L_s when it is given, not fitted
        self.rec = record
        self.dt = 1.0 / record.sample_rate_hz
        self.coulomb = coulomb
        self.weights = (1.0, 1.0)
        self.tc_scale = 1.0
        drive = [s for s in segs if s.kind == DRIVE]
        coast = [s for s in segs if s.kind == COAST]
        self.drive, self.coast = drive, coast

        def layout(group):
            idx = np.concatenate([np.arange(s.start, s.stop) for s in group])
            j = np.concatenate([np.arange(s.stop - s.start) for s in group])
            seg = np.concatenate([np.full(s.stop - s.start, n) for n, s in enumerate(group)])
            starts = np.cumsum([0] + [s.stop - s.start for s in group[:-1]])
            return idx, j, seg, starts

        self.d_idx, self.d_j, self.d_seg, self.d_starts = layout(drive)
        self.d_y = np.stack([record.speed[self.d_idx], record.i_q[self.d_idx]], axis=1)
        self.d_in = np.array([[s.u_q, s.sign] for s in drive])
        self.longest = int(self.d_j.max()) + 1
        if coast:
            self.c_idx, self.c_j, self.c_seg, self.c_starts = layout(coast)
            self.c_y = record.speed[self.c_idx]
            self.c_sign = np.array([s.sign for s in coast])
        self.size = 2 * self.d_idx.size + (self.c_idx.size if coast else 0)

    def full(self, q) -> np.ndarray:
        """Return the parameter vector with a given L_s put back in (the fit varies the rest)."""
        q = np.asarray(q, dtype=float)
        return q if self.fixed_log_l is None else np.insert(q, 1, self.fixed_log_l)

    def theta(self, q) -> tuple:
        p = self.full(q)
        t = tuple(math.exp(v) for v in p[:5])
        tc = p[5] * self.tc_scale if self.coulomb else 0.0
        return t + (tc,)

    def responses(self, theta):
        """Model outputs (drive: (n, 2); coast: (n,)) with each segment's best x_0 (VarPro)."""
        a, b = continuous_model(theta)
        phi, gam = zoh_discretize(a, b, self.dt)
        tc = theta[5]
        wv = np.array(self.weights)
        mu, v = np.linalg.eig(phi)
        vinv = np.linalg.inv(v)
        steps = np.arange(self.longest)
        powers = np.real(np.einsum('ik,jk,kl->jil', v, mu[None, :] ** steps[:, None], vinv))
        gain = np.linalg.solve(np.eye(2) - phi, gam)  # x_ss = gain (u_q, T)
        inputs = np.stack([self.d_in[:, 0], tc * self.d_in[:, 1]], axis=1)
        x_ss = (inputs @ gain.T)[self.d_seg]
        m = powers[self.d_j]  # Phi^j per sample, (n, 2, 2)
        mw = m / wv[None, :, None]
        rw = (self.d_y - x_ss) / wv[None, :]
        g = np.add.reduceat(np.einsum('nij,nik->njk', mw, mw), self.d_starts, axis=0)
        h = np.add.reduceat(np.einsum('nij,ni->nj', mw, rw), self.d_starts, axis=0)
        z = np.linalg.solve(g, h[:, :, None])[:, :, 0]
        drive = x_ss + np.einsum('nij,nj->ni', m, z[self.d_seg])
        coast = None
        if self.coast:
            ph = math.exp(-theta[4] * self.dt / theta[3])
            w_ss = (-tc * self.c_sign / theta[4])[self.c_seg]
            pw = ph ** self.c_j.astype(float)
            num = np.add.reduceat(pw * (self.c_y - w_ss), self.c_starts)
            den = np.add.reduceat(pw * pw, self.c_starts)
            coast = w_ss + pw * (num / den)[self.c_seg]
        return drive, coast

    def residuals(self, p) -> np.ndarray:
        try:
            with np.errstate(all='ignore'):
                drive, coast = self.responses(self.theta(p))
        except (np.linalg.LinAlgError, OverflowError, ValueError):
            return np.full(self.size, 1e6)
        wv = self.weights
        parts = [((self.d_y - drive) / np.array(wv)[None, :]).ravel()]
        if coast is not None:
            parts.append((self.c_y - coast) / wv[0])
        out = np.concatenate(parts)
        return out if np.all(np.isfinite(out)) else np.full(self.size, 1e6)

    def channel_residuals(self, p) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Unweighted residuals and data: speed (all segments), current (drive segments)."""
        drive, coast = self.responses(self.theta(p))
        rw = self.d_y[:, 0] - drive[:, 0]
        yw = self.d_y[:, 0]
        if coast is not None:
            rw = np.concatenate([rw, self.c_y - coast])
            yw = np.concatenate([yw, self.c_y])
        return rw, self.d_y[:, 1] - drive[:, 1], yw, self.d_y[:, 1]

    def fitted(self, p, n: int) -> dict:
        """Model outputs on the record's sample grid (nan where no segment is fitted)."""
        drive, coast = self.responses(self.theta(p))
        out = {'speed': np.full(n, np.nan), 'i_q': np.full(n, np.nan)}
        out['speed'][self.d_idx] = drive[:, 0]
        out['i_q'][self.d_idx] = drive[:, 1]
        if coast is not None:
            out['speed'][self.c_idx] = coast
        return out


def initial_guess(record: Record, segs: list[Segment]) -> np.ndarray:
    """
    Return a rough log (R, L, k_t, J, B) from segment averages, for the start of the fit.

    Averages keep the sensor noise out: R and k_t from the quasi-static balance
    u_q = R i_q + k_t omega over each drive segment's later half (its mean current and speed);
    J and B from the momentum balance over each drive segment, J (omega_end - omega_start) +
    B int omega dt = k_t int i_q dt (the ends averaged over 3 samples); B from the coast-down's
    decay when there is one; L from the current's equation error with R and k_t fixed.
    """
    rec = record
    dt = 1.0 / rec.sample_rate_hz
    q_rows, q_rhs, m_rows, m_rhs, l_x, l_y = [], [], [], [], [], []
    drive = [s for s in segs if s.kind == DRIVE]
    if not drive:
        raise IdentificationError('no sample with the drive on and the rotor turning')
    for s in drive:
        sl = slice(s.start, s.stop)
        i, w = rec.i_q[sl], rec.speed[sl]
        half = i.size // 2
        q_rows.append([float(np.mean(i[half:])), float(np.mean(w[half:]))])
        q_rhs.append(s.u_q)
        if i.size >= 8:
            m_rows.append([float(np.mean(w[-3:]) - np.mean(w[:3])), float(np.sum(w[1:-2])) * dt])
            m_rhs.append(float(np.sum(i[1:-2])) * dt)
    r, kt = np.linalg.lstsq(np.array(q_rows), np.array(q_rhs), rcond=None)[0]
    if not (r > 0 and kt > 0):
        raise IdentificationError(
            f'the quasi-static balance u_q = R i_q + k_t omega gives R = {r:.3g} ohm, '
            f'k_t = {kt:.3g} N m/A: the record shows no usable response to u_q'
        )
    j, b = 1e-5, 1e-6
    if len(m_rows) >= 2:
        j_kt, b_kt = np.linalg.lstsq(np.array(m_rows), np.array(m_rhs), rcond=None)[0]
        j = j_kt * kt if j_kt > 0 else j
        b = b_kt * kt if b_kt > 0 else j / 10.0
    for s in segs:
        if s.kind == COAST:
            w = rec.speed[slice(s.start, s.stop)]
            w0, w1 = float(np.mean(w[:3])), float(np.mean(w[-3:]))
            if w1 * w0 > 0 and abs(w1) < abs(w0):
                b = j * math.log(w0 / w1) / ((s.stop - s.start - 3) * dt)
                break
    for s in drive:
        sl = slice(s.start, s.stop)
        i, w = rec.i_q[sl], rec.speed[sl]
        l_x.append(np.diff(i) / dt)
        l_y.append(s.u_q - r * i[:-1] - kt * w[:-1])
    lx, ly = np.concatenate(l_x), np.concatenate(l_y)
    ls = float(lx @ ly / (lx @ lx)) if lx @ lx > 0 else 0.0
    ls = ls if ls > 0.1 * r * dt else r * dt
    return np.log([r, ls, kt, j, max(b, 1e-12)])


def equation_error_guess(record: Record, segs: list[Segment]) -> np.ndarray:
    """
    Return a second start, log (R, L, k_t, J, B), by sample-wise equation error.

    u_q = R i_q + k_t omega + L di_q/dt over every drive sample (forward differences), J and B
    from the segment averages of :func:`initial_guess`.
    """
    rows, rhs = [], []
    dt = 1.0 / record.sample_rate_hz
    for s in segs:
        if s.kind == DRIVE:
            sl = slice(s.start, s.stop)
            i, w = record.i_q[sl], record.speed[sl]
            rows.append(np.stack([i[:-1], w[:-1], np.diff(i) / dt], axis=1))
            rhs.append(np.full(i.size - 1, s.u_q))
    r, kt, ls = np.linalg.lstsq(np.concatenate(rows), np.concatenate(rhs), rcond=None)[0]
    base = initial_guess(record, segs)
    if not (r > 0 and kt > 0 and ls > 0):
        return np.full(5, np.nan)
    return np.array([math.log(r), math.log(ls), math.log(kt), base[3], base[4]])


def identify(
    record: Record,
    pole_pairs: float,
    coulomb: bool | None = None,
    max_relative_half_width: float = 0.05,
    max_unexplained: float = 0.02,
    inductance_h: float | None = None,
) -> Fit:
    """
    Fit the record; ``coulomb`` None: include T_c when it is significant (|T_c| > 3 sigma).

    A fit is ``poor`` (with the reasons) when R_s, L_s, k_t or J has a 95 % half-width above
    ``max_relative_half_width`` of its value, or a channel's residual RMS exceeds NOISE_MARGIN x
    the record's noise at rest (``rest_noise``) while leaving more than NEGLIGIBLE_SHARE of its
    variance unexplained (without ``rest_noise``: the model leaves more than
    ``max_unexplained`` of a channel's variance unexplained).  B's interval is reported but
    does not make a fit poor (it is small next to the other terms for most motors).
    ``inductance_h``: L_s given (from a data sheet), not fitted; its interval is then 0.
    """
    segs = segments(record)
    if not any(s.kind == DRIVE for s in segs):
        raise IdentificationError('the record has no drive segment to fit')
    if coulomb is None:
        plain = identify(record, pole_pairs, False, max_relative_half_width, max_unexplained,
                         inductance_h)  # fmt: skip
        if not any(s.kind == COAST for s in segs) and len({s.u_q for s in segs}) < 3:
            return plain
        with_tc = identify(record, pole_pairs, True, max_relative_half_width, max_unexplained,
                           inductance_h)  # fmt: skip
        tc, hw = with_tc.values['coulomb_friction_nm'], with_tc.half_width['coulomb_friction_nm']
        if abs(tc) > 3.0 * hw / Z95:
            with_tc.notes.append(f'Coulomb friction included: {tc:.4g} N m (> 3 sigma)')
            return with_tc
        plain.notes.append(
            f'Coulomb friction left out: {tc:.3g} +- {hw:.2g} N m is not significant'
        )
        return plain
    fixed = None if inductance_h is None else math.log(inductance_h)
    prob = _Problem(record, segs, coulomb, fixed)
    starts = [initial_guess(record, segs), equation_error_guess(record, segs)]
    if fixed is not None:
        starts = [np.delete(p, 1) for p in starts]
    if coulomb:
        prob.tc_scale = math.exp(starts[0][2]) * max(1e-3, float(np.max(np.abs(record.i_q))))
        prob.tc_scale *= 1e-2
        starts = [np.append(p, 0.0) for p in starts]
    q_w, q_i = record.quantization
    floor = (q_w / math.sqrt(12.0), q_i / math.sqrt(12.0))
    prob.weights = (
        max(floor[0], 1e-3 * float(np.max(np.abs(record.speed)))),
        max(floor[1], 1e-3 * float(np.max(np.abs(record.i_q)))),
    )
    p0 = starts[0]
    for n_pass in range(2):  # pass 1 with rough weights, pass 2 with the noise of pass 1's
        if n_pass == 0:  # from each start; the lower cost goes on
            sols = [least_squares(prob.residuals, p, method='lm', x_scale=1.0, max_nfev=4000)
                    for p in starts if np.all(np.isfinite(p))]
            sol = min(sols, key=lambda r: r.cost)
        else:
            sol = least_squares(prob.residuals, p0, method='lm', x_scale=1.0, max_nfev=4000)
        p0 = sol.x
        rw, ri, _, _ = prob.channel_residuals(p0)
        prob.weights = (
            max(floor[0], float(np.sqrt(np.mean(rw**2)))),
            max(floor[1], float(np.sqrt(np.mean(ri**2)))) if ri.size else 1.0,
        )
    sol = least_squares(prob.residuals, p0, method='lm', x_scale=1.0, max_nfev=4000)
    q = sol.x
    res = sol.fun
    jac = sol.jac
    n_nuis = sum(2 if s.kind == DRIVE else 1 for s in segs)
    dof = max(1, res.size - q.size - n_nuis)
    s2 = float(res @ res) / dof
    try:
        cov = s2 * np.linalg.inv(jac.T @ jac)
        sig = np.sqrt(np.maximum(np.diag(cov), 0.0))
    except np.linalg.LinAlgError:
        sig = np.full(q.size, np.inf)
    if fixed is not None:
        sig = np.insert(sig, 1, 0.0)
    p = q
    theta = prob.theta(p)
    values = dict(zip(NAMES, theta))
    half = {n: Z95 * theta[i] * sig[i] for i, n in enumerate(NAMES[:5])}
    half['coulomb_friction_nm'] = Z95 * sig[5] * prob.tc_scale if coulomb else 0.0
    values['flux_linkage_wb'] = values['torque_constant_nm_per_a'] / pole_pairs
    half['flux_linkage_wb'] = half['torque_constant_nm_per_a'] / pole_pairs
    rw, ri, yw, yi = prob.channel_residuals(p)
    rms = {
        'speed_rad_s': float(np.sqrt(np.mean(rw**2))),
        'current_a': float(np.sqrt(np.mean(ri**2))),
    }
    unexplained = {
        'speed_rad_s': float(np.var(rw) / max(np.var(yw), 1e-300)),
        'current_a': float(np.var(ri) / max(np.var(yi), 1e-300)),
    }
    fitted = prob.fitted(p, len(record))
    fit = Fit(
        values,
        half,
        rms,
        unexplained,
        res.size,
        len(segs),
        coulomb,
        float(pole_pairs),
        fitted=fitted,
    )
    if fixed is not None:
        fit.notes.append(f'L_s given: {inductance_h:.4g} H (not fitted)')
    for name in NAMES[:4]:
        if fixed is not None and name == 'stator_inductance_h':
            continue
        rel = fit.relative_half_width(name)
        if not rel <= max_relative_half_width:
            allowed = 100 * max_relative_half_width
            why = f'{name}: 95 % interval +-{100 * rel:.3g} % (allowed {allowed:g} %)'
            if name == 'stator_inductance_h':
                a = math.exp(
                    -values['stator_resistance_ohm']
                    / values['stator_inductance_h']
                    / record.sample_rate_hz
                )
                why += (
                    f'; the current transient decays by {a:.3g} per sample: L_s/R_s = '
                    f"{1e3 * values['stator_inductance_h'] / values['stator_resistance_ohm']:.3g}"
                    f' ms against a {1e3 / record.sample_rate_hz:.3g} ms sample period -- '
                    f'sample faster (smaller monitor_downsample) or give L_s from the datasheet'
                )
            fit.poor.append(why)
    noise = record.rest_noise
    for n, (ch, share) in enumerate(unexplained.items()):
        if noise is not None:
            expected = max(noise[n], floor[n])
            if not (rms[ch] <= NOISE_MARGIN * expected or share <= NEGLIGIBLE_SHARE):
                fit.poor.append(
                    f'the {ch} residual RMS {rms[ch]:.3g} is {rms[ch] / expected:.3g} x the '
                    f'noise at rest ({expected:.3g}; allowed {NOISE_MARGIN:g} x): the model does '
                    f'not explain the record'
                )
        elif not share <= max_unexplained:
            fit.poor.append(
                f'the model leaves {100 * share:.3g} % of the {ch} variance unexplained '
                f'(allowed {100 * max_unexplained:g} %): residual RMS {rms[ch]:.3g}'
            )
    start = np.exp(initial_guess(record, segs))
    for n, name in ((2, 'torque_constant_nm_per_a'), (3, 'rotor_inertia_kgm2')):  # fmt: skip
        ratio = values[name] / start[n]
        if not 1.0 / START_AGREEMENT <= ratio <= START_AGREEMENT:
            fit.poor.append(
                f'{name} = {values[name]:.4g} is {ratio:.3g} x the estimate from segment '
                f'averages ({start[n]:.4g}): the fit found another optimum -- too much noise '
                f'for the excitation'
            )
    if not sol.success:
        fit.poor.append(f'the least-squares fit did not converge: {sol.message}')
    return fit
