# SPDX-FileCopyrightText: 2026 nt_event_control maintainers
# SPDX-License-Identifier: Apache-2.0

"""
Single-link robot arm of the paper's Sec. 5 (eq. 27) and a generic plant integrator.

    x1' = x2
    x2' = x3 - 10 sin(x1) - x2 + d_1(t)
    x3' = u - 0.2 x2 - x3 + d_2(t)

The paper's d_1 and d_2 act on channels 2 and 3; channel 1 is undisturbed.
"""

from __future__ import annotations

import sympy as sp

from .errors import ParameterError
from .model import StrictFeedbackModel
from .validation import check_positive


_T = sp.Symbol('t', real=True)


def robot_arm_model() -> StrictFeedbackModel:
    """Eq. (27) in the form of eq. (1), b = 1."""
    x1, x2, x3 = sp.symbols('x1 x2 x3', real=True)
    return StrictFeedbackModel(
        name='robot_arm',
        f=[sp.Integer(0), -10 * sp.sin(x1) - x2, -sp.Rational(1, 5) * x2 - x3],
        disturbed=[False, True, True],
        input_gain=1.0,
        output_name='link angle x1',
        output_unit='rad',
        actuation_name='u',
        actuation_unit='',
    )


class StrictFeedbackPlant:
    """
    Integrates eq. (1) with u held over a sample (classic RK4, ``substeps`` per sample).

    ``disturbances`` are expressions in t, one per channel ("0" where absent).
    """

    def __init__(self, model: StrictFeedbackModel, dt: float, x0, disturbances, substeps: int = 4):
        self.model = model
        self.dt = check_positive('sample period', dt)
        if int(substeps) != substeps or substeps < 1:
            raise ParameterError('plant_substeps', f'must be an integer >= 1, got {substeps}')
        self.substeps = int(substeps)
        if len(x0) != model.n:
            raise ParameterError('initial_state', f'needs {model.n} entries, got {len(x0)}')
        if len(disturbances) != model.n:
            raise ParameterError(
                'disturbance_expressions', f'needs {model.n} entries, got {len(disturbances)}'
            )
        exprs = []
        for i, d in enumerate(disturbances):
            try:
                e = sp.sympify(d, locals={'t': _T})
            except (sp.SympifyError, SyntaxError, TypeError) as exc:
                raise ParameterError(
                    'disturbance_expressions', f'entry {i}: cannot parse {d!r}: {exc}'
                ) from None
            if e.free_symbols - {_T}:
                raise ParameterError('disturbance_expressions', f'entry {i} may depend on t only')
            if e != 0 and not model.disturbed[i]:
                raise ParameterError(
                    'disturbance_expressions',
                    f'entry {i} is non-zero but channel {i + 1} is declared undisturbed',
                )
            exprs.append(e)
        self._d = sp.lambdify([_T], exprs, modules='math')
        self._f = model.f_functions()
        self.x0 = [float(v) for v in x0]
        self.reset()

    def reset(self) -> None:
        self.x = list(self.x0)
        self.t = 0.0

    def disturbances(self, t: float) -> list[float]:
        return self._d(t)

    def _rhs(self, t, x, u):
        n = self.model.n
        d = self._d(t)
        out = []
        for i, fn in enumerate(self._f):
            nxt = x[i + 1] if i + 1 < n else u
            out.append(nxt + fn(*x) + d[i])
        return out

    def step(self, u: float) -> None:
        """Advance one sample with u (paper units) held."""
        h = self.dt / self.substeps
        x, t = self.x, self.t
        for _ in range(self.substeps):
            k1 = self._rhs(t, x, u)
            k2 = self._rhs(t + h / 2, [a + h / 2 * b for a, b in zip(x, k1)], u)
            k3 = self._rhs(t + h / 2, [a + h / 2 * b for a, b in zip(x, k2)], u)
            k4 = self._rhs(t + h, [a + h * b for a, b in zip(x, k3)], u)
            x = [a + h / 6 * (p + 2 * q + 2 * r + s) for a, p, q, r, s in zip(x, k1, k2, k3, k4)]
            t += h
        self.x, self.t = x, t
