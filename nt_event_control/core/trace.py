# SPDX-FileCopyrightText: 2026 nt_event_control maintainers
# SPDX-License-Identifier: Apache-2.0

"""
The per-sample record of a run (:class:`Trace`), importable without sympy, scipy or numba.

:mod:`.simulator` re-exports it; readers of recorded runs (the nodes' summary) need nothing
heavier than numpy.
"""

from __future__ import annotations

from dataclasses import dataclass
from dataclasses import field

import numpy as np


@dataclass
class Trace:
    """Per-sample record of a run (arrays of length ``samples``)."""

    t: np.ndarray
    y: np.ndarray  # tracked output x_1 (model units)
    y_ref: np.ndarray  # y_r
    x: np.ndarray  # states (samples x n), controller frame
    xstar: np.ndarray  # steady-state estimates x*_1..x*_n (NaN for the baseline)
    estimates: np.ndarray  # observer estimates (samples x size)
    w: np.ndarray  # candidate (transmitted units)
    u: np.ndarray  # applied (held) actuation (transmitted units)
    fired: np.ndarray  # bool, trigger instants
    saturated: np.ndarray  # bool
    signals: dict = field(default_factory=dict)  # model-specific physical signals
    meta: dict = field(default_factory=dict)
