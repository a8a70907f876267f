# SPDX-FileCopyrightText: 2026 nt_event_control maintainers
# SPDX-License-Identifier: Apache-2.0

"""
Steady-state estimates, eqs. (8)-(9), derived symbolically at start-up.

    s_1 = y_r
    s_i = d/dt s_{i-1} - f_{i-1}(s_1..s_{i-1}) - d_{i-1}          i = 2..n+1   (8)

d/dt is the total time derivative with y_r^{(k)} and d_j^{(k)} treated as
signals (d/dt y_r^{(k)} = y_r^{(k+1)}, d/dt d_j^{(k)} = d_j^{(k+1)}) and the
exogenous parameters (e.g. the PMSM speed reference) piecewise constant.
x*_i = s_i with each d_j^{(k)} replaced by its observer estimate z^_{j,k+2}
(eq. 9); x*_{n+1} is the feedforward of the control law (11).

The derivation runs once in sympy and is compiled (``lambdify``) to a plain
Python function of floats.
"""

from __future__ import annotations

from typing import Callable

import sympy as sp

from .model import state_symbols
from .model import StrictFeedbackModel


def reference_symbols(n: int) -> list[sp.Symbol]:
    """yr_0..yr_n: y_r and its derivatives up to order n."""
    return [sp.Symbol(f'yr_{k}', real=True) for k in range(n + 1)]


def disturbance_symbols(model: StrictFeedbackModel) -> dict[int, list[sp.Symbol]]:
    """For each disturbed channel i: [d_i, d_i', ..., d_i^{(n-i)}] as symbols d<i>_<k>."""
    n = model.n
    return {
        i: [sp.Symbol(f'd{i}_{k}', real=True) for k in range(n - i + 1)]
        for i in model.disturbed_channels
    }


def derive_steady_state(model: StrictFeedbackModel) -> list[sp.Expr]:
    """Symbolic s_1..s_{n+1} of eq. (8), in yr_k, d<i>_<k> and the exogenous symbols."""
    n = model.n
    yr = reference_symbols(n)
    dist = disturbance_symbols(model)
    xs = state_symbols(n)
    # each signal symbol -> its derivative symbol (None beyond the highest needed order)
    deriv = {yr[k]: yr[k + 1] for k in range(n)}
    for i, ds in dist.items():
        for k in range(len(ds) - 1):
            deriv[ds[k]] = ds[k + 1]

    def total_derivative(expr: sp.Expr) -> sp.Expr:
        out = sp.Integer(0)
        for s in expr.free_symbols:
            if s in deriv:
                out += sp.diff(expr, s) * deriv[s]
            elif s in yr or any(s in ds for ds in dist.values()):
                raise RuntimeError(
                    f'eq. (8) needs a derivative of {s} beyond the order the paper assumes'
                )
        return out

    sig = [yr[0]]
    for i in range(2, n + 2):
        prev = sig[-1]
        f_prev = model.f[i - 2].subs({xs[j]: sig[j] for j in range(i - 1)}, simultaneous=True)
        d_prev = dist[i - 1][0] if (i - 1) in dist else sp.Integer(0)
        sig.append(sp.expand(total_derivative(prev) - f_prev - d_prev))
    return sig


class SteadyState:
    """
    Compiled x*_1..x*_{n+1} = s_i(z^, y_r-bar) of eq. (9).

    Call ``values(yr_derivs, estimates, exo)`` with yr_derivs = [y_r, y_r', ..., y_r^{(n)}],
    estimates in :class:`~.observer.ObserverBank` layout, exo the exogenous values.
    """

    def __init__(self, model: StrictFeedbackModel):
        self.model = model
        self.expressions = derive_steady_state(model)
        dist = disturbance_symbols(model)
        self.estimate_symbols = [s for i in sorted(dist) for s in dist[i]]
        args = reference_symbols(model.n) + self.estimate_symbols + model.exogenous_symbols
        self._fn: Callable = sp.lambdify(args, self.expressions, modules='math', cse=True)

    def values(self, yr_derivs, estimates, exo=()) -> list[float]:
        """[x*_1, ..., x*_{n+1}] as floats."""
        return self._fn(*yr_derivs, *estimates, *exo)

    def estimate_labels(self) -> list[str]:
        """
        Return the estimates this takes, in the paper's notation.

        The notation is z_<i>_<j> = z^_{i,j} (j = k + 2 for d_i^(k)): the layout of
        :meth:`ObserverBank.labels` and of the ``disturbance_estimates`` topic.
        """
        out = []
        for s in self.estimate_symbols:
            i, k = s.name[1:].split('_')
            out.append(f'z_{i}_{int(k) + 2}')
        return out

    def pretty(self) -> list[str]:
        """Return the derived expressions with d<i>_<k> standing for z^_{i,k+2}."""
        return [f'x*_{i + 1} = {sp.sstr(e)}' for i, e in enumerate(self.expressions)]
