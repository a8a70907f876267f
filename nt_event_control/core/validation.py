# SPDX-FileCopyrightText: 2026 nt_event_control maintainers
# SPDX-License-Identifier: Apache-2.0

"""Checks shared by every place a parameter enters.  Each raises ParameterError."""

from __future__ import annotations

import functools
import math
from typing import Sequence

import numpy as np

from .errors import ParameterError


def check_finite(name: str, value) -> float:
    """Return a finite real number."""
    if isinstance(value, bool):
        raise ParameterError(name, f'must be a number, got a boolean ({value})')
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise ParameterError(name, f'must be a number, got {value!r}') from None
    if not math.isfinite(v):
        raise ParameterError(name, f'must be finite, got {v}')
    return v


def check_positive(name: str, value) -> float:
    """Return a finite number > 0."""
    v = check_finite(name, value)
    if not v > 0.0:
        raise ParameterError(name, f'must be > 0, got {v}')
    return v


def check_nonnegative(name: str, value) -> float:
    """Return a finite number >= 0."""
    v = check_finite(name, value)
    if v < 0.0:
        raise ParameterError(name, f'must be >= 0, got {v}')
    return v


def check_finite_vector(name: str, values, length: int | None = None) -> list[float]:
    """Return a list of finite numbers, optionally of an exact length."""
    if isinstance(values, (str, bytes)) or not hasattr(values, '__len__'):
        raise ParameterError(name, f'must be a list of numbers, got {values!r}')
    if length is not None and len(values) != length:
        raise ParameterError(name, f'needs exactly {length} entries, got {len(values)}')
    return [_elem(name, k, v) for k, v in enumerate(values)]


def _elem(name: str, k: int, v) -> float:
    try:
        return check_finite(name, v)
    except ParameterError as err:
        raise ParameterError(name, f'entry {k} {err.rule}') from None


def check_hurwitz_coefficients(name: str, coeffs: Sequence[float], what: str = '') -> None:
    """
    Monic polynomial s^r + c_1 s^{r-1} + ... + c_r (coeffs = [c_1..c_r]) must be Hurwitz.

    Every coefficient must be > 0 (necessary), and every root must have a real part below
    -1e-9 x (1 + its magnitude): roots on the imaginary axis come out of ``np.roots`` at about
    -1e-16 and must not pass.
    """
    label = what or 's^r + c_1 s^(r-1) + ... + c_r'
    if any(not c > 0.0 for c in coeffs):
        raise ParameterError(
            name,
            f'polynomial {label} with coefficients {list(coeffs)} is not Hurwitz '
            f'(every coefficient must be > 0)',
        )
    worst = _unstable_root(tuple(float(c) for c in coeffs))
    if worst is not None:
        raise ParameterError(
            name,
            f'polynomial {label} with coefficients {list(coeffs)} is not Hurwitz '
            f'(root {worst:.4g} has real part >= 0, to rounding)',
        )


@functools.lru_cache(maxsize=256)
def _unstable_root(coeffs: tuple):
    """
    Return the root of s^r + c_1 s^(r-1) + ... nearest to instability, None if all pass.

    Remembered by the coefficients (a sweep checks the same gains for every configuration).
    """
    roots = np.roots([1.0] + list(coeffs))
    margin = -1e-9 * (1.0 + np.abs(roots))
    if len(roots) and np.any(roots.real >= margin):
        return complex(roots[np.argmax(roots.real - margin)])
    return None
