"""Checks shared by every place a parameter enters.  Each raises ParameterError."""
from __future__ import annotations

import math
from typing import Sequence

import numpy as np

from .errors import ParameterError


def check_finite(name: str, value) -> float:
    """A finite real number."""
    if isinstance(value, bool):
        raise ParameterError(name, f"must be a number, got a boolean ({value})")
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise ParameterError(name, f"must be a number, got {value!r}") from None
    if not math.isfinite(v):
        raise ParameterError(name, f"must be finite, got {v}")
    return v


def check_positive(name: str, value) -> float:
    """A finite number > 0."""
    v = check_finite(name, value)
    if not v > 0.0:
        raise ParameterError(name, f"must be > 0, got {v}")
    return v


def check_nonnegative(name: str, value) -> float:
    """A finite number >= 0."""
    v = check_finite(name, value)
    if v < 0.0:
        raise ParameterError(name, f"must be >= 0, got {v}")
    return v


def check_finite_vector(name: str, values, length: int | None = None) -> list[float]:
    """A list of finite numbers, optionally of an exact length."""
    if isinstance(values, (str, bytes)) or not hasattr(values, "__len__"):
        raise ParameterError(name, f"must be a list of numbers, got {values!r}")
    if length is not None and len(values) != length:
        raise ParameterError(name, f"needs exactly {length} entries, got {len(values)}")
    return [_elem(name, k, v) for k, v in enumerate(values)]


def _elem(name: str, k: int, v) -> float:
    try:
        return check_finite(name, v)
    except ParameterError as err:
        raise ParameterError(name, f"entry {k} {err.rule}") from None


def check_hurwitz_coefficients(name: str, coeffs: Sequence[float], what: str = "") -> None:
    """Monic polynomial s^r + c_1 s^{r-1} + ... + c_r (coeffs = [c_1..c_r]) must be Hurwitz."""
    roots = np.roots([1.0] + list(coeffs))
    if len(roots) and np.max(roots.real) >= 0.0:
        worst = roots[np.argmax(roots.real)]
        raise ParameterError(
            name, f"polynomial {what or 's^r + c_1 s^(r-1) + ... + c_r'} with coefficients "
                  f"{list(coeffs)} is not Hurwitz (root {worst:.4g} has real part >= 0)")
