# SPDX-FileCopyrightText: 2026 nt_event_control maintainers
# SPDX-License-Identifier: Apache-2.0

"""
Benchmark of the ROS-free core, its functions as plain Python against compiled (not a test).

    python bench/bench_core.py [--repeats 3] [--params-file config/pmsm.yaml] [--quick]

Prints, from one run (about 3 minutes on a quiet 2-core machine), on the 12 s PMSM scenario at
20 kHz (240,001 samples):

0. the machine's speed reference: CPU seconds of ``sum(range(10**7))`` in this Python (median
   of 5), so that figures from different days and machines can be compared;
1. one whole run (simulation only), plain Python and compiled: wall time, x real time;
2. one observer + controller sample called from Python, as the ROS nodes call it, plain
   and compiled (median over blocks of 10,000 samples replayed from a recorded run) [us];
3. the whole offline CLI as a subprocess, process start to exit, with its default outputs
   (run.npz + metrics.json; the compiled kernels in the cache, the default after a first
   run), and with --csv --plots: wall time, x real time;
4. compile time, cold (an empty cache directory: the CLI's first run, numba's compilation)
   and cached, and the nodes' per-sample steps and the sweep's lane loop
   (core/compiled/lanes.py) cold / cached;
5. the sweep command (``python -m nt_event_control.sweep``, default outputs: table and
   figure) at 1, 100 and 1,000 configurations of m: whole-process wall time and
   configurations per second (--quick: 1 and 20); ``--sweep-baseline DIR`` times the same
   sweeps from another checkout too (e.g. main), alternating with this one, median of
   ``--sweep-repeats`` each (``--sweep-only``: this section alone).

Every figure carries the 1-minute load average at its start (the load matters), and wall
and CPU time (CPU time is about what an idle machine's wall time would be).  Ratios (compiled
against reference) are measured in the same run.  The last line is one JSON object with every
figure.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import platform
import resource
import statistics
import subprocess
import sys
import tempfile
import time


ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, ROOT)

from nt_event_control.core.build import observer_exo  # noqa: E402
from nt_event_control.core.build import pmsm_parameters  # noqa: E402
from nt_event_control.core.params import read_params_file  # noqa: E402
from nt_event_control.core.params import resolve  # noqa: E402
from nt_event_control.core.simulator import build_loop  # noqa: E402
from nt_event_control.core.simulator import simulate  # noqa: E402


COMPILE_PROBE = r"""
import sys, time, json
t0 = time.perf_counter()
from nt_event_control.core.params import read_params_file, resolve
from nt_event_control.core.simulator import build_loop
from nt_event_control.core.compiled import compiled_run
from nt_event_control.core.build import build_model, build_observer, build_controller, build_plant
p = resolve(read_params_file(sys.argv[1]))
t1 = time.perf_counter()
loop = build_loop(p)
run = compiled_run.prepare(loop, 240001)
load_run = run.compile_kernel()
t2 = time.perf_counter()
m = build_model(p)
build_plant(p, m); build_observer(p, m); build_controller(p, m)  # warm_up=True: node steps
t3 = time.perf_counter()
from nt_event_control import sweep
from nt_event_control.core.compiled import lanes
from nt_event_control.core.metrics import metrics_spec
wt = sweep.wire_thresholds(sweep.commander({}), 2000)
batch = lanes.make_batches([run], metrics_spec(run.meta, 240001), wt)[0]
lanes.compile_batch(batch)  # the sweep's lane loop
t4 = time.perf_counter()
print(json.dumps({'imports_s': t1 - t0, 'offline_run_s': t2 - t1, 'kernel_s': load_run,
                  'node_steps_s': t3 - t2, 'sweep_lanes_s': t4 - t3}))
"""


def load() -> str:
    return ', '.join(f'{v:.1f}' for v in os.getloadavg())


def per_sample_us(params, trace, compiled: bool, block: int = 10000) -> list[float]:
    """Observer + controller cost per sample from Python, replaying recorded measurements."""
    loop = build_loop(params, compiled=compiled, warm_up=True)
    bank, ctrl, ref = loop.observer, loop.controller, loop.reference
    b = loop.model.input_gain
    obs_exo = observer_exo(params)
    state = pmsm_parameters(params).state
    fs = params['sample_rate_hz']
    speed = (trace.signals['speed_rpm'] * (math.pi / 30.0)).tolist()
    iq = trace.signals['i_q_a'].tolist()
    u_app = trace.signals['u_q_applied_v'].tolist()
    costs = []
    x0_prev = None
    n = min(trace.t.size, 200001)
    for start in range(0, n - block, block):
        t0 = time.process_time()
        for k in range(start, start + block):
            t = k / fs
            exo = ref.exo(t)
            s, i = speed[k], iq[k]
            x = state(s, i, exo[0])
            x0 = state(s, i, 0.0)
            if x0_prev is None:
                bank.reset(x0)
            else:
                bank.step(x0_prev, b * u_app[k - 1], obs_exo)
            ctrl.step(t, x, ref.derivatives(t), bank.estimates, exo)
            x0_prev = x0
        costs.append((time.process_time() - t0) / block * 1e6)
    return costs


def time_runs(params, repeats: int, compiled) -> tuple[list[float], list[float]]:
    """Wall and CPU seconds of simulate() (the loop and the Trace; not building the loop)."""
    wall, cpu = [], []
    for _ in range(repeats):
        loop = build_loop(params, compiled=compiled)
        t0, c0 = time.perf_counter(), time.process_time()
        simulate(params, loop=loop)
        wall.append(time.perf_counter() - t0)
        cpu.append(time.process_time() - c0)
    return wall, cpu


def children_cpu() -> float:
    r = resource.getrusage(resource.RUSAGE_CHILDREN)
    return r.ru_utime + r.ru_stime


def speed_reference() -> float:
    """CPU seconds of sum(range(10**7)) (median of 5): the host's speed at the time."""
    out = []
    for _ in range(5):
        c0 = time.process_time()
        sum(range(10**7))
        out.append(time.process_time() - c0)
    return med(out)


def timed(cmd: list, env=None) -> tuple[float, float, str]:
    """Wall and CPU seconds of a subprocess, start to exit; its stderr."""
    t0, c0 = time.perf_counter(), children_cpu()
    r = subprocess.run(cmd, cwd=ROOT, env=env, check=True, capture_output=True, text=True)
    return time.perf_counter() - t0, children_cpu() - c0, r.stderr


def cli_cmd(params_file: str, out: str, extra: list) -> list:
    return [sys.executable, '-m', 'nt_event_control.offline', '--params-file', params_file,
            '--out', out, '--progress', 'off', *extra]  # fmt: skip


def time_cli(params_file: str, repeats: int, extra: list[str], env=None) -> dict:
    """Time the CLI, whole process, after one untimed run (which prepares and caches it)."""
    wall, cpu, loads = [], [], []
    with tempfile.TemporaryDirectory() as tmp:
        _, _, err = timed(cli_cmd(params_file, tmp, extra), env)
        for _ in range(repeats):
            loads.append(os.getloadavg()[0])
            w, c, err = timed(cli_cmd(params_file, tmp, extra), env)
            wall.append(w)
            cpu.append(c)
    line = next((x for x in err.splitlines() if x.startswith('simulated')), '')
    return {'wall': wall, 'cpu': cpu, 'load': loads, 'stderr': line}


def compile_times(params_file: str) -> dict:
    """Cold and cached, in a fresh cache directory: the CLI, then the nodes' steps."""
    out = {}
    with tempfile.TemporaryDirectory() as cache, tempfile.TemporaryDirectory() as tmp:
        env = dict(os.environ, NT_EVENT_CONTROL_CACHE_DIR=cache, PYTHONPATH=ROOT)
        for label in ('cli_cold', 'cli_cached'):
            load0 = os.getloadavg()[0]
            w, c, _ = timed(cli_cmd(params_file, tmp, []), env)
            out[label] = {'wall': w, 'cpu': c, 'load': load0}
        for label in ('nodes_cold', 'nodes_cached'):
            load0 = os.getloadavg()[0]
            r = subprocess.run(
                [sys.executable, '-c', COMPILE_PROBE, params_file],
                cwd=ROOT, env=env, check=True, capture_output=True, text=True,
            )  # fmt: skip
            out[label] = json.loads(r.stdout.strip().splitlines()[-1]) | {'load': load0}
    return out


def sweep_grid(n: int) -> str:
    if n == 1:
        return 'm=0.3'
    return f'm=0:{(n - 1) / n:.6g}:{1.0 / n:.6g}'


def time_sweep(params_file: str, n: int, root: str = ROOT) -> dict:
    """Time the sweep command of checkout ``root``, whole process, default outputs."""
    with tempfile.TemporaryDirectory() as tmp:
        load0 = os.getloadavg()[0]
        cmd = [sys.executable, '-m', 'nt_event_control.sweep', '--params-file', params_file,
               '--grid', sweep_grid(n), '--set', 'm_bar=1.2', '--out', tmp,
               '--progress', 'off']  # fmt: skip
        t0, c0 = time.perf_counter(), children_cpu()
        env = dict(os.environ, PYTHONPATH=root)
        r = subprocess.run(cmd, cwd=root, env=env, check=True, capture_output=True, text=True)
        wall, cpu = time.perf_counter() - t0, children_cpu() - c0
        summary = json.loads(r.stdout.strip().splitlines()[-1])
    if summary['configurations'] != n:
        raise RuntimeError(f"sweep ran {summary['configurations']} configurations, not {n}")
    return {
        'configurations': n,
        'wall_s': wall,
        'cpu_s': cpu,
        'build_s': summary['wall_s']['build'],
        'run_s': summary['wall_s']['run'],
        'configurations_per_s': n / wall,
        'load': load0,
        'in_lanes': summary.get('configurations_in_lanes'),
    }


def sweeps(params_file: str, sizes, repeats: int, baseline: str | None) -> list:
    """Median figures per size; with a baseline checkout, both, alternating run by run."""
    trees = [('new', ROOT)] + ([('baseline', os.path.abspath(baseline))] if baseline else [])
    out = []
    for size in sizes:
        runs = {label: [] for label, _ in trees}
        for _ in range(repeats):
            for label, root in trees:
                runs[label].append(time_sweep(params_file, size, root))
        for label, _ in trees:
            rs = runs[label]
            fig = dict(min(rs, key=lambda r: abs(r['wall_s'] - med([x['wall_s'] for x in rs]))))
            fig.update(tree=label, wall_runs_s=[r['wall_s'] for r in rs],
                       loads=[r['load'] for r in rs])  # fmt: skip
            fig['wall_s'] = med(fig['wall_runs_s'])
            fig['cpu_s'] = med([r['cpu_s'] for r in rs])
            fig['configurations_per_s'] = size / fig['wall_s']
            out.append(fig)
    return out


def med(xs):
    return statistics.median(xs)


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument('--params-file', default=os.path.join(ROOT, 'config', 'pmsm.yaml'))
    ap.add_argument('--repeats', type=int, default=3)
    ap.add_argument('--quick', action='store_true', help='sweep of 1 and 20 configurations')
    ap.add_argument(
        '--no-cold', action='store_true', help='skip the cold compiles (minutes on a busy machine)'
    )
    ap.add_argument('--sweep-baseline', metavar='DIR', help='also time the sweep of this checkout')
    ap.add_argument('--sweep-repeats', type=int, default=1, metavar='N')
    ap.add_argument('--sweep-only', action='store_true', help='section 5 alone')
    args = ap.parse_args()
    if args.sweep_only:
        return sweep_section(args, {'load_start': os.getloadavg()}, 0.0)
    params = resolve(read_params_file(args.params_file))
    dur = params['duration_s']
    fig = {'load_start': os.getloadavg()}
    ref = speed_reference()
    fig['speed_reference_s'] = ref
    print(f'python {platform.python_version()} on {platform.machine()}, {os.cpu_count()} cores')
    print(
        f'0. speed reference: sum(range(10**7)) takes {ref:.3f} s of CPU (typical x86 core: '
        f'0.15-0.25 s); load average at start: {load()}'
    )
    print(f"scenario: {dur:g} s at {params['sample_rate_hz']:.0f} Hz, m = {params['m']} V")

    simulate(params)  # compile (or load) first, so that no timed run pays for it
    la = os.getloadavg()[0]
    ref_runs, ref_cpu = time_runs(params, args.repeats, False)
    comp_runs, comp_cpu = time_runs(params, args.repeats, None)
    trace = simulate(params)
    n = trace.t.size
    runs = (('plain Python', ref_runs, ref_cpu), ('compiled', comp_runs, comp_cpu))
    for label, wall, cpu in runs:
        print(
            f'1. one run, {label}: median wall {med(wall):.4f} s = {dur / med(wall):.1f}x real '
            f'time, CPU {med(cpu):.4f} s = {dur / med(cpu):.1f}x ({1e9 * med(cpu) / n:.0f} '
            f"ns/sample); runs (wall) {', '.join(f'{w:.4f}' for w in wall)} [load {la:.1f}]"
        )
    print(f'   compiled : reference (CPU) = 1 : {med(ref_cpu) / med(comp_cpu):.0f}')
    fig['run_reference_s'] = {'wall': ref_runs, 'cpu': ref_cpu, 'load': la}
    fig['run_compiled_s'] = {'wall': comp_runs, 'cpu': comp_cpu, 'load': la}

    la = os.getloadavg()[0]
    ref_us = per_sample_us(params, trace, False)
    comp_us = per_sample_us(params, trace, None)
    print(
        f"2. observer + controller sample from Python (the nodes' call), CPU: reference median "
        f'{med(ref_us):.2f} us, compiled median {med(comp_us):.2f} us ({len(ref_us)} blocks of '
        f'10,000; budget at 20 kHz: 50 us) [load {la:.1f}]'
    )
    fig['sample_reference_us'] = med(ref_us)
    fig['sample_compiled_us'] = med(comp_us)

    cli = time_cli(args.params_file, args.repeats, [])
    full = time_cli(args.params_file, 1, ['--csv', '--plots'])
    print(
        f'3. offline CLI, whole process (start to exit) with run.npz + metrics.json, cached: '
        f"median wall {med(cli['wall']):.2f} s = {dur / med(cli['wall']):.1f}x real time, CPU "
        f"{med(cli['cpu']):.2f} s = {dur / med(cli['cpu']):.1f}x (wall runs "
        f"{', '.join(f'{w:.2f}' for w in cli['wall'])}) [load "
        f"{', '.join(f'{x:.1f}' for x in cli['load'])}]\n   its own report: {cli['stderr']}\n"
        f"   with --csv --plots: wall {med(full['wall']):.2f} s = {dur / med(full['wall']):.1f}x,"
        f" CPU {med(full['cpu']):.2f} s [load {full['load'][0]:.1f}]"
    )
    fig['cli_s'] = cli
    fig['cli_csv_plots_s'] = full

    ct = compile_times(args.params_file) if not args.no_cold else {}
    for label in ('cold', 'cached') if ct else ():
        c, nd = ct[f'cli_{label}'], ct[f'nodes_{label}']
        print(
            f"4. {label}: the CLI's whole process {c['wall']:.2f} s wall / {c['cpu']:.2f} s CPU "
            f"[load {c['load']:.1f}]; nodes' per-sample steps {nd['node_steps_s']:.2f} s, "
            f"the sweep's lane loop {nd['sweep_lanes_s']:.2f} s [load {nd['load']:.1f}]"
        )
    fig['compile'] = ct

    return sweep_section(args, fig, dur)


def sweep_section(args, fig: dict, dur: float) -> int:
    """Section 5 (the sweep command), the end line and the JSON line."""
    if not dur:
        dur = resolve(read_params_file(args.params_file))['duration_s']
    sizes = (1, 20) if args.quick else (1, 100, 1000)
    fig['sweep'] = sweeps(args.params_file, sizes, args.sweep_repeats, args.sweep_baseline)
    for s in fig['sweep']:
        print(
            f"5. sweep of {s['configurations']:>4} configurations ({dur:g} s each), "
            f"{s['tree']}, whole command: median wall {s['wall_s']:.2f} s = "
            f"{s['configurations_per_s']:.1f} configurations/s (inside: build {s['build_s']:.2f}"
            f" s, run {s['run_s']:.2f} s on {os.cpu_count()} processes; {s['in_lanes']} in "
            f"lanes); CPU {s['cpu_s']:.2f} s; wall runs "
            f"{', '.join(f'{w:.2f}' for w in s['wall_runs_s'])} "
            f"[load {', '.join(f'{x:.1f}' for x in s['loads'])}]"
        )
    print(f'load average at end: {load()}')
    fig['load_end'] = os.getloadavg()
    print(json.dumps(fig))
    return 0


if __name__ == '__main__':
    sys.exit(main())
