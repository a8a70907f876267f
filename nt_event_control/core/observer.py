# SPDX-FileCopyrightText: 2026 nt_event_control maintainers
# SPDX-License-Identifier: Apache-2.0

"""
Disturbance observers of eq. (4), discretized exactly (zero-order hold).

For a disturbed channel i of an order-n plant the extended state has
r = n - i + 2 entries, z_1 = x_i and z_{j+2} = d_i^{(j)} (eq. 3):

    dz^_1/dt = v + z^_2 + h_1 l   (x_i - z^_1),      v = x_{i+1} + f_i(x_1..x_i)
    dz^_j/dt = z^_{j+1} + h_j l^j (x_i - z^_1)       j = 2..r-1
    dz^_r/dt =            h_r l^r (x_i - z^_1)

(x_{n+1} := u).  The observer is linear in its own state with the inputs
(v, x_i), so with the inputs held over one sample (ZOH) its exact discrete
form is ``z^[k+1] = Ad z^[k] + Bd [v_k, x_i,k]`` with
``[[Ad, Bd], [0, I]] = expm([[A, B], [0, 0]] * dt)``.  Forward Euler and RK4
are unstable for the paper's PMSM gains at 20 kHz (|lambda dt| ~ 3.1); the
ZOH form is stable for any dt.

One channel's step is :func:`.kernels.zoh_channel_step`; the bank calls it per channel as
plain Python, or (attached by :mod:`.build` when numba is available) the compiled bank step
that :mod:`.compiled.codegen` generates for the model.
"""

from __future__ import annotations

import functools
from typing import Sequence

import numpy as np
from scipy.linalg import expm

from . import kernels as K
from .errors import ParameterError
from .validation import check_finite_vector
from .validation import check_hurwitz_coefficients
from .validation import check_positive


def observer_matrices(gains: Sequence[float], bandwidth: float) -> tuple[np.ndarray, np.ndarray]:
    """Continuous-time (A, B) of eq. (4) for inputs [v, x_i]; order r = len(gains)."""
    r = len(gains)
    a = np.zeros((r, r))
    b = np.zeros((r, 2))
    for j in range(r):
        gain = gains[j] * bandwidth ** (j + 1)
        if j + 1 < r:
            a[j, j + 1] = 1.0
        a[j, 0] -= gain
        b[j, 1] = gain
    b[0, 0] = 1.0
    return a, b


def zoh_discretize(a: np.ndarray, b: np.ndarray, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """
    Exact zero-order-hold discretization of dz/dt = A z + B w with w held over dt.

    Remembered for the same (A, B, dt): a sweep builds the same observers and plant again and
    again, and ``expm`` of these stiff matrices takes milliseconds.
    """
    a = np.asarray(a, dtype=float)
    b = np.asarray(b, dtype=float)
    ad, bd = _zoh(a.tobytes(), a.shape, b.tobytes(), b.shape, float(dt))
    return ad.copy(), bd.copy()


@functools.lru_cache(maxsize=256)
def _zoh(a_bytes, a_shape, b_bytes, b_shape, dt):
    a = np.frombuffer(a_bytes).reshape(a_shape)
    b = np.frombuffer(b_bytes).reshape(b_shape)
    r, m = b.shape
    aug = np.zeros((r + m, r + m))
    aug[:r, :r] = a
    aug[:r, r:] = b
    e = expm(aug * dt)
    return e[:r, :r], e[:r, r:]


class ChannelObserver:
    """
    Observer (4) for one disturbed channel ``channel`` (1-based) of an order-n plant.

    ``estimates`` are [d_i, d_i', ..., d_i^{(n-i)}] = z^_{i,2..r}.
    """

    def __init__(
        self,
        channel: int,
        n: int,
        gains: Sequence[float],
        bandwidth: float,
        dt: float,
        name: str | None = None,
    ):
        name = name or f'observer_gains_{channel}'
        r = n - channel + 2
        gains = check_finite_vector(name, gains, length=r)
        check_hurwitz_coefficients(
            name, gains, what='s^%d + h_1 s^%d + ... + h_%d' % (r, r - 1, r)
        )
        bw_name = name.replace('gains', 'bandwidth')
        check_positive(bw_name, bandwidth)
        if bandwidth < 1.0:
            raise ParameterError(
                bw_name, f'the bandwidth scale l must be >= 1 (eq. 4), got {bandwidth}'
            )
        check_positive('sample_rate_hz', 1.0 / dt if dt > 0 else -1.0)
        self.channel = channel
        self.order = r
        self.gains = tuple(gains)
        self.bandwidth = float(bandwidth)
        self.dt = float(dt)
        self.a, self.b = observer_matrices(gains, bandwidth)
        ad, bd = zoh_discretize(self.a, self.b, dt)
        self.ad, self.bd = ad, bd
        # own arrays until a bank takes the state over (then its arrays, at an offset)
        self._arrays = (np.zeros(r), 0, np.array(self.coefficients()), 0, np.zeros(r))
        self._bank = None

    @property
    def z(self) -> list[float]:
        """Observer state [z^_1, ..., z^_r] (eq. 4)."""
        z, off = self._arrays[0], self._arrays[1]
        end = off + self.order
        return z[off:end].tolist()

    @z.setter
    def z(self, value) -> None:
        z, off = self._arrays[0], self._arrays[1]
        end = off + self.order
        z[off:end] = value
        if self._bank is not None:
            self._bank._refresh_estimates()

    def reset(self, x_i: float) -> None:
        """Start at z^_1 = x_i with zero disturbance estimates."""
        self.z = [float(x_i)] + [0.0] * (self.order - 1)

    def step(self, v: float, x_i: float) -> None:
        """Advance one sample with v = x_{i+1} + f_i and x_i held over it."""
        z, off, co, co_off, tmp = self._arrays
        K.zoh_channel_step(z, off, self.order, co, co_off, v, x_i, tmp)
        if self._bank is not None:
            self._bank._refresh_estimates()

    def coefficients(self) -> list[float]:
        """Rows of [Ad | Bd], row-major: the layout of :func:`.kernels.zoh_channel_step`."""
        return [float(v) for v in np.hstack([self.ad, self.bd]).ravel()]

    @property
    def estimates(self) -> list[float]:
        """Return the [d_i, d_i^(1), ..., d_i^(n-i)] estimates, i.e. z^_{i,2..r}."""
        return self.z[1:]


class ObserverBank:
    """
    One :class:`ChannelObserver` per disturbed channel of a model (eq. 4).

    The flat estimate vector (``estimates``) concatenates, channel by channel in
    increasing order, [d_i, d_i', ..., d_i^{(n-i)}]; this is the layout the
    steady-state function (:mod:`steady_state`) takes and the layout of the
    ``estimates`` topic.

    ``exo`` are the exogenous values the observer's f_i are evaluated with.  For
    the PMSM the observer runs in the reference-free frame (omega_ref = 0),
    where f is the same function and the state has no jumps at reference steps;
    see :mod:`pmsm`.
    """

    def __init__(self, model, gains: dict, bandwidths: dict, dt: float):
        self.model = model
        self.n = model.n
        self.observers = []
        for ch in model.disturbed_channels:
            if ch not in gains:
                raise ParameterError(
                    f'observer_gains_{ch}', 'missing: channel %d is disturbed' % ch
                )
            if ch not in bandwidths:
                raise ParameterError(
                    f'observer_bandwidth_{ch}', 'missing: channel %d is disturbed' % ch
                )
            self.observers.append(ChannelObserver(ch, self.n, gains[ch], bandwidths[ch], dt))
        self._f = model.f_functions()
        self.started = False
        orders = [o.order for o in self.observers]
        self._z = np.zeros(max(1, sum(orders)))
        self._est = np.zeros(self.size)
        self._tmp = np.zeros(max(orders, default=1))
        self._oc = np.array([c for o in self.observers for c in o.coefficients()] or [0.0])
        off = co = 0
        for o in self.observers:
            o._arrays = (self._z, off, self._oc, co, self._tmp)
            o._bank = self
            off += o.order
            co += o.order * (o.order + 2)
        self._kernel = None  # the compiled bank step, once attached (compiled.attach)

    @property
    def compiled(self) -> bool:
        """Return whether the compiled step runs (else the same functions as plain Python)."""
        return self._kernel is not None

    def use_python(self) -> None:
        """Run the same functions as plain Python from now on (the state is kept)."""
        self._kernel = None

    def _refresh_estimates(self) -> None:
        off = e = 0
        for o in self.observers:
            r = o.order
            first, end, e_end = off + 1, off + r, e + r - 1
            self._est[e:e_end] = self._z[first:end]
            off += r
            e += r - 1

    @property
    def size(self) -> int:
        """Length of the flat estimate vector."""
        return sum(o.order - 1 for o in self.observers)

    def labels(self) -> list[str]:
        """Names of the flat estimates in the paper's notation, z_<i>_<j> = z^_{i,j}."""
        return [f'z_{o.channel}_{j}' for o in self.observers for j in range(2, o.order + 1)]

    def reset(self, x: Sequence[float]) -> None:
        """Initialize every channel at the measured state with zero disturbance estimates."""
        for o in self.observers:
            o.reset(x[o.channel - 1])
        self.started = True

    def resync(self, x: Sequence[float]) -> None:
        """
        Re-anchor every channel at the measured state x, keeping its disturbance estimates.

        For a break in the sample clock (samples lost): the O(1) alternative to stepping over
        the gap.  The load has not gone away with the samples, so the estimates stay.
        """
        for o in self.observers:
            z = list(o.z)
            z[0] = float(x[o.channel - 1])
            o.z = z
        self.started = True

    def step(self, x: Sequence[float], u: float, exo: Sequence[float] = ()) -> None:
        """Advance every channel one sample, with state x and paper-unit input u held over it."""
        k = self._kernel
        if k is not None:
            if type(x) is not tuple:
                x = tuple(x)
            if type(exo) is not tuple:
                exo = tuple(exo)
            k(self._mc, self._oc, self._z, self._est, self._tmp, x, u, exo)
            return
        n = self.n
        f = self._f
        z, oc, tmp = self._z, self._oc, self._tmp
        off = co = 0
        with np.errstate(all='ignore'):  # IEEE results, silently (numba's error model)
            for o in self.observers:
                i, r = o.channel - 1, o.order
                nxt = x[i + 1] if i + 1 < n else u
                K.zoh_channel_step(z, off, r, oc, co, nxt + f[i](*x, *exo), x[i], tmp)
                off += r
                co += r * (r + 2)
        self._refresh_estimates()

    @property
    def estimates(self) -> list[float]:
        """Flat estimate vector (see class docstring)."""
        return self._est.tolist()
