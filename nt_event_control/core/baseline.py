# SPDX-FileCopyrightText: 2026 nt_event_control maintainers
# SPDX-License-Identifier: Apache-2.0

"""
Baseline of the paper's comparison (Sec. 5, its ref. [17]).

Command-filtered backstepping with a relative + absolute + maximum-interval
event trigger, and no disturbance observer.

The paper's eq. (28) is too garbled to recover verbatim, so this is the
standard command-filtered backstepping design with error compensation
(Farrell, Polycarpou, Sharma & Dong, IEEE TAC 54(6), 2009) for the plant of
eq. (1) with d = 0, written for any order n:

    z_1 = x_1 - y_r,              x_{1,c} = y_r
    z_i = x_i - x_{i,c}           i = 2..n
    v_i = z_i - xi_i              (compensated errors, v_0 = 0, xi_n = 0)
    alpha_i = -k_i z_i + dx_{i,c}/dt - f_i(x_1..x_i) - v_{i-1}      i = 1..n-1
    u       = -k_n z_n + dx_{n,c}/dt - f_n(x) - v_{n-1}
    dx_{i+1,c}/dt = w_i (alpha_i - x_{i+1,c})                         (command filters)
    dxi_i/dt = -k_i xi_i + xi_{i+1} + (x_{i+1,c} - alpha_i)           (compensation)

The filters are updated exactly (first order, alpha held over a sample), the
compensation states by forward Euler.  The paper's auxiliary control dynamics
(its k_v and filter bandwidth 15) could not be recovered and are not modelled;
the paper's trigger (eq. 29) is used as printed: update when
|v - u| >= gamma |u| + sigma or t - t_k >= t_max.

A sample is :func:`.kernels.baseline_candidate` (the design above), then the actuator stage
and trigger, called as plain Python; built through :mod:`.build`, one compiled call of them
(``baseline_step`` of :mod:`.compiled.codegen`).  A non-finite candidate resets the filters and
compensation states (see :mod:`.controller`).
"""

from __future__ import annotations

import math

import numpy as np

from . import kernels as K
from .controller import _new_decision
from .controller import ActuatorStage
from .controller import Decision
from .errors import ParameterError
from .model import StrictFeedbackModel
from .trigger import EventTrigger
from .validation import check_finite_vector


class CommandFilteredBackstepping(ActuatorStage):
    """Baseline controller with the same ``step`` interface as the proposed one."""

    def __init__(
        self,
        model: StrictFeedbackModel,
        gains,
        filter_bandwidths,
        trigger: EventTrigger,
        dt: float,
        u_limit: float | None = None,
    ):
        n = model.n
        self.k = check_finite_vector('baseline_gains', gains, length=n)
        if any(k <= 0 for k in self.k):
            raise ParameterError('baseline_gains', f'must all be > 0, got {self.k}')
        self.bw = check_finite_vector(
            'baseline_filter_bandwidths', filter_bandwidths, length=n - 1
        )
        if any(w <= 0 for w in self.bw):
            raise ParameterError('baseline_filter_bandwidths', f'must all be > 0, got {self.bw}')
        if any(k * dt >= 2.0 for k in self.k):
            raise ParameterError(
                'baseline_gains', 'k_i * sample period must be < 2 (forward-Euler compensation)'
            )
        self.model, self.n, self.dt = model, n, dt
        self._f = model.f_functions()
        self._decay = [1.0 - math.exp(-w * dt) for w in self.bw]
        super().__init__(trigger, u_limit)
        self._inv_b = 1.0 / model.input_gain
        m = max(n - 1, 0)
        # the same numbers for the compiled step: see kernels.baseline_candidate
        self.coefficients = np.array(
            [float(n), float(dt), self._inv_b] + list(self.k) + list(self.bw) + self._decay
        )
        self.state = np.zeros(1 + 3 * m)
        self._fv = np.zeros(n)
        self.reset()

    def reset(self) -> None:
        self.trigger.reset()
        self.reset_state()

    def reset_state(self) -> None:
        """Forget the command filters and compensation states (the trigger keeps its hold)."""
        K.baseline_reset(self.coefficients, self.state)

    def step(self, t, x, yr_derivs, estimates=(), exo=()) -> Decision:
        """One sample; ``estimates`` are ignored (the baseline has no observer)."""
        kern = self._kernel
        if kern is not None:
            return _new_decision(
                Decision,
                kern(
                    self._mc,
                    self.coefficients,
                    self.state,
                    self._fv,
                    self.stage,
                    self.trigger.state,
                    t,
                    x if type(x) is tuple else tuple(x),
                    yr_derivs if type(yr_derivs) is tuple else tuple(yr_derivs),
                    exo if type(exo) is tuple else tuple(exo),
                ),
            )
        fv = self._fv
        with np.errstate(all='ignore'):  # IEEE results, silently (numba's error model)
            fv[:] = [fn(*x, *exo) for fn in self._f]
            yr0, yr1 = yr_derivs[0], yr_derivs[1]
            w = K.baseline_candidate(self.coefficients, self.state, fv, x, yr0, yr1)
            dec = self.actuate(t, w)
        if dec.non_finite:
            self.reset_state()
        return dec
