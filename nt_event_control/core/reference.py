# SPDX-FileCopyrightText: 2026 nt_event_control maintainers
# SPDX-License-Identifier: Apache-2.0

"""
Reference signals.

y_r(t) with its derivatives (Assumption 2), and piecewise-constant schedules.
"""

from __future__ import annotations

import bisect
import math

import sympy as sp

from .errors import ParameterError
from .validation import check_finite_vector


_T = sp.Symbol('t', real=True)
_TIME_TOL = 1e-12


class ExpressionReference:
    """
    y_r(t) given as a sympy-parsable expression in ``t``; derivatives are symbolic.

    ``derivatives(t)`` returns [y_r, y_r', ..., y_r^{(order)}].
    """

    def __init__(self, expression: str, order: int, name: str = 'reference_expression'):
        try:
            expr = sp.sympify(expression, locals={'t': _T})
        except (sp.SympifyError, SyntaxError, TypeError) as exc:
            raise ParameterError(
                name, f'cannot parse {expression!r} as an expression in t: {exc}'
            ) from None
        extra = {s for s in expr.free_symbols if s != _T}
        if extra:
            raise ParameterError(name, f'may depend on t only, found {sorted(map(str, extra))}')
        self.expression = expr
        exprs = [expr]
        for _ in range(order):
            exprs.append(sp.diff(exprs[-1], _T))
        self._fn = sp.lambdify([_T], exprs, modules='math')
        self.constant = all(e.free_symbols == set() for e in exprs)
        if self.constant:
            self._const = [float(e) for e in exprs]

    def derivatives(self, t: float) -> list[float]:
        """[y_r(t), y_r'(t), ..., y_r^{(order)}(t)]."""
        if self.constant:
            return self._const
        return self._fn(t)


class Schedule:
    """Piecewise-constant signal: value[i] on [times[i], times[i+1]).  times[0] must be 0."""

    def __init__(self, times, values, times_name: str, values_name: str):
        times = check_finite_vector(times_name, times)
        values = check_finite_vector(values_name, values)
        if len(times) == 0:
            raise ParameterError(times_name, 'needs at least one entry (the value at t = 0)')
        if times[0] != 0.0:
            raise ParameterError(times_name, f'must start at 0.0 s, got {times[0]}')
        if any(b <= a for a, b in zip(times, times[1:])):
            raise ParameterError(times_name, f'must be strictly increasing, got {times}')
        if len(times) != len(values):
            raise ParameterError(
                values_name,
                f'needs as many entries as {times_name} ({len(times)}), got {len(values)}',
            )
        self.times = times
        self.values = values

    def __call__(self, t: float) -> float:
        return self.values[bisect.bisect_right(self.times, t + _TIME_TOL) - 1]

    def change_times(self) -> list[float]:
        """Return the times (after 0) where the value changes."""
        return [t for t, a, b in zip(self.times[1:], self.values, self.values[1:]) if a != b]


def rpm_to_rad_s(rpm: float) -> float:
    """Mechanical speed conversion."""
    return rpm * (2.0 * math.pi / 60.0)


def rad_s_to_rpm(w: float) -> float:
    """Mechanical speed conversion."""
    return w * (60.0 / (2.0 * math.pi))
