# SPDX-FileCopyrightText: 2026 nt_event_control maintainers
# SPDX-License-Identifier: Apache-2.0

r"""
Trade-off sweep: many configurations of the closed loop, one table, a figure, a recommendation.

    python -m nt_event_control.sweep --params-file config/pmsm.yaml \
        --grid m=0:0.8:0.05 --grid m_bar=1.2,2.0 [--grid NAME=SPEC ...] [--list FILE] \
        [--set NAME=VALUE ...] [--duration SECONDS] [--controller baseline] [--out DIR] \
        [--budget-bps BIT_S ...] [--budget-updates-per-s N ...] [--objective METRIC] \
        [--jobs N | --scheduler ADDRESS] [--progress auto|on|off] [--no-figure]

Every configuration is the params file + ``--set`` + one point of the grid (the product of the
``--grid`` options, the first varying slowest) or one entry of ``--list`` (a YAML or JSON list
of {name: value} maps; with ``--grid`` too, every entry with every grid point).  ``--grid``
takes ``NAME=START:STOP:STEP`` (STOP included), ``NAME=V1,V2,...`` or a YAML list
``NAME=[V1, V2]`` (for list-valued parameters: ``gain_K=[[2.5, 3.0], [4.0, 4.0]]``); values
have ``--set``'s YAML syntax.  Every configuration is built -- every rule checked -- before
anything runs; a bad one ends the program (exit 2) naming the configuration, the parameter
and the value.

The runs are compiled (:mod:`.core.compiled_run`) and spread over the machine's cores (a
process pool, ``--jobs``) or over a Dask cluster (``--scheduler tcp://HOST:8786``; the
optional ``distributed`` extra, with this package on every worker).  Each configuration gives
the offline metrics (:func:`.core.metrics.summarize`, exactly as a single offline run) and the
link figures of the SimpleFOC bridge: actuation messages per second and host->drive bits per
second of the target lines it writes at the trigger instants (the wire format of
``bench/bench_serial.py``: ``CommanderConfig.target``, 8N1 = 10 bits per byte; mean over the
run and peak over any 100 ms), with the file's bridge section or the firmware defaults.

Writes ``DIR/sweep.csv`` and ``DIR/sweep.json`` (one row per configuration, Pareto flags, the
recommendation) and ``DIR/tradeoff.png`` (link load against speed-error RMS and load dip, or
IAE, with the Pareto front), all at the end and atomically.  A budget (host->drive bit/s, or
updates per second; repeatable) is met by a configuration whose *peak* 100 ms rate is within
it; the recommendation is the one with the best ``--objective`` (default: speed-error RMS for
the PMSM, IAE otherwise) among those.  When none meets a budget the program says which comes
closest and exits 2 (the table is still written, complete).  The last stdout line is a JSON
summary.
"""

from __future__ import annotations

import argparse
import concurrent.futures
import csv
import gc
import itertools
import json
import math
import multiprocessing
import os
import sys
import tempfile
import threading
import time

import numpy as np
import yaml

from .core import layouts as L
from .core.compiled import compiled_run
from .core.compiled import jit
from .core.compiled import lanes
from .core.errors import ParameterError
from .core.metrics import metrics_from_accumulators
from .core.metrics import metrics_spec
from .core.params import parse_set
from .core.params import read_params_file
from .core.params import resolve
from .core.simulator import build_loop
from .core.simulator import gc_paused
from .core.validation import check_positive


BITS_PER_BYTE = 10  # UART 8N1, as bench/bench_serial.py
PEAK_WINDOW_S = 0.1  # as bench/bench_serial.py
LINKS_BPS = (115200, 921600)
CHUNK = 8  # configurations per task
BUDGET_KEYS = {
    ('bps', 'peak'): 'h2d_peak_bit_s_100ms',
    ('bps', 'mean'): 'h2d_bit_s',
    ('updates', 'peak'): 'updates_per_s_peak_100ms',
    ('updates', 'mean'): 'updates_per_s',
}


class SweepError(Exception):
    """Bad input to the sweep: the message is one line for the user (exit status 2)."""


# ---------------------------------------------------------------- grid


def _number(name: str, text: str) -> float:
    try:
        value = yaml.safe_load(text)
    except yaml.YAMLError:
        value = None
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise SweepError(f'--grid {name}: range bound {text.strip()!r} is not a finite number')
    return float(value)


def parse_grid(spec: str) -> tuple[str, list]:
    """``NAME=START:STOP:STEP``, ``NAME=V1,V2,...`` or ``NAME=[V1, V2]`` -> (name, values)."""
    if '=' not in spec:
        raise SweepError(f'--grid: expected NAME=VALUES, got {spec!r}')
    name, text = (p.strip() for p in spec.split('=', 1))
    if not name:
        raise SweepError(f'--grid: no parameter name in {spec!r}')
    if text.startswith('['):
        try:
            values = yaml.safe_load(text)
        except yaml.YAMLError as exc:
            raise SweepError(f'--grid {name}: {text!r} is not a YAML list ({exc})') from None
        if not isinstance(values, list):
            raise SweepError(f'--grid {name}: {text!r} is not a YAML list')
    elif text.count(':') == 2 and ',' not in text:
        start, stop, step = (_number(name, p) for p in text.split(':'))
        if not step > 0.0:
            raise SweepError(f'--grid {name}: step must be > 0, got {step:g}')
        count = math.floor((stop - start) / step + 1e-9) + 1 if stop >= start else 0
        if count > 1_000_000:
            raise SweepError(f'--grid {name}: {count} values is too many')
        values = [round(start + i * step, 12) for i in range(count)]
    else:
        values = [parse_set(f'{name}={item}')[1] for item in text.split(',') if item.strip()]
    if not values:
        raise SweepError(f'--grid {name}: no values in {text!r} (empty grid)')
    return name, values


def read_list(path: str) -> list[dict]:
    """Read a YAML/JSON list of {name: value} maps (one configuration each)."""
    try:
        with open(path, encoding='utf-8') as fh:
            doc = yaml.safe_load(fh)
    except OSError as exc:
        raise SweepError(f'--list {path}: cannot read: {exc.strerror}') from None
    except yaml.YAMLError as exc:
        raise SweepError(f'--list {path}: not YAML/JSON: {exc}') from None
    if not isinstance(doc, list) or not all(isinstance(d, dict) for d in doc):
        raise SweepError(f'--list {path}: must be a list of {{name: value}} maps')
    if not doc:
        raise SweepError(f'--list {path}: the list is empty')
    return [{str(k): v for k, v in d.items()} for d in doc]


def configurations(grids: list[tuple[str, list]], listed: list[dict] | None) -> list[dict]:
    """Return the product of the grids (first varying slowest), times the list entries."""
    names = [g[0] for g in grids]
    if len(set(names)) != len(names):
        dup = next(n for n in names if names.count(n) > 1)
        raise SweepError(f'--grid {dup}: given twice')
    points = [dict(zip(names, combo)) for combo in itertools.product(*(g[1] for g in grids))]
    if listed is None:
        return points
    return [{**entry, **point} for entry in listed for point in points]


def _label(config: dict) -> str:
    return ', '.join(f'{k}={v!r}' for k, v in config.items())


# ---------------------------------------------------------------- link figures


def wire_thresholds(cfg, window_samples: int) -> np.ndarray:
    """
    Thresholds of :func:`.kernels.wire_bytes` for ``cfg.target`` (the bridge's line).

    ``len(cfg.target(u))`` grows by one byte with the sign and with each integer digit; the
    doubles where it steps are found by bisection on the protocol's own formatter, so the
    compiled count is exactly the sum of ``len(cfg.target(u))`` over the trigger instants.
    """

    def length(u: float) -> int:
        return len(cfg.target(u))

    def bits(v: float) -> int:
        return int(np.float64(v).view(np.int64))

    def double(i: int) -> float:
        return float(np.int64(i).view(np.float64))

    def first_longer(lo: float, hi: float, n: int, sign: float) -> float:
        """Smallest |u| in [lo, hi] (positive doubles) with len(target(sign |u|)) >= n."""
        a, b = bits(lo), bits(hi)  # positive doubles are ordered as their bit patterns
        while a < b:
            mid = (a + b) // 2
            if length(sign * double(mid)) >= n:
                b = mid
            else:
                a = mid + 1
        return sign * double(a)

    base = length(0.0)
    pos, neg = [], []
    for sign, out in ((1.0, pos), (-1.0, neg)):
        lo = 10.0 ** -(cfg.target_decimals + 2)
        for d in range(0, 7):  # up to 10^6 V: far past any drive
            hi = 10.0**d
            if length(sign * hi) > base + len(out):
                out.append(first_longer(lo, hi, base + len(out) + 1, sign))
            lo = hi
    head = [float(base), float(window_samples), float(len(pos)), float(len(neg))]
    return np.array(head + pos + neg, dtype=float)


def link_figures(triggers: int, wacc: np.ndarray, span_s: float, window_s: float) -> dict:
    """Actuation messages and host->drive bits per second from a run's link accumulators."""
    nbytes = int(wacc[L.WA_TOTAL])
    return {
        'updates_per_s': triggers / span_s,
        'updates_per_s_peak_100ms': float(wacc[L.WA_T_PEAK]) / window_s,
        'h2d_bytes': nbytes,
        'h2d_bit_s': BITS_PER_BYTE * nbytes / span_s,
        'h2d_peak_bit_s_100ms': BITS_PER_BYTE * float(wacc[L.WA_PEAK]) / window_s,
    }


def commander(sections: dict):
    """Return the bridge's CommanderConfig from the file's bridge section, or the defaults."""
    from .simplefoc.config import bridge_parameters  # noqa: PLC0415
    from .simplefoc.config import commander_config  # noqa: PLC0415
    from .simplefoc.protocol import CommanderConfig  # noqa: PLC0415

    if 'bridge' not in sections:
        return CommanderConfig()
    try:
        return commander_config(bridge_parameters(sections))
    except TypeError as exc:
        raise SweepError(f'bridge section: {exc}') from None


# ---------------------------------------------------------------- running


_NOISE: dict = {}  # per worker process: noise_key -> the shared sensor-noise table
_NOISE_KEPT = 4


def _noise(run):
    """Return the run's sensor-noise table, drawn once per worker and noise key."""
    key = run.noise_key()
    if key is None:
        return None
    table = _NOISE.get(key)
    if table is None:
        while len(_NOISE) >= _NOISE_KEPT:
            _NOISE.pop(next(iter(_NOISE)))
        table = _NOISE[key] = run.noise_table()
    return table


def _run_chunk(payload):
    """
    Worker side: run one task; returns [(index, acc, wire acc, counts)].

    A task is a :class:`.lanes.LaneBatch` (up to LANES configurations in one compiled call)
    or a chunk of configurations that run one after the other in the compiled loop.  Both
    share what does not depend on the configuration: the sensor noise of every sample (drawing
    it was ~40 % of a run) is drawn once per worker and seed (:func:`_noise`).
    """
    kind, modules, items = payload
    for name, text in modules:
        jit.load_named(name, text)
    gc.freeze()
    out = []
    with gc_paused():
        if kind == 'lanes':
            indices, batch = items
            results = lanes.run_lanes(batch, _noise(batch.probe))
            return [(i, *r) for i, r in zip(indices, results)]
        for index, run, ms, wt in items:
            _, acc, wacc = run.run(record='none', metrics=ms, wire=wt, noise=_noise(run))
            out.append((index, acc, wacc[: L.WA_RING].copy(), run.counts()))
    return out


def _strip(run, modules: dict) -> None:
    """Keep the run's module texts once in ``modules`` (a task carries each text once)."""
    for name, text in run.modules:
        if text is not None:
            modules.setdefault(name, text)
    run.modules = [(name, None) for name, _ in run.modules]


def _payloads(items: list, use_lanes: bool = True) -> list:
    """
    Tasks for the workers: lane batches of the runs that can share a call, chunks of the rest.

    ``items``: (index, run, metric spec, link thresholds); each task carries the texts of its
    compiled modules once.
    """
    groups: dict = {}
    rest = []
    for item in items:
        key = lanes.lane_key(item[1], item[2], item[3]) if use_lanes else None
        if key is None:
            rest.append(item)
        else:
            groups.setdefault(key, []).append(item)
    out = []
    for key in list(groups):
        group = groups[key]
        cut = len(group) - len(group) % lanes.LANES
        if len(group) - cut >= lanes.MIN_BATCH:
            cut = len(group)
        rest += group[cut:]  # a batch of a few costs more than running them one at a time
        if cut:
            groups[key] = group[:cut]
        else:
            del groups[key]
    for group in groups.values():
        try:
            batches = lanes.make_batches([it[1] for it in group], group[0][2], group[0][3])
            lanes.compile_batch(batches[0])  # here, once (or loaded from the disk cache)
        except lanes.LaneUnsupported as exc:
            jit.warn_once(f'sweep: configurations one at a time ({exc})')
            rest += group
            continue
        for i, batch in enumerate(batches):
            modules = list(batch.modules)
            batch.modules = [(name, None) for name, _ in modules]  # the task carries them
            batch.probe.modules = [(name, None) for name, _ in batch.probe.modules]
            start = i * lanes.LANES
            indices = [it[0] for it in group[start:][: lanes.LANES]]
            out.append(('lanes', modules, (indices, batch)))
    for i in range(0, len(rest), CHUNK):
        chunk = rest[i:][:CHUNK]
        modules = {}
        for _, run, _, _ in chunk:
            _strip(run, modules)
        out.append(('runs', list(modules.items()), chunk))
    return out


def _compile(payloads) -> None:
    """Compile (or load) the chunks' loop kernels here, before the worker processes fork."""
    seen = set()
    for kind, modules, items in payloads:
        names = tuple(name for name, _ in modules)
        if kind == 'lanes' or names in seen:
            continue  # the lane batches' loops compiled in _payloads
        seen.add(names)
        for name, text in modules:
            jit.load_named(name, text)
        items[0][1].compile_kernel()


def _local(payloads, jobs: int, on_done, meanwhile=None):
    """Run the tasks here (one job) or on a pool of processes, calling meanwhile() once started."""
    if jobs <= 1 or len(payloads) == 1:
        for p in payloads:
            on_done(_run_chunk(p))
        return
    method = 'fork' if 'fork' in multiprocessing.get_all_start_methods() else 'spawn'
    ctx = multiprocessing.get_context(method)
    with concurrent.futures.ProcessPoolExecutor(max_workers=jobs, mp_context=ctx) as pool:
        futures = [pool.submit(_run_chunk, p) for p in payloads]  # the workers start here
        if meanwhile is not None:
            meanwhile()
        for fut in concurrent.futures.as_completed(futures):
            on_done(fut.result())


def _import_plots() -> None:
    from . import plots  # noqa: F401, PLC0415


def _prefetch_plots():
    """Import the figure's modules in a thread (half a second of CPU) while the workers run."""
    thread = threading.Thread(target=_import_plots, name='sweep-import-plots', daemon=True)
    thread.start()
    return thread


def connect(address: str, timeout_s: float = 10.0):
    """Return a Dask client for address; SweepError when Dask is missing or nobody answers."""
    try:
        from distributed import Client  # noqa: PLC0415
    except ImportError:
        raise SweepError(
            '--scheduler needs Dask: pip install "nt_event_control[distributed]" '
            '(dask and distributed)'
        ) from None
    try:
        return Client(address, timeout=f'{timeout_s}s', set_as_default=False)
    except (OSError, TimeoutError, ValueError) as exc:
        raise SweepError(
            f'--scheduler {address}: cannot reach a Dask scheduler there ({exc})'
        ) from None


def _dask(client, payloads, on_done, meanwhile=None):
    futures = client.map(_run_chunk, payloads, pure=False)
    if meanwhile is not None:
        meanwhile()
    for fut in futures:  # in order (progress may pause behind a slow chunk)
        on_done(fut.result())


# ---------------------------------------------------------------- the table


OBJECTIVE_PMSM = 'speed_error_rms_rpm'
OBJECTIVE_OTHER = 'iae'
OBJECTIVES = ('iae', 'max_abs_error', 'final_abs_error', 'control_energy')
PMSM_OBJECTIVES = (
    'speed_error_rms_rpm',
    'speed_dip_rpm',
    'load_response_dip_rpm',
    'recovery_time_s',
    'max_abs_i_q_a',
)


def pareto(cost: list[float], value: list[float]) -> list[bool]:
    """Non-dominated points of (cost, value), both to be small (NaN/None: never on the front)."""
    ok = [c is not None and v is not None and math.isfinite(c) and math.isfinite(v)
          for c, v in zip(cost, value)]  # fmt: skip
    front = [False] * len(cost)
    order = sorted((i for i in range(len(cost)) if ok[i]), key=lambda i: (cost[i], value[i]))
    best = math.inf
    for i in order:
        if value[i] < best:
            front[i] = True
            best = value[i]
    return front


def recommend(rows: list[dict], objective: str, key: str, budget: float) -> dict:
    """Return the best row (objective) whose key is within the budget, or the closest one."""
    usable = [r for r in rows if r.get(objective) is not None and math.isfinite(r[objective])]
    fits = [r for r in usable if r[key] <= budget]
    if fits:
        best = min(fits, key=lambda r: (r[objective], r[key]))
        return {'budget': budget, 'on': key, 'met': True, 'index': best['index'], 'row': best}
    pool = usable or rows
    closest = min(pool, key=lambda r: r[key])
    return {'budget': budget, 'on': key, 'met': False, 'index': closest['index'], 'row': closest}


def _write_atomically(path: str, write) -> None:
    fd, tmp = tempfile.mkstemp(dir=os.path.dirname(path), prefix='.' + os.path.basename(path))
    os.close(fd)
    try:
        write(tmp)
        os.chmod(tmp, 0o644)
        os.replace(tmp, path)
    finally:
        if os.path.exists(tmp):
            os.unlink(tmp)


def write_outputs(out_dir: str, rows: list[dict], columns: list[str], summary: dict, figure):
    """sweep.csv, sweep.json and tradeoff.png, each complete or not at all."""
    os.makedirs(out_dir, exist_ok=True)

    def csv_out(tmp):
        with open(tmp, 'w', newline='', encoding='utf-8') as fh:
            w = csv.writer(fh)
            w.writerow(columns)
            for r in rows:
                w.writerow(['' if r.get(c) is None else _cell(r.get(c)) for c in columns])

    def json_out(tmp):
        with open(tmp, 'w', encoding='utf-8') as fh:
            json.dump({**summary, 'rows': rows}, fh, indent=1)

    _write_atomically(os.path.join(out_dir, 'sweep.csv'), csv_out)
    _write_atomically(os.path.join(out_dir, 'sweep.json'), json_out)
    if figure is not None:
        _write_atomically(os.path.join(out_dir, 'tradeoff.png'), figure)


def _cell(v):
    if isinstance(v, float):
        return repr(v)
    if isinstance(v, (list, dict)):
        return json.dumps(v)
    return v


# ---------------------------------------------------------------- main


def sweep(
    sections: dict,
    base: dict,
    configs: list[dict],
    out_dir: str,
    jobs: int,
    scheduler: str | None,
    budgets: list[tuple[str, float]],
    objective: str | None,
    progress: bool,
    figure: bool,
    basis: str = 'peak',
    scheduler_timeout_s: float = 10.0,
    log=print,
    use_lanes: bool = True,
) -> tuple[int, dict]:
    """Build and check everything, run, write; returns (exit status, summary)."""
    t_start = time.perf_counter()
    cache: dict = {}
    items = []
    params_list = []
    with gc_paused():
        for index, config in enumerate(configs):
            try:
                params = resolve(sections, {**base, **config})
                check_positive('duration_s', params['duration_s'])
                loop = build_loop(params, compiled=True, cache=cache)
            except ParameterError as err:
                raise SweepError(f'configuration {index} ({_label(config)}): {err}') from None
            except jit.JitUnavailable as err:
                raise SweepError(f'the sweep needs the compiled path: {err}') from None
            n_samples = int(round(params['duration_s'] * params['sample_rate_hz'])) + 1
            run = compiled_run.prepare(loop, n_samples)
            if run is None:
                raise SweepError(f'configuration {index}: no compiled run for it')
            params_list.append(params)
            items.append([index, run, params, n_samples])
    first = params_list[0]
    model = first['model']
    if objective is None:
        objective = OBJECTIVE_PMSM if model == 'pmsm' else OBJECTIVE_OTHER
    allowed = OBJECTIVES + (PMSM_OBJECTIVES if model == 'pmsm' else ())
    if objective not in allowed:
        raise SweepError(
            f"--objective {objective!r}: not a metric of this model; one of {', '.join(allowed)}"
        )
    cfg = commander(sections)
    thresholds: dict = {}
    for item in items:
        index, run, params, n_samples = item
        ms = metrics_spec(
            run.meta,
            n_samples,
            params['metrics_transient_s'],
            params.get('metrics_recovery_band_rpm', 5.0),
        )
        window = max(1, min(n_samples, int(round(PEAK_WINDOW_S * params['sample_rate_hz']))))
        if window not in thresholds:
            thresholds[window] = wire_thresholds(cfg, window)
        item[2:] = [ms, thresholds[window]]
    client = connect(scheduler, scheduler_timeout_s) if scheduler else None  # before any run
    payloads = _payloads([tuple(i) for i in items], use_lanes)
    if client is None and jobs > 1:
        _compile(payloads)  # once here: the worker processes inherit the kernels
        for item in items:  # and the noise tables (a few seeds at most are kept)
            if len(_NOISE) < _NOISE_KEPT:
                _noise(item[1])
    t_built = time.perf_counter()
    results: dict = {}
    bar = None
    if progress:
        from tqdm import tqdm  # noqa: PLC0415

        bar = tqdm(total=len(items), unit='config', file=sys.stderr, mininterval=0.5)

    def on_done(chunk):
        for index, acc, wacc, counts in chunk:
            results[index] = (acc, wacc, counts)
        if bar is not None:
            bar.update(len(chunk))

    try:
        threads = []

        def meanwhile():
            if figure:
                threads.append(_prefetch_plots())

        if client is not None:
            try:
                _dask(client, payloads, on_done, meanwhile)
            finally:
                client.close()
        else:
            _local(payloads, jobs, on_done, meanwhile)
        for thread in threads:
            thread.join()
    finally:
        if bar is not None:
            bar.close()
    t_run = time.perf_counter()

    rows = []
    for (index, run, ms, wt), config, params in zip(items, configs, params_list):
        acc, wacc, counts = results[index]
        fs = params['sample_rate_hz']
        span = run.n_samples / fs
        m = metrics_from_accumulators(acc, ms)
        if run.pmsm:
            m['voltage_clipped_samples'] = counts['voltage_clipped_samples']
        m.pop('max_abs_error_window', None)
        window_s = max(1, min(run.n_samples, int(round(PEAK_WINDOW_S * fs)))) / fs
        row = {'index': index, **config, **link_figures(m['triggers'], wacc, span, window_s)}
        row.update(m)
        row['non_finite_candidates'] = counts['non_finite_candidates']
        row['current_limited_samples'] = counts['current_limited_samples']
        if run.pmsm:
            row['drive_tripped'] = counts['drive_tripped']
        rows.append(row)
    cost_key = 'h2d_peak_bit_s_100ms'
    for value_key in (objective, 'speed_dip_rpm' if model == 'pmsm' else 'max_abs_error'):
        flags = pareto([r[cost_key] for r in rows], [r.get(value_key) for r in rows])
        for r, f in zip(rows, flags):
            r[f'pareto_{value_key}'] = f
    recs = []
    for kind, value in budgets:
        key = BUDGET_KEYS[kind, basis]
        recs.append(recommend(rows, objective, key, value))
    swept = list(dict.fromkeys(k for c in configs for k in c))
    columns = ['index'] + swept + [k for k in rows[0] if k not in swept and k != 'index']
    for r in rows:
        for c in columns:
            r.setdefault(c, None)
    summary = {
        'configurations': len(rows),
        'swept': swept,
        'model': model,
        'objective': objective,
        'commander': {
            'motor_letter': cfg.motor_letter,
            'eol': cfg.eol,
            'target_decimals': cfg.target_decimals,
            'bits_per_byte': BITS_PER_BYTE,
        },
        'recommendations': [
            {k: v for k, v in r.items() if k != 'row'}
            | {'configuration': {s: r['row'][s] for s in swept}}
            | {objective: r['row'][objective], r['on']: r['row'][r['on']]}
            for r in recs
        ],
        'wall_s': {
            'build': t_built - t_start,
            'run': t_run - t_built,
            'configurations_per_s': len(rows) / max(t_run - t_built, 1e-9),
        },
        'workers': 'dask ' + scheduler if scheduler else f'{max(1, jobs)} local processes',
        'configurations_in_lanes': sum(len(p[2][0]) for p in payloads if p[0] == 'lanes'),
    }

    def draw(tmp):
        from .plots import plot_tradeoff  # noqa: PLC0415

        plot_tradeoff(rows, swept, objective, model, recs, tmp)

    write_outputs(out_dir, rows, columns, summary, draw if figure else None)
    status = 0
    for r in recs:
        row = r['row']
        what = (
            f"{r['budget']:,.0f} bit/s host->drive ({basis})"
            if r['on'].startswith('h2d')
            else f"{r['budget']:g} updates/s ({basis})"
        )
        conf = _label({s: row[s] for s in swept})
        if r['met']:
            log(
                f'budget {what}: best {objective} = {row[objective]:.4g} at {conf} '
                f"({row['updates_per_s']:,.0f} updates/s, {row['h2d_bit_s']:,.0f} bit/s mean, "
                f"{row['h2d_peak_bit_s_100ms']:,.0f} peak)"
            )
        else:
            status = 2
            log(
                f'error: budget {what}: no configuration meets it; the closest is {conf} '
                f"({row[r['on']]:,.0f}, {objective} = {row[objective]})",
                file=sys.stderr,
            )
    return status, summary


def _budget(text: str, name: str) -> float:
    try:
        v = float(text)
    except ValueError:
        raise SweepError(f'{name}: must be a number, got {text!r}') from None
    if not (math.isfinite(v) and v > 0):
        raise SweepError(f'{name}: must be a finite number > 0, got {text!r}')
    return v


class _Parser(argparse.ArgumentParser):
    """Argument parser whose error() prints one line and exits with status 2."""

    def error(self, message):  # one line, exit 2
        print(f'error: {message}', file=sys.stderr)
        sys.exit(2)


def main(argv: list[str] | None = None) -> int:
    ap = _Parser(prog='python -m nt_event_control.sweep', description=__doc__.split('\n\n')[0])
    ap.add_argument('--params-file', required=True, help='ROS-layout YAML (e.g. config/pmsm.yaml)')
    ap.add_argument('--grid', action='append', default=[], metavar='NAME=SPEC')
    ap.add_argument('--list', metavar='FILE', help='YAML/JSON list of {name: value} maps')
    ap.add_argument('--set', action='append', default=[], metavar='NAME=VALUE')
    ap.add_argument('--duration', type=float, default=None, metavar='SECONDS')
    ap.add_argument('--controller', choices=['nonrecursive', 'baseline'], default=None)
    ap.add_argument('--out', default='out/sweep', metavar='DIR')
    ap.add_argument('--budget-bps', action='append', default=[], metavar='BIT_S')
    ap.add_argument('--budget-updates-per-s', action='append', default=[], metavar='N')
    ap.add_argument(
        '--budget-basis',
        choices=['peak', 'mean'],
        default='peak',
        help='a budget bounds the peak 100 ms rate (default) or the mean over the run',
    )
    ap.add_argument('--objective', default=None, help='metric to minimize (default: see above)')
    ap.add_argument('--jobs', type=int, default=os.cpu_count() or 1)
    ap.add_argument('--scheduler', default=None, metavar='ADDRESS', help='Dask scheduler')
    ap.add_argument(
        '--scheduler-timeout',
        type=float,
        default=10.0,
        metavar='SECONDS',
        help='give up connecting to the scheduler after this long',
    )
    ap.add_argument('--progress', choices=['auto', 'on', 'off'], default='auto')
    ap.add_argument('--no-figure', action='store_true')
    args = ap.parse_args(argv)
    try:
        if not args.grid and not args.list:
            raise SweepError('nothing to sweep: give --grid NAME=SPEC and/or --list FILE')
        try:
            sections = read_params_file(args.params_file)
            base = dict(parse_set(a) for a in args.set)
        except ParameterError as err:
            raise SweepError(str(err)) from None
        if args.controller is not None:
            base['controller_type'] = args.controller
        if args.duration is not None:
            base['duration_s'] = args.duration
        grids = [parse_grid(g) for g in args.grid]
        listed = read_list(args.list) if args.list else None
        configs = configurations(grids, listed)
        budgets = [('bps', _budget(b, '--budget-bps')) for b in args.budget_bps]
        budgets += [
            ('updates', _budget(b, '--budget-updates-per-s')) for b in args.budget_updates_per_s
        ]
        if args.jobs < 1:
            raise SweepError(f'--jobs: must be >= 1, got {args.jobs}')
        progress = args.progress == 'on' or (args.progress == 'auto' and sys.stderr.isatty())
        status, summary = sweep(
            sections,
            base,
            configs,
            args.out,
            args.jobs,
            args.scheduler,
            budgets,
            args.objective,
            progress,
            not args.no_figure,
            args.budget_basis,
            args.scheduler_timeout,
        )
    except SweepError as err:
        print('error: ' + ' '.join(str(err).split()), file=sys.stderr)
        return 2
    w = summary['wall_s']
    print(
        f"{summary['configurations']} configurations: built in {w['build']:.1f} s, ran in "
        f"{w['run']:.1f} s ({w['configurations_per_s']:.1f} configurations/s, "
        f"{summary['workers']}); wrote {args.out}/sweep.csv, sweep.json"
        + ('' if args.no_figure else ', tradeoff.png'),
        file=sys.stderr,
    )
    print(json.dumps(summary))
    return status


if __name__ == '__main__':
    sys.exit(main())
