# SPDX-FileCopyrightText: 2026 nt_event_control maintainers
# SPDX-License-Identifier: Apache-2.0

r"""
Offline closed-loop simulation (no ROS).

    python -m nt_event_control.offline --params-file config/pmsm.yaml \
        [--set NAME=VALUE ...] [--duration SECONDS] [--out DIR] [--controller baseline] \
        [--csv] [--plots] [--no-record]

Writes the per-sample record ``DIR/run.npz`` (one array per column, numpy's .npz) and
``DIR/metrics.json``; ``--csv`` adds ``DIR/run.csv`` and ``--plots`` the PNG figures.  Shows
progress on stderr, reports the timing there (kernel load/compile separately), and prints
one JSON object of metrics as the last stdout line.  Every parameter is checked before
anything runs or is written; a bad one ends the program with exit status 2 and one line
naming it.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time

import numpy as np

from .core.errors import ParameterError
from .core.params import parse_set
from .core.params import read_params_file
from .core.params import resolve
from .core.trace import Trace
from .core.validation import check_positive


# sympy, scipy and numba are imported only when a run is built (not for --help or a bad file)


def trace_columns(trace: Trace) -> tuple[list[str], np.ndarray]:
    """Header and data matrix of a run, one row per sample (booleans as 0/1)."""
    header, cols = _columns(trace)
    return header, np.column_stack([np.asarray(c[1], dtype=float) for c in cols])


def write_csv(trace: Trace, path: str) -> None:
    """Write the run as CSV (``%.10g``)."""
    header, data = trace_columns(trace)
    np.savetxt(path, data, delimiter=',', header=','.join(header), comments='', fmt='%.10g')


def write_npz(trace: Trace, path: str) -> None:
    """
    Write the run as ``.npz``: one array per column (full precision), as in the CSV header.

    ``fired`` and ``saturated`` are booleans; ``np.load(path)['speed_rpm']`` reads a column.
    """
    _, cols = _columns(trace)
    np.savez(path, **dict(cols))


def _columns(trace: Trace) -> tuple[list[str], list]:
    n = trace.x.shape[1]
    cols = [('t_s', trace.t), ('y', trace.y), ('y_ref', trace.y_ref)]
    cols += [(f'x{j + 1}', trace.x[:, j]) for j in range(n)]
    cols += [(f'xstar{j + 1}', trace.xstar[:, j]) for j in range(trace.xstar.shape[1])]
    labels = trace.meta['estimate_labels']
    cols += [
        (lab, trace.estimates[:, j]) for j, lab in enumerate(labels[: trace.estimates.shape[1]])
    ]
    unit = trace.meta.get('actuation_unit') or ''
    suffix = f'_{unit.lower()}' if unit else ''
    cols += [
        (f'w{suffix}', trace.w),
        (f'u{suffix}', trace.u),
        ('fired', trace.fired),
        ('saturated', trace.saturated),
    ]
    cols += [(k, v) for k, v in trace.signals.items()]
    return [c[0] for c in cols], cols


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
        '--out', default='out', metavar='DIR', help='directory for run.npz, metrics.json, ...'
    )
    ap.add_argument(
        '--controller',
        choices=['nonrecursive', 'baseline'],
        default=None,
        help='override controller_type',
    )
    ap.add_argument('--csv', action='store_true', help='also write run.csv (one row per sample)')
    ap.add_argument('--plots', action='store_true', help='also write the PNG figures')
    ap.add_argument(
        '--no-record', action='store_true', help='write no per-sample record (run.npz)'
    )
    # before the record became .npz, CSV and plots were written unless these were given
    ap.add_argument('--no-plots', action='store_true', help=argparse.SUPPRESS)
    ap.add_argument('--no-csv', action='store_true', help=argparse.SUPPRESS)
    ap.add_argument('--progress', choices=['auto', 'on', 'off'], default='auto')
    args = ap.parse_args(argv)
    try:
        params = resolve_cli(args.params_file, args.set, args.controller, args.duration)
    except ParameterError as err:
        print(f'error: {err}', file=sys.stderr)
        return 2
    n_samples = int(round(params['duration_s'] * params['sample_rate_hz'])) + 1
    record = 'none' if args.no_record and not (args.csv or args.plots) else 'full'
    enabled = args.progress == 'on' or (args.progress == 'auto' and sys.stderr.isatty())
    bar = _Progress(n_samples, enabled)
    try:
        out = _run(params, n_samples, record, bar if enabled else None)
    except ParameterError as err:
        print(f'error: {err}', file=sys.stderr)
        return 2
    finally:
        bar.close()
    trace, metrics, timing = out
    metrics['controller_type'] = params['controller_type']
    metrics['model'] = params['model']
    metrics['current_limited_samples'] = timing['counts'].get('current_limited_samples', 0)
    if 'drive_tripped' in timing['counts']:
        metrics['drive_tripped'] = timing['counts']['drive_tripped']
    os.makedirs(args.out, exist_ok=True)
    t0 = time.perf_counter()
    if not args.no_record:
        write_npz(trace, os.path.join(args.out, 'run.npz'))
    with open(os.path.join(args.out, 'metrics.json'), 'w', encoding='utf-8') as fh:
        json.dump(metrics, fh, indent=1)
    if args.csv and not args.no_csv:
        write_csv(trace, os.path.join(args.out, 'run.csv'))
    t_write = time.perf_counter() - t0
    run_s = timing['run_s']
    print(
        f"simulated {params['duration_s']:g} s ({n_samples:,} samples, {timing['path']}) in "
        f"{run_s:.3f} s = {params['duration_s'] / max(run_s, 1e-9):.0f}x real time; "
        f"{timing['setup']} {timing['setup_s']:.2f} s; outputs {t_write:.2f} s",
        file=sys.stderr,
    )
    if args.plots and not args.no_plots:
        from .plots import plot_runs  # noqa: PLC0415 - matplotlib: only when asked

        label = (
            params['controller_type']
            if params['controller_type'] == 'baseline'
            else f"m = {params['m']:g}"
        )
        plot_runs(params['model'], {label: trace}, args.out)
    print(json.dumps(metrics))
    return 0


def _run(params: dict, n_samples: int, record: str, progress):
    """
    Build the run and run it: (Trace or None, metrics, timing).

    Building checks every rule (ParameterError naming the first bad one); the run is one
    compiled call, with the metrics accumulated in the loop (:func:`.core.kernels.metrics_update`,
    as the sweep does); without numba the same functions run as plain Python through the
    objects and :func:`.core.metrics.summarize` computes the metrics.
    """
    from .core.compiled import compiled_run  # noqa: PLC0415
    from .core.simulator import build_loop  # noqa: PLC0415

    t0 = time.perf_counter()
    loop = build_loop(params)  # validates everything before anything runs
    law = getattr(loop.controller, 'law', None)
    if law is not None:
        print(f'P ({law.p_source}): {law.p_check.report()}', file=sys.stderr)
    run = compiled_run.prepare(loop, n_samples)
    setup = 'build and kernel load'
    if run is not None:
        try:
            return _run_prepared(params, n_samples, record, progress, run, t0, setup)
        except compiled_run.CompileFailed:  # numba could not compile the loop: the objects
            pass
    from .core.metrics import summarize  # noqa: PLC0415
    from .core.simulator import simulate  # noqa: PLC0415

    t1 = time.perf_counter()
    trace = simulate(params, progress=progress, loop=loop)
    run_s = time.perf_counter() - t1
    metrics = summarize(
        trace, params['metrics_transient_s'], params.get('metrics_recovery_band_rpm', 5.0)
    )
    load_s = trace.meta.get('kernel_load_s', 0.0)
    counts = trace.meta
    path = 'compiled' if trace.meta.get('compiled') else 'plain Python'
    return trace, metrics, _timing(path, setup, t1 - t0 + load_s, run_s - load_s, counts)


def _run_prepared(params, n_samples, record, progress, run, t0, setup):
    """Run a prepared (compiled) run, the metrics accumulated in the loop."""
    from .core.metrics import metrics_from_accumulators  # noqa: PLC0415
    from .core.metrics import metrics_spec  # noqa: PLC0415

    ms = metrics_spec(
        run.meta,
        n_samples,
        params['metrics_transient_s'],
        params.get('metrics_recovery_band_rpm', 5.0),
    )
    t1 = time.perf_counter()
    trace, acc, _ = run.run(progress, record, metrics=ms)
    t2 = time.perf_counter()
    counts = run.counts()
    load_s = trace.meta['kernel_load_s'] if trace is not None else 0.0
    metrics = metrics_from_accumulators(acc, ms)
    if run.pmsm:
        metrics['voltage_clipped_samples'] = counts['voltage_clipped_samples']
    return trace, metrics, _timing('compiled', setup, t1 - t0 + load_s, t2 - t1 - load_s, counts)


def _timing(path: str, setup: str, setup_s: float, run_s: float, counts: dict) -> dict:
    return {
        'path': path,
        'setup': setup,
        'setup_s': setup_s,
        'run_s': run_s,
        'counts': counts,
    }


if __name__ == '__main__':
    sys.exit(main())
