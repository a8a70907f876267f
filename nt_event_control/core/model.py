# SPDX-FileCopyrightText: 2026 nt_event_control maintainers
# SPDX-License-Identifier: Apache-2.0

"""
The plant class of the paper: strict-feedback form, eq. (1).

    dx_i/dt = x_{i+1} + f_i(x_1..x_i) + d_i(t)      i = 1..n-1
    dx_n/dt = u + f_n(x) + d_n(t),                  y = x_1

``f_i`` are known (given as sympy expressions in ``x1..xn`` and in optional
piecewise-constant *exogenous parameters* such as the PMSM's speed reference);
``d_i`` are unknown.  ``disturbed[i]`` says whether channel i+1 carries a
disturbance and therefore gets an observer (eq. 4).

``input_gain`` (b) maps the transmitted actuation signal to the paper's u:
``u = b * u_tx``.  For the PMSM u_tx is the q-axis voltage in volts and
b = -n_p psi_f / (J L_s); for the robot arm b = 1.  Thresholds of the trigger
are expressed in the units of u_tx (see doc/method.md, "Units of the trigger").
"""

from __future__ import annotations

from dataclasses import dataclass
from dataclasses import field
import math
from typing import Callable
from typing import Sequence

import sympy as sp

from .errors import ParameterError


def state_symbols(n: int) -> list[sp.Symbol]:
    """Return the symbols ``x1..xn`` used in f_i expressions."""
    return list(sp.symbols(' '.join(f'x{i}' for i in range(1, n + 1)), real=True, seq=True))


@dataclass
class StrictFeedbackModel:
    """
    A plant of the form of eq. (1), with its f_i known symbolically.

    Fields:
        name: human-readable model name.
        f: list of n sympy expressions; f[i] may depend on x1..x_{i+1} and on
            ``exogenous`` symbols only (strict-feedback structure is checked).
        disturbed: n booleans, True where d_i may be non-zero.
        input_gain: b in u = b * u_tx (dimensionless for the robot arm,
            (rad/s^3)/V for the PMSM).
        exogenous: names of piecewise-constant signals f may depend on.
        u_limit: |u_tx| limit in transmitted units (volts for the PMSM), or None.
        output_name / output_unit: what y = x1 is, for reports.
        actuation_name / actuation_unit: what u_tx is, for reports.
        back_emf: for a motor, the actuation at which the actuator's current is zero (the
            back-EMF, transmitted units) as an expression in x1..xn and ``exogenous``;
            None: the model has no current to limit.
        resistance: with ``back_emf``: u_tx = resistance * i + back_emf in steady state
            (transmitted units per ampere).  The PMSM: n_p psi_f omega and R_s.
    """

    name: str
    f: list
    disturbed: list
    input_gain: float = 1.0
    exogenous: list = field(default_factory=list)
    u_limit: float | None = None
    output_name: str = 'y'
    output_unit: str = ''
    actuation_name: str = 'u'
    actuation_unit: str = ''
    back_emf: object = None
    resistance: float | None = None

    def __post_init__(self):
        n = len(self.f)
        if n < 1:
            raise ParameterError('f_expressions', 'need at least one channel (n >= 1)')
        if len(self.disturbed) != n:
            raise ParameterError(
                'disturbed_channels',
                f'needs {n} entries (one per channel), got {len(self.disturbed)}',
            )
        if not math.isfinite(self.input_gain) or self.input_gain == 0.0:
            raise ParameterError('input_gain', 'must be a finite non-zero number')
        if self.u_limit is not None and not self.u_limit > 0.0:
            raise ParameterError('u_limit', f'must be > 0, got {self.u_limit}')
        self.f = [sp.sympify(fi) for fi in self.f]
        self.exogenous_symbols = [sp.Symbol(p, real=True) for p in self.exogenous]
        xs = state_symbols(n)
        allowed_exo = set(self.exogenous_symbols)
        for i, fi in enumerate(self.f):
            # sympify may create symbols without the real assumption; map by name
            by_name = {s.name: s for s in xs + self.exogenous_symbols}
            fi = fi.subs({s: by_name[s.name] for s in fi.free_symbols if s.name in by_name})
            self.f[i] = fi
            extra = {s for s in fi.free_symbols if s not in set(xs[: i + 1]) | allowed_exo}
            if extra:
                raise ParameterError(
                    'f_expressions',
                    f'f_{i + 1} may depend only on x1..x{i + 1} and {sorted(self.exogenous)}; '
                    f'found {sorted(str(s) for s in extra)}',
                )
        self._f_num = [
            sp.lambdify(xs + self.exogenous_symbols, fi, modules='math') for fi in self.f
        ]
        self._back_emf_num = None
        if self.back_emf is not None:
            by_name = {s.name: s for s in xs + self.exogenous_symbols}
            e = sp.sympify(self.back_emf)
            e = e.subs({s: by_name[s.name] for s in e.free_symbols if s.name in by_name})
            extra = {s for s in e.free_symbols if s not in set(by_name.values())}
            if extra:
                raise ValueError(f'back_emf may depend only on x1..x{n} and the exogenous')
            if not (self.resistance is not None and self.resistance > 0.0):
                raise ValueError(f'back_emf needs a resistance > 0, got {self.resistance}')
            self.back_emf = e
            self._back_emf_num = sp.lambdify(xs + self.exogenous_symbols, e, modules='math')

    @property
    def n(self) -> int:
        """System order."""
        return len(self.f)

    @property
    def disturbed_channels(self) -> list[int]:
        """1-based indices of the channels that carry a disturbance."""
        return [i + 1 for i, d in enumerate(self.disturbed) if d]

    def f_values(self, x: Sequence[float], exo: Sequence[float] = ()) -> list[float]:
        """Numeric f_1..f_n at state x and exogenous values exo."""
        args = list(x) + list(exo)
        return [float(fn(*args)) for fn in self._f_num]

    def back_emf_function(self) -> Callable[..., float] | None:
        """Return the compiled back_emf(x1..xn, *exo), or None (no current to limit)."""
        return self._back_emf_num

    def f_functions(self) -> list[Callable[..., float]]:
        """Compiled f_i(x1..xn, *exo) (every f_i takes the full argument list)."""
        return list(self._f_num)

    def drift(self, x: Sequence[float], u: float, exo: Sequence[float] = ()) -> list[float]:
        """dx/dt of eq. (1) without disturbances, for u in the paper's units."""
        fv = self.f_values(x, exo)
        n = self.n
        return [(x[i + 1] if i + 1 < n else u) + fv[i] for i in range(n)]
