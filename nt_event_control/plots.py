# SPDX-FileCopyrightText: 2026 nt_event_control maintainers
# SPDX-License-Identifier: Apache-2.0

"""
PNG figures of runs, in the style of the paper's Figs. 2-5 (robot arm) and 7-9 (PMSM).

Shared by the offline simulator, the ROS ``sim`` main job and ``doc/make_figures.py``.
"""

from __future__ import annotations

import os

import matplotlib


matplotlib.use('Agg')
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402


# the actuation-rate figure counts the commands of each window of this length [s]
RATE_WINDOW_S = 0.1


def _save(fig, out_dir, name):
    path = os.path.join(out_dir, name)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def _inter_event(trace):
    tt = trace.t[trace.fired]
    return tt[1:], np.diff(tt)


def actuation_rate(trace, window_s: float = RATE_WINDOW_S):
    """Return (window starts [s], commands sent in each window, samples per window) of a run."""
    dt = float(trace.meta.get('dt', trace.t[1] - trace.t[0] if len(trace.t) > 1 else 1.0))
    fired = np.asarray(trace.fired, dtype=np.int64)
    # a run shorter than one window is one (shorter) window
    per_window = max(1, min(len(fired), int(round(window_s / dt))))
    n = len(fired) // per_window * per_window  # whole windows only (a short last one is left out)
    counts = fired[:n].reshape(-1, per_window).sum(axis=1)
    starts = trace.t[0] + np.arange(len(counts)) * per_window * dt
    return starts, counts, per_window


def plot_actuation_rate(runs: dict, window_s: float = RATE_WINDOW_S):
    """
    Return the figure of the actuation rate: commands sent per ``window_s`` over time.

    Each run ({label: trace}) is one step line; the periodic rate (a command every sample) is the
    dashed line at the top, and the reference and load changes of the first run are marked.  The
    axis is logarithmic above one command per window, linear below, so a silent window shows as 0.
    """
    fig, ax = plt.subplots(figsize=(11, 4.2))
    periodic = None
    for label, tr in runs.items():
        starts, counts, per_window = actuation_rate(tr, window_s)
        total = int(np.sum(tr.fired))
        share = 100.0 * total / max(1, len(tr.fired))
        digits = 1 if share >= 1.0 else 2
        ax.step(
            np.append(starts, starts[-1] + per_window * tr.meta.get('dt', 0.0)),
            np.append(counts, counts[-1]),
            where='post',
            lw=1.1,
            label=f'{label}: {total:,} commands ({share:.{digits}f} % of periodic)',
        )
        periodic = per_window
    first = next(iter(runs.values()))
    t_end = float(first.t[-1])
    if periodic is not None:
        label = f'periodic: {periodic:,} per window'
        ax.axhline(periodic, color='k', ls='--', lw=0.9, label=label)
    ax.set_yscale('symlog', linthresh=1.0)
    ax.set_ylim(0, (periodic or 1) * 2.5)
    for key, text, color, y in (
        ('reference_changes_s', ' reference step', 'tab:green', 0.55),
        ('load_changes_s', ' load step', 'tab:red', 0.25),
    ):
        for c in first.meta.get(key, []):
            if 0.0 < c <= t_end:
                ax.axvline(c, color=color, lw=1.0, ls=':')
                ax.text(c, y, text, color=color, fontsize=8, va='center')
    ax.set_xlim(first.t[0], t_end)
    ax.set_xlabel('t [s]')
    ax.set_ylabel(f'commands per {window_s * 1000:.0f} ms')
    ax.set_title('actuation rate: u_q commands sent per window, against a command every sample')
    ax.grid(alpha=0.3, which='both')
    ax.legend(fontsize=8, loc='lower left', bbox_to_anchor=(0.0, 0.12))
    return fig


def _step_windows(tr) -> list[tuple[float, float, str]]:
    """
    Return the speed step's and the load step's windows with their titles, from the run itself.

    Each window is 50 ms before to 250 ms after the first change; the title says from what to
    what the reference or the load changed.  The changes come from the run's ``meta``
    (``reference_changes_s``, ``load_changes_s``); a recording has neither, so its reference
    change is found in ``speed_ref_rpm`` and its load step is taken at the Sec. 6 scenario's 10 s.
    """
    sp, dt, t_end = tr.signals, tr.meta.get('dt', 0.0), float(tr.t[-1])
    out = []

    def at(name, t):
        return float(sp[name][min(len(tr.t) - 1, max(0, int(np.searchsorted(tr.t, t))))])

    if 'reference_changes_s' in tr.meta:
        refs = [c for c in tr.meta['reference_changes_s'] if 0.0 < c <= t_end]
    else:  # a recording: where the held reference first changes
        ref = np.asarray(sp.get('speed_ref_rpm', []), dtype=float)
        ok = np.flatnonzero(np.isfinite(ref))
        moved = ok[1:][np.diff(ref[ok]) != 0.0] if ok.size > 1 else ok[:0]
        refs = [float(tr.t[moved[0]])] if moved.size else []
    if refs:
        c = refs[0]
        before, after = at('speed_ref_rpm', c - dt), at('speed_ref_rpm', c)
        out.append((c - 0.05, c + 0.25, f'reference step {before:.0f} -> {after:.0f} rpm'))
    if 'load_changes_s' in tr.meta and 'load_torque_nm' in sp:
        loads = [c for c in tr.meta['load_changes_s'] if 0.0 < c <= t_end]
        if loads:
            c = loads[0]
            before, after = at('load_torque_nm', c - dt), at('load_torque_nm', c)
            out.append((c - 0.05, c + 0.25, f'load step {before:.3g} -> {after:.3g} N m'))
    elif t_end >= 10.25:  # the load is not recorded: the Sec. 6 scenario's step at 10 s
        out.append((9.95, 10.25, 'around t = 10 s (the scenario load step)'))
    return out or [(float(tr.t[0]), t_end, 'speed')]


def plot_pmsm_runs(runs: dict, out_dir: str, prefix: str = 'pmsm') -> list[str]:
    """Figs. 7-9 analogues for one or more PMSM runs ({label: trace})."""
    os.makedirs(out_dir, exist_ok=True)
    paths = []
    first = next(iter(runs.values()))
    windows = _step_windows(first)
    fig, axes = plt.subplots(1, len(windows), figsize=(5.5 * len(windows), 3.8), squeeze=False)
    axes = axes[0]
    for (label, tr), ls in zip(runs.items(), ['-', '--', '-.', ':', '-']):
        sp = tr.signals
        for ax, (a, b, _) in zip(axes, windows):
            w = (tr.t >= a) & (tr.t <= b)
            ax.plot(tr.t[w], sp['speed_rpm'][w], ls, lw=1.0, label=label)
    for ax, (a, b, title) in zip(axes, windows):
        w = (first.t >= a) & (first.t <= b)
        ax.plot(first.t[w], first.signals['speed_ref_rpm'][w], 'k:', lw=0.8, label='reference')
        ax.set_xlabel('t [s]')
        ax.set_ylabel('speed [rpm]')
        ax.set_title(title)
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize=8)
    paths.append(_save(fig, out_dir, f'{prefix}_speed.png'))

    fig, axes = plt.subplots(1, len(windows), figsize=(5.5 * len(windows), 3.8), squeeze=False)
    axes = axes[0]
    for (label, tr), ls in zip(runs.items(), ['-', '--', '-.', ':', '-']):
        for ax, (a, b, _) in zip(axes, windows):
            w = (tr.t >= a) & (tr.t <= b)
            ax.plot(tr.t[w], tr.signals['i_q_a'][w], ls, lw=1.0, label=label)
    for ax, (_, _, title) in zip(axes, windows):
        ax.set_xlabel('t [s]')
        ax.set_ylabel('i_q [A]')
        ax.set_title(title)
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize=8)
    paths.append(_save(fig, out_dir, f'{prefix}_iq.png'))

    paths.append(_save(plot_actuation_rate(runs), out_dir, f'{prefix}_triggers.png'))

    a, b, _ = windows[-1]  # the held u_q around the load step (the last window)
    fig, ax = plt.subplots(figsize=(11, 3.4))
    for label, tr in runs.items():
        w = (tr.t >= a) & (tr.t <= a + 0.15)
        ax.step(tr.t[w], tr.u[w], where='post', lw=0.9, label=f'{label} (held u_q)')
    ax.set_xlabel('t [s]')
    ax.set_ylabel('u_q [V]')
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    paths.append(_save(fig, out_dir, f'{prefix}_uq.png'))
    return paths


def plot_strict_feedback_runs(runs: dict, out_dir: str, prefix: str = 'robot_arm') -> list[str]:
    """Figs. 2-5 analogues ({label: trace}): output, states, control input, inter-event times."""
    os.makedirs(out_dir, exist_ok=True)
    paths = []
    first = next(iter(runs.values()))
    fig, ax = plt.subplots(figsize=(8, 3.6))
    ax.plot(first.t, first.y_ref, 'k:', lw=1.0, label='y_r')
    for label, tr in runs.items():
        ax.plot(tr.t, tr.y, lw=1.0, label=f'y ({label})')
    ax.set_xlabel('t [s]')
    ax.set_ylabel('output x1')
    ax.legend(fontsize=8)
    ax.grid(alpha=0.3)
    paths.append(_save(fig, out_dir, f'{prefix}_output.png'))

    n = first.x.shape[1]
    if n > 1:
        fig, axes = plt.subplots(1, n - 1, figsize=(5 * (n - 1), 3.4), squeeze=False)
        for j in range(1, n):
            ax = axes[0, j - 1]
            ax.plot(first.t, first.x[:, j], lw=1.0, label=f'x{j + 1}')
            if np.isfinite(first.xstar[:, j]).any():
                ax.plot(first.t, first.xstar[:, j], '--', lw=1.0, label=f'x*{j + 1}')
            ax.set_xlabel('t [s]')
            ax.legend(fontsize=8)
            ax.grid(alpha=0.3)
        paths.append(_save(fig, out_dir, f'{prefix}_states.png'))

    fig, ax = plt.subplots(figsize=(8, 3.6))
    for label, tr in runs.items():
        ax.step(tr.t, tr.u, where='post', lw=0.9, label=label)
    ax.set_xlabel('t [s]')
    ax.set_ylabel('u (held)')
    ax.legend(fontsize=8)
    ax.grid(alpha=0.3)
    paths.append(_save(fig, out_dir, f'{prefix}_input.png'))

    fig, ax = plt.subplots(figsize=(8, 3.6))
    for label, tr in runs.items():
        tt, gaps = _inter_event(tr)
        ax.plot(tt, gaps, '.', ms=3, label=f'{label}: {int(tr.fired.sum())} triggers')
    ax.set_xlabel('t [s]')
    ax.set_ylabel('inter-event time [s]')
    ax.set_yscale('log')
    ax.legend(fontsize=8)
    ax.grid(alpha=0.3)
    paths.append(_save(fig, out_dir, f'{prefix}_intervals.png'))
    return paths


def plot_runs(model: str, runs: dict, out_dir: str, prefix: str | None = None) -> list[str]:
    """Dispatch on the model."""
    if model == 'pmsm':
        return plot_pmsm_runs(runs, out_dir, prefix or 'pmsm')
    return plot_strict_feedback_runs(runs, out_dir, prefix or model)


def plot_tradeoff(
    rows: list, swept: list, objective: str, model: str, recommendations: list, path: str
):
    """
    Plot the sweep's trade-off: link load against tracking, the Pareto front marked.

    x: host->drive bits per second of the SimpleFOC target lines, peak over 100 ms; left:
    ``objective`` (speed-error RMS for the PMSM), right: the load dip (PMSM) or the largest
    error.  Points are grouped (colour) by the swept parameters after the first, labelled by
    the first; budgets are vertical lines, recommendations circled.
    """
    first, rest = (swept[0] if swept else None), swept[1:]
    second = 'speed_dip_rpm' if model == 'pmsm' else 'max_abs_error'
    groups: dict = {}
    for r in rows:
        groups.setdefault(tuple(r[k] for k in rest), []).append(r)
    fig, axes = plt.subplots(1, 2, figsize=(12, 4.6))
    x_key = 'h2d_peak_bit_s_100ms'
    for ax, y_key in zip(axes, (objective, second)):
        for (gkey, grp), color in zip(
            groups.items(), plt.rcParams['axes.prop_cycle'].by_key()['color'] * 9
        ):
            pts = [(r[x_key], r[y_key], r) for r in grp if r.get(y_key) is not None]
            if not pts:
                continue
            label = ', '.join(f'{k} = {v}' for k, v in zip(rest, gkey)) or 'configurations'
            ax.plot([p[0] for p in pts], [p[1] for p in pts], 'o', ms=4, color=color, label=label)
            if first is not None:
                step = max(1, len(pts) // 6)
                for x, y, r in pts[::step]:
                    ax.annotate(f'{r[first]:g}' if isinstance(r[first], float) else str(r[first]),
                                (x, y), fontsize=7, xytext=(3, 3), textcoords='offset points',
                                color=color)  # fmt: skip
        front = sorted(
            (r[x_key], r[y_key])
            for r in rows
            if r.get(f'pareto_{y_key}') and r.get(y_key) is not None
        )
        if front:
            ax.step([p[0] for p in front], [p[1] for p in front], where='post', color='k',
                    lw=1.0, alpha=0.7)  # fmt: skip
            ax.plot([p[0] for p in front], [p[1] for p in front], 's', ms=7, mfc='none',
                    mec='k', label='Pareto front')  # fmt: skip
        for rec in recommendations:
            if rec['on'].startswith('h2d'):
                ax.axvline(rec['budget'], ls='--', lw=0.8, color='gray')
                ax.annotate(f"{rec['budget']:,.0f} bit/s", (rec['budget'], ax.get_ylim()[1]),
                            fontsize=7, rotation=90, va='top', ha='right',
                            color='gray')  # fmt: skip
            r = rec['row']
            if rec['met'] and r.get(y_key) is not None:
                ax.plot(r[x_key], r[y_key], 'o', ms=12, mfc='none', mec='red', mew=1.5)
        ax.set_xscale('log')
        ax.set_xlabel('host -> drive [bit/s], peak over 100 ms (SimpleFOC target lines, 8N1)')
        ax.set_ylabel(_AXIS.get(y_key, y_key))
        ax.grid(alpha=0.3, which='both')
    axes[0].legend(fontsize=8, loc='upper right')
    title = f'{len(rows)} configurations' + (f'; labels: {first}' if first else '')
    fig.suptitle(title + '; red circles: recommendation for each budget', fontsize=9)
    fig.tight_layout()
    fig.savefig(path, dpi=110, format='png')
    plt.close(fig)
    return path


_AXIS = {
    'speed_error_rms_rpm': 'speed error RMS [rpm]',
    'speed_dip_rpm': 'speed dip after the load step [rpm]',
    'load_response_dip_rpm': 'load-response dip [rpm]',
    'iae': 'IAE',
    'max_abs_error': 'max |error| after the transient',
}
