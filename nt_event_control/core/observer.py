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

Two paths compute the same doubles: the reference Python (:func:`affine_update`, straight-line
code per channel) and the compiled bank step that :mod:`.codegen` generates for the model
(default when numba is available; ``compiled=False`` selects the reference).
"""

from __future__ import annotations

import functools
from typing import Sequence

import numpy as np
from scipy.linalg import expm

from . import codegen
from . import jit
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


def affine_update(ad: np.ndarray, bd: np.ndarray):
    """
    Compile ``z -> Ad z + Bd [v, x]`` into straight-line Python on floats.

    numpy's per-call overhead (~1 us per small matrix product) dominates at
    r <= 4; the unrolled function is several times faster and is what runs
    per sample in both the offline simulator and the observer node.
    """
    r = ad.shape[0]
    terms = []
    for j in range(r):
        parts = [f'{float(ad[j, k])!r} * z[{k}]' for k in range(r) if ad[j, k] != 0.0]
        parts += [f'{float(bd[j, 0])!r} * v', f'{float(bd[j, 1])!r} * x']
        terms.append(' + '.join(parts))
    src = 'def _update(z, v, x):\n    return [' + ',\n            '.join(terms) + ']\n'
    namespace: dict = {}
    exec(  # noqa: S102 - our own numeric source
        compile(src, '<observer ZOH update>', 'exec'), namespace
    )
    return namespace['_update']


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
        self._step_fn = None  # the reference update, written on first use
        self._z = [0.0] * r
        self._bank = None  # (bank, offset) once a compiled bank holds the state

    @property
    def _step(self):
        """Return the reference Python update of this channel (:func:`affine_update`)."""
        if self._step_fn is None:
            self._step_fn = affine_update(self.ad, self.bd)
        return self._step_fn

    @property
    def z(self) -> list[float]:
        """Observer state [z^_1, ..., z^_r] (eq. 4)."""
        if self._bank is None:
            return self._z
        bank, off = self._bank
        end = off + self.order
        return bank._z[off:end].tolist()

    @z.setter
    def z(self, value) -> None:
        if self._bank is None:
            self._z = list(value)
            return
        bank, off = self._bank
        end = off + self.order
        bank._z[off:end] = value
        bank._refresh_estimates()

    def reset(self, x_i: float) -> None:
        """Start at z^_1 = x_i with zero disturbance estimates."""
        self.z = [float(x_i)] + [0.0] * (self.order - 1)

    def step(self, v: float, x_i: float) -> None:
        """Advance one sample with v = x_{i+1} + f_i and x_i held over it."""
        self.z = self._step(self.z, v, x_i)

    def coefficients(self) -> list[float]:
        """Rows of [Ad | Bd], row-major: the layout of :func:`.kernels.zoh_channel_step`."""
        return [float(v) for v in np.hstack([self.ad, self.bd]).ravel()]

    @property
    def estimates(self) -> list[float]:
        """Return the [d_i, d_i^(1), ..., d_i^(n-i)] estimates, i.e. z^_{i,2..r}."""
        return self.z[1:]


class ObserverBank(jit.CompiledStep):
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

    def __init__(
        self, model, gains: dict, bandwidths: dict, dt: float, compiled=None, warm_up=True
    ):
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
        self._kernel = None
        if jit.wanted(compiled):
            jit.attempt(lambda: self._compile(warm_up), compiled, 'observer bank')

    def _compile(self, warm_up: bool) -> None:
        gen = codegen.observer_kernels(self.model)
        orders = [o.order for o in self.observers]
        self._z = np.zeros(max(1, sum(orders)))
        self._est = np.zeros(self.size)
        self._tmp = np.zeros(max(orders, default=1))
        self._oc = np.array([c for o in self.observers for c in o.coefficients()] or [0.0])
        self._mc = gen.consts
        step = gen.module.bank_step
        if warm_up:  # compile (or load from the cache) now, for the types of the nodes' calls
            x = (0.0,) * self.n
            exo = (0.0,) * len(self.model.exogenous)
            step(self._mc, self._oc, self._z.copy(), self._est.copy(), self._tmp, x, 0.0, exo)
        off = 0
        for o in self.observers:
            o._bank = (self, off)
            off += o.order
        self._kernel = step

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
        for o in self.observers:
            i = o.channel - 1
            nxt = x[i + 1] if i + 1 < n else u
            o.z = o._step(o.z, nxt + f[i](*x, *exo), x[i])

    @property
    def estimates(self) -> list[float]:
        """Flat estimate vector (see class docstring)."""
        if self._kernel is not None:
            return self._est.tolist()
        out = []
        for o in self.observers:
            out.extend(o.z[1:])
        return out
