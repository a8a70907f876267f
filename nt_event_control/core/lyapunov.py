# SPDX-FileCopyrightText: 2026 nt_event_control maintainers
# SPDX-License-Identifier: Apache-2.0

"""
The matrix P of eq. (15): P = P^T > 0 with A^T P + P A <= -I.

A is the companion matrix of K (shift matrix with last row -K), B = [0..0, 1]^T.
"""

from __future__ import annotations

from dataclasses import dataclass
import functools

import numpy as np
from scipy.linalg import solve_continuous_lyapunov

from .errors import ParameterError


def companion_matrix(k: list[float]) -> np.ndarray:
    """Return A of eq. (14): ones on the superdiagonal, last row -[k_1..k_n]."""
    n = len(k)
    a = np.zeros((n, n))
    for i in range(n - 1):
        a[i, i + 1] = 1.0
    a[n - 1, :] = -np.asarray(k, dtype=float)
    return a


def lyapunov_p(k: list[float]) -> np.ndarray:
    """Return the P with A^T P + P A = -I exactly (eq. 15 with equality)."""
    return _lyapunov_p(tuple(float(v) for v in k)).copy()


@functools.lru_cache(maxsize=64)
def _lyapunov_p(k: tuple) -> np.ndarray:
    """:func:`lyapunov_p`, remembered by K (a sweep asks for the same K again and again)."""
    a = companion_matrix(list(k))
    p = solve_continuous_lyapunov(a.T, -np.eye(len(k)))
    return 0.5 * (p + p.T)


@dataclass
class PCheck:
    """Result of checking a P against eq. (15)."""

    symmetric: bool
    positive_definite: bool
    min_eigenvalue: float
    eq15_holds: bool
    eq15_max_eigenvalue: float  # of A^T P + P A + I; <= 0 means eq. (15) holds

    def report(self) -> str:
        """One line for logs."""
        if self.eq15_holds:
            return (
                f'P is symmetric positive definite (min eig {self.min_eigenvalue:.4g}) '
                f'and satisfies eq. (15): max eig(A^T P + P A + I) = '
                f'{self.eq15_max_eigenvalue:.4g} <= 0'
            )
        return (
            f'P is symmetric positive definite (min eig {self.min_eigenvalue:.4g}) '
            f'but does NOT satisfy eq. (15) for this K: '
            f'max eig(A^T P + P A + I) = {self.eq15_max_eigenvalue:.4g} > 0; '
            f'the Lyapunov bound of Theorem 1 does not apply'
        )


def check_p(p: np.ndarray, k: list[float], name: str = 'lyapunov_P') -> PCheck:
    """Validate a user P: raises for non-symmetric or not positive definite, reports eq. (15)."""
    n = len(k)
    if p.shape != (n, n):
        raise ParameterError(
            name, f'must be {n}x{n} ({n * n} numbers, row-major) for a K of length {n}'
        )
    if not np.all(np.isfinite(p)):
        raise ParameterError(name, 'must be finite')
    scale = max(1.0, float(np.max(np.abs(p))))
    if np.max(np.abs(p - p.T)) > 1e-9 * scale:
        raise ParameterError(name, f'must be symmetric (P = P^T); got {p.tolist()}')
    eig = np.linalg.eigvalsh(p)
    if eig[0] <= 0.0:
        raise ParameterError(
            name, f'must be positive definite; smallest eigenvalue is {eig[0]:.4g}'
        )
    return PCheck(True, True, float(eig[0]), *_eq15(p.tobytes(), n, tuple(float(v) for v in k)))


@functools.lru_cache(maxsize=64)
def _eq15(p_bytes: bytes, n: int, k: tuple) -> tuple:
    """(eq. 15 holds, max eig(A^T P + P A + I)) for P (its bytes, n x n) and K; remembered."""
    p = np.frombuffer(p_bytes, dtype=float).reshape(n, n)
    a = companion_matrix(list(k))
    m = a.T @ p + p @ a + np.eye(n)
    top = float(np.max(np.linalg.eigvalsh(0.5 * (m + m.T))))
    # rounding in A^T P + P A grows with |A| |P|: compare with a tolerance relative to that
    tol = 1e-9 * max(1.0, float(np.linalg.norm(a, 2) * np.linalg.norm(p, 2)))
    return top <= tol, top
