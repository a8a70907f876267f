# SPDX-FileCopyrightText: 2026 nt_event_control maintainers
# SPDX-License-Identifier: Apache-2.0

"""
Choose the trigger threshold m for a motor and a serial link: the sweep, a spec, a budget.

:func:`choose_m` runs :func:`.sweep.sweep` over the design's m grid on the given parameter
sections (the identified model), then keeps the configurations that meet the link budget (host
-> drive bit/s, peak over 100 ms, as the sweep counts the bridge's target lines) and the spec
(speed-error RMS, load dip, no trip, nothing non-finite; rise time and overshoot of the speed
step from a single run, :func:`.core.design.closed_loop_figures`), and recommends the largest
such m: the fewest updates that still meet the spec.
"""

from __future__ import annotations

from dataclasses import dataclass
from dataclasses import field
import math
import os
import tempfile


@dataclass
class Spec:
    """What the closed loop must meet (None: not checked)."""

    rms_rpm: float | None = None
    dip_rpm: float | None = None
    rise_time_s: float | None = None
    overshoot_pct: float | None = None

    def failures(self, row: dict) -> list[str]:
        out = []
        for key, limit, metric in (
            ('rms_rpm', self.rms_rpm, 'speed_error_rms_rpm'),
            ('dip_rpm', self.dip_rpm, 'load_response_dip_rpm'),
            ('rise_time_s', self.rise_time_s, 'rise_time_s'),
            ('overshoot_pct', self.overshoot_pct, 'overshoot_pct'),
        ):
            if limit is None or metric not in row:
                continue
            v = row[metric]
            if v is None or not math.isfinite(v) or v > limit:
                out.append(f'{metric} = {v if v is None else round(v, 4)} > {limit:g}')
        if row.get('drive_tripped'):
            out.append('the drive tripped')
        if row.get('non_finite_candidates'):
            out.append('non-finite commands')
        if row.get('diverged'):
            out.append('diverged')
        return out


def default_spec(periodic: dict, rated_speed_rpm: float) -> Spec:
    """
    Return the spec when the user gives none, from the periodic (m = 0) run of the design.

    Speed-error RMS within 0.5 % of the rated speed and load dip within 2.5 % of it, or within
    1.5 x and 1.25 x the periodic loop's where that is more (the periodic loop always meets its
    own spec); rise time within 3 x the periodic loop's, overshoot at most 20 %.
    """
    rise = periodic.get('rise_time_s')
    return Spec(
        rms_rpm=max(0.005 * rated_speed_rpm, 1.5 * periodic['speed_error_rms_rpm']),
        dip_rpm=max(0.025 * rated_speed_rpm, 1.25 * periodic['load_response_dip_rpm']),
        rise_time_s=None if rise is None else 3.0 * rise,
        overshoot_pct=20.0,
    )


@dataclass
class Choice:
    """The recommendation and the table it came from."""

    m: float | None
    rows: list
    budget_bps: float
    spec: Spec
    chosen: dict | None = None
    why_not: dict = field(default_factory=dict)  # m -> reasons it was not chosen


def choose_m(
    sections: dict,
    grid: list[float],
    budget_bps: float,
    spec: Spec,
    single_run,
    out_dir: str | None = None,
    log=print,
) -> Choice:
    """
    Sweep m over ``grid`` on ``sections``, pick the largest m within budget and spec.

    ``single_run(m)`` returns the closed-loop figures of one run (rise time, overshoot), asked
    for the candidates only, largest first.
    """
    from .sweep import sweep  # noqa: PLC0415

    configs = [{'m': float(m)} for m in grid]
    tmp = out_dir or tempfile.mkdtemp(prefix='nt_m_sweep_')
    os.makedirs(tmp, exist_ok=True)
    status, summary = sweep(
        sections,
        {},
        configs,
        tmp,
        1,
        None,
        [('bps', budget_bps)],
        None,
        False,
        False,
        log=lambda *a, **k: None,
    )
    import json  # noqa: PLC0415

    with open(os.path.join(tmp, 'sweep.json'), encoding='utf-8') as fh:
        rows = json.load(fh)['rows']
    choice = Choice(None, rows, budget_bps, spec)
    for row in sorted(rows, key=lambda r: -r['m']):
        reasons = []
        if row['h2d_peak_bit_s_100ms'] > budget_bps:
            reasons.append(
                f"link {row['h2d_peak_bit_s_100ms']:,.0f} bit/s peak > budget {budget_bps:,.0f}"
            )
        reasons += spec.failures(row)
        if not reasons:
            figures = single_run(row['m'])
            row.update({k: figures.get(k) for k in ('rise_time_s', 'overshoot_pct')})
            reasons += spec.failures(row)
        if reasons:
            choice.why_not[row['m']] = reasons
            continue
        choice.m, choice.chosen = row['m'], row
        break
    log(
        f'm: {choice.m} V chosen of {len(rows)} swept'
        if choice.m is not None
        else 'm: no threshold of the grid meets the spec and the budget'
    )
    return choice
