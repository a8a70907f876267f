# SPDX-FileCopyrightText: 2026 nt_event_control maintainers
# SPDX-License-Identifier: Apache-2.0

"""
The non-recursive control law, eqs. (10)-(11).

    eta_i = (x_i - x*_i) / L^{i-1}                                       (10)
    w     = -L^n K eta + x*_{n+1} - m_bar_u tanh( eta^T P B / (eps L^{n-1}) )   (11)

in the paper's units of u.  The transmitted signal is w_tx = w / b (b the
model's input gain) and the thresholds m, m_bar are given in transmitted units,
so m_bar_u = |b| m_bar (doc/method.md, "Units of the trigger").  m = m_bar = 0 is
the plain non-recursive controller of the paper's ref. [26] (Remark 5).
"""

from __future__ import annotations

import numpy as np

from . import kernels
from .errors import ParameterError
from .lyapunov import check_p
from .lyapunov import lyapunov_p
from .lyapunov import PCheck
from .validation import check_finite
from .validation import check_finite_vector
from .validation import check_hurwitz_coefficients
from .validation import check_nonnegative
from .validation import check_positive


class NonRecursiveLaw:
    """
    w(t) of eq. (11), returning the transmitted value w / b.

    Constructor arguments:
        L: high gain, >= 1.
        K: [k_1..k_n]; s^n + k_n s^{n-1} + ... + k_1 must be Hurwitz.
        P: n x n matrix or None (None: the Lyapunov solution of eq. 15).
        epsilon: > 0, smoothing width of the tanh compensation.
        m, m_bar: trigger threshold and compensation amplitude (transmitted units);
            m_bar > m is required when m > 0.
        input_gain: b of the model.
    """

    def __init__(self, L, K, P, epsilon, m, m_bar, input_gain):
        K = check_finite_vector('gain_K', K)
        n = len(K)
        if n < 1:
            raise ParameterError('gain_K', 'needs at least one entry')
        # s^n + k_n s^{n-1} + ... + k_1: coefficients high to low are [k_n, ..., k_1]
        check_hurwitz_coefficients('gain_K', K[::-1], what='s^n + k_n s^(n-1) + ... + k_1')
        L = check_positive('high_gain_L', L)
        if L < 1.0:
            raise ParameterError('high_gain_L', f'must be >= 1 (eq. 10), got {L}')
        epsilon = check_positive('epsilon', epsilon)
        m = check_nonnegative('m', m)
        m_bar = check_nonnegative('m_bar', m_bar)
        if m > 0.0 and not m_bar > m:
            raise ParameterError(
                'm_bar', f'must be > m when m > 0 (eq. 11-12), got m_bar={m_bar}, m={m}'
            )
        if P is None or (hasattr(P, '__len__') and len(P) == 0):
            p = lyapunov_p(K)
            self.p_source = 'lyapunov'
        else:
            try:
                flat = np.asarray(P, dtype=float).ravel().tolist()
            except (TypeError, ValueError):
                raise ParameterError(
                    'lyapunov_P', f'must be {n * n} numbers (row-major {n}x{n}), got {P!r}'
                ) from None
            flat = check_finite_vector('lyapunov_P', flat)
            if len(flat) != n * n:
                raise ParameterError(
                    'lyapunov_P', f'needs {n * n} numbers (row-major {n}x{n}), got {len(flat)}'
                )
            p = np.asarray(flat).reshape(n, n)
            self.p_source = 'user'
        b = check_finite('input_gain', input_gain)
        if b == 0.0:
            raise ParameterError('input_gain', 'must be a finite non-zero number, got 0')
        self.p_check: PCheck = check_p(p, K)
        self.n, self.L, self.K, self.P = n, L, K, p
        self.epsilon, self.m, self.m_bar = epsilon, m, m_bar
        self.b = float(input_gain)
        # Precompute on errors e_j = x_j - x*_j (j = 1..n):
        #   -L^n K eta = sum_j -k_j L^{n-j+1} e_j
        #   eta^T P B / (eps L^{n-1}) = sum_j P[j, n-1] e_j / (L^{j-1} eps L^{n-1})
        self._fb = tuple(-K[j] * L ** (n - j) for j in range(n))
        self._pb = tuple(p[j, n - 1] / (L**j * epsilon * L ** (n - 1)) for j in range(n))
        self._mbar_u = abs(self.b) * m_bar
        self._inv_b = 1.0 / self.b
        # lc of kernels.law_terms
        self.coefficients = np.array(
            [float(n), self._mbar_u, self._inv_b] + [float(v) for v in self._fb + self._pb]
        )

    def w(self, x, xstar) -> float:
        """
        Return the transmitted candidate w/b at state x with steady states xstar.

        xstar = [x*_1..x*_{n+1}] (:func:`.kernels.law_w` of :attr:`coefficients`).
        """
        return kernels.law_w(self.coefficients, x, xstar, self.n)

    def eta(self, x, xstar) -> list[float]:
        """Coordinates eta of eq. (10), for logging."""
        return [(x[j] - xstar[j]) / self.L**j for j in range(self.n)]
