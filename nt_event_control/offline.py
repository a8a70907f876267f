# SPDX-FileCopyrightText: 2026 nt_event_control maintainers
# SPDX-License-Identifier: Apache-2.0

r"""
Offline closed-loop simulation (no ROS).

    python -m nt_event_control.offline --params-file config/pmsm.yaml \
        [--set NAME=VALUE ...] [--duration SECONDS] [--out DIR] [--controller baseline]

Writes ``DIR/run.csv`` (one row per sample) and PNG plots into DIR, shows
progress on stderr, and prints one JSON object of metrics as the last stdout
line.  Every parameter is checked before anything runs or is written; a bad one
ends the program with exit status 2 and one line naming it.
"""

from __future__ import annotations

import argparse
import json
import os
import sys

import numpy as np

from .core.errors import ParameterError
from .core.metrics import summarize
from .core.params import parse_set
from .core.params import read_params_file
from .core.params import resolve
from .core.simulator import build_loop
from .core.simulator import simulate
from .core.simulator import Trace
from .core.validation import check_positive


def trace_columns(trace: Trace) -> tuple[list[str], np.ndarray]:
    """Header and data matrix of a run, one row per sample."""
    n = trace.x.shape[1]
    cols = [('t_s', trace.t), ('y', trace.y), ('y_ref', trace.y_ref)]
    cols += [(f'x{j + 1}', trace.x[:, j]) for j in range(n)]
    cols += [(f'xstar{j + 1}', trace.xstar[:, j]) for j in range(n)]
    cols += [(lab, trace.estimates[:, j]) for j, lab in enumerate(trace.meta['estimate_labels'])]
    unit = trace.meta.get('actuation_unit') or ''
    suffix = f'_{unit.lower()}' if unit else ''
    cols += [
        (f'w{suffix}', trace.w),
        (f'u{suffix}', trace.u),
        ('fired', trace.fired.astype(float)),
        ('saturated', trace.saturated.astype(float)),
    ]
    cols += [(k, v) for k, v in trace.signals.items()]
    return [c[0] for c in cols], np.column_stack([c[1] for c in cols])


def write_csv(trace: Trace, path: str) -> None:
    """Write the run as CSV (``%.10g``)."""
    header, data = trace_columns(trace)
    np.savetxt(path, data, delimiter=',', header=','.join(header), comments='', fmt='%.10g')


class _Progress:
    """tqdm bar on stderr when it is a terminal or when asked; silent otherwise."""

    def __init__(self, total: int, enabled: bool):
        self.bar = None
        if enabled:
            from tqdm import tqdm

            self.bar = tqdm(
                total=total, unit='sample', unit_scale=True, file=sys.stderr, mininterval=0.5
            )
        self.last = 0

    def __call__(self, done: int, total: int) -> None:
        if self.bar is not None:
            self.bar.update(done - self.last)
            self.last = done

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()


def resolve_cli(
    params_file: str, sets: list[str], controller: str | None, duration: float | None
) -> dict:
    """Parameters from file + ``--set`` + shortcut options, fully checked."""
    overrides = dict(parse_set(a) for a in sets)
    if controller is not None:
        overrides['controller_type'] = controller
    if duration is not None:
        overrides['duration_s'] = duration
    params = resolve(read_params_file(params_file), overrides)
    check_positive('duration_s', params['duration_s'])
    return params


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(
        prog='python -m nt_event_control.offline', description=__doc__.split('\n\n')[0]
    )
    ap.add_argument('--params-file', required=True, help='ROS-layout YAML (e.g. config/pmsm.yaml)')
    ap.add_argument(
        '--set',
        action='append',
        default=[],
        metavar='NAME=VALUE',
        help='override a parameter (YAML value syntax); repeatable',
    )
    ap.add_argument(
        '--duration', type=float, default=None, metavar='SECONDS', help='override duration_s'
    )
    ap.add_argument(
        '--out', default='out', metavar='DIR', help='directory for run.csv and PNG plots'
    )
    ap.add_argument(
        '--controller',
        choices=['nonrecursive', 'baseline'],
        default=None,
        help='override controller_type',
    )
    ap.add_argument('--no-plots', action='store_true', help='skip the PNG plots')
    ap.add_argument('--no-csv', action='store_true', help='skip run.csv')
    ap.add_argument('--progress', choices=['auto', 'on', 'off'], default='auto')
    args = ap.parse_args(argv)
    try:
        params = resolve_cli(args.params_file, args.set, args.controller, args.duration)
        loop = build_loop(params)  # validates everything before anything runs
    except ParameterError as err:
        print(f'error: {err}', file=sys.stderr)
        return 2
    law = getattr(loop.controller, 'law', None)
    if law is not None:
        print(f'P ({law.p_source}): {law.p_check.report()}', file=sys.stderr)
    n_samples = int(round(params['duration_s'] * params['sample_rate_hz'])) + 1
    enabled = args.progress == 'on' or (args.progress == 'auto' and sys.stderr.isatty())
    bar = _Progress(n_samples, enabled)
    try:
        trace = simulate(params, progress=bar, loop=loop)
    finally:
        bar.close()
    metrics = summarize(
        trace, params['metrics_transient_s'], params.get('metrics_recovery_band_rpm', 5.0)
    )
    metrics['controller_type'] = params['controller_type']
    metrics['model'] = params['model']
    os.makedirs(args.out, exist_ok=True)
    if not args.no_csv:
        write_csv(trace, os.path.join(args.out, 'run.csv'))
    if not args.no_plots:
        from .plots import plot_runs

        label = (
            params['controller_type']
            if params['controller_type'] == 'baseline'
            else f'm = {params["m"]:g}'
        )
        plot_runs(params['model'], {label: trace}, args.out)
    print(json.dumps(metrics))
    return 0


if __name__ == '__main__':
    sys.exit(main())
