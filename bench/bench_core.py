# SPDX-FileCopyrightText: 2026 nt_event_control maintainers
# SPDX-License-Identifier: Apache-2.0

"""
Benchmark of the ROS-free core, reference Python path against the compiled path (not a test).

    python bench/bench_core.py [--repeats 3] [--params-file config/pmsm.yaml] [--quick]

Prints, from one run, on the 12 s PMSM scenario at 20 kHz (240,001 samples):

1. one observer + controller sample called from Python, as the ROS nodes call it, reference
   and compiled (median over blocks of 10,000 samples replayed from a recorded run) [us];
2. one whole run, reference and compiled: wall time, x real time (median of --repeats);
3. the whole offline CLI with its outputs (run.npz + metrics.json; and with --csv --plots),
   as a subprocess: wall time, x real time (median of --repeats);
4. first-call compile time of the kernels, cold (an empty cache directory) and cached, for
   the offline run and for the nodes' per-sample steps (subprocesses);
5. the sweep: configurations per second at 1, 100 and 1,000 configurations (--quick: 1, 20).

The machine's load average is printed before and after: this machine is shared, so every
figure is given as wall time and as CPU time of the processes doing the work (CPU time is
what an idle machine's wall time would be; on a loaded one wall time is the larger).  The last
line is one JSON object with every figure.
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

from nt_event_control import sweep  # noqa: E402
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
from nt_event_control.core import compiled_run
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
print(json.dumps({'imports_s': t1 - t0, 'offline_run_s': t2 - t1, 'kernel_s': load_run,
                  'node_steps_s': t3 - t2}))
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


def time_cli(params_file: str, repeats: int, extra: list[str]) -> tuple[list, list]:
    wall, cpu = [], []
    with tempfile.TemporaryDirectory() as tmp:
        for _ in range(repeats):
            t0, c0 = time.perf_counter(), children_cpu()
            subprocess.run(
                [sys.executable, '-m', 'nt_event_control.offline', '--params-file', params_file,
                 '--out', tmp, *extra],
                cwd=ROOT, check=True, capture_output=True,
            )  # fmt: skip
            wall.append(time.perf_counter() - t0)
            cpu.append(children_cpu() - c0)
    return wall, cpu


def compile_times(params_file: str) -> dict:
    out = {}
    with tempfile.TemporaryDirectory() as cache:
        env = dict(os.environ, NT_EVENT_CONTROL_CACHE_DIR=cache, PYTHONPATH=ROOT)
        for label in ('cold', 'cached'):
            r = subprocess.run(
                [sys.executable, '-c', COMPILE_PROBE, params_file],
                cwd=ROOT, env=env, check=True, capture_output=True, text=True,
            )  # fmt: skip
            out[label] = json.loads(r.stdout.strip().splitlines()[-1])
    return out


def time_sweep(params_file: str, n: int) -> dict:
    sections = read_params_file(params_file)
    step = 1.0 / max(n, 1)
    grid = [('m', [round(i * step * 1.0, 9) for i in range(n)])]
    configs = sweep.configurations(grid, None)
    with tempfile.TemporaryDirectory() as tmp:
        t0, c0, k0 = time.perf_counter(), time.process_time(), children_cpu()
        _, summary = sweep.sweep(
            sections, {'m_bar': 1.2}, configs, tmp, os.cpu_count() or 1, None, [], None,
            False, True, log=lambda *a, **k: None,
        )  # fmt: skip
        wall = time.perf_counter() - t0
        cpu_parent, cpu_workers = time.process_time() - c0, children_cpu() - k0
    return {
        'configurations': n,
        'wall_s': wall,
        'cpu_parent_s': cpu_parent,
        'cpu_workers_s': cpu_workers,
        'build_s': summary['wall_s']['build'],
        'run_s': summary['wall_s']['run'],
        'configurations_per_s': n / wall,
    }


def med(xs):
    return statistics.median(xs)


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument('--params-file', default=os.path.join(ROOT, 'config', 'pmsm.yaml'))
    ap.add_argument('--repeats', type=int, default=3)
    ap.add_argument('--quick', action='store_true', help='sweep of 1 and 20 configurations')
    args = ap.parse_args()
    params = resolve(read_params_file(args.params_file))
    dur = params['duration_s']
    print(f'python {platform.python_version()} on {platform.machine()}, {os.cpu_count()} cores')
    print(f'load average at start: {load()}')
    print(f"scenario: {dur:g} s at {params['sample_rate_hz']:.0f} Hz, m = {params['m']} V")
    fig = {'load_start': os.getloadavg()}

    simulate(params)  # compile (or load) first, so that no timed run pays for it
    ref_runs, ref_cpu = time_runs(params, args.repeats, False)
    comp_runs, comp_cpu = time_runs(params, args.repeats, None)
    trace = simulate(params)
    n = trace.t.size
    runs = (('reference Python', ref_runs, ref_cpu), ('compiled', comp_runs, comp_cpu))
    for label, wall, cpu in runs:
        print(
            f'1. one run, {label}: median wall {med(wall):.4f} s = {dur / med(wall):.1f}x real '
            f'time, CPU {med(cpu):.4f} s = {dur / med(cpu):.1f}x ({1e9 * med(cpu) / n:.0f} '
            f"ns/sample); runs (wall) {', '.join(f'{w:.4f}' for w in wall)}"
        )
    fig['run_reference_s'] = {'wall': ref_runs, 'cpu': ref_cpu}
    fig['run_compiled_s'] = {'wall': comp_runs, 'cpu': comp_cpu}

    ref_us = per_sample_us(params, trace, False)
    comp_us = per_sample_us(params, trace, None)
    print(
        f"2. observer + controller sample from Python (the nodes' call), CPU: reference median "
        f'{med(ref_us):.2f} us, compiled median {med(comp_us):.2f} us ({len(ref_us)} blocks of '
        f'10,000; budget at 20 kHz: 50 us)'
    )
    fig['sample_reference_us'] = med(ref_us)
    fig['sample_compiled_us'] = med(comp_us)

    cli, cli_cpu = time_cli(args.params_file, args.repeats, [])
    csv_w, csv_cpu = time_cli(args.params_file, args.repeats, ['--csv', '--plots'])
    print(
        f'3. offline CLI, whole process with run.npz + metrics.json: median wall {med(cli):.2f} s '
        f'= {dur / med(cli):.1f}x real time, CPU {med(cli_cpu):.2f} s = '
        f"{dur / med(cli_cpu):.1f}x (wall runs {', '.join(f'{w:.2f}' for w in cli)}); with --csv "
        f'--plots: wall {med(csv_w):.2f} s = {dur / med(csv_w):.1f}x, CPU {med(csv_cpu):.2f} s'
    )
    fig['cli_s'] = {'wall': cli, 'cpu': cli_cpu}
    fig['cli_csv_plots_s'] = {'wall': csv_w, 'cpu': csv_cpu}

    ct = compile_times(args.params_file)
    for label in ('cold', 'cached'):
        c = ct[label]
        print(
            f"4. kernels {label}: offline run build + kernel {c['offline_run_s']:.2f} s "
            f"(of which the loop kernel {c['kernel_s']:.2f} s), nodes' per-sample steps "
            f"{c['node_steps_s']:.2f} s (imports {c['imports_s']:.2f} s)"
        )
    fig['compile'] = ct

    sizes = (1, 20) if args.quick else (1, 100, 1000)
    fig['sweep'] = []
    for size in sizes:
        s = time_sweep(args.params_file, size)
        fig['sweep'].append(s)
        print(
            f"5. sweep of {size:>4} configurations ({dur:g} s each): wall {s['wall_s']:.2f} s = "
            f"{s['configurations_per_s']:.1f} configurations/s (build {s['build_s']:.2f} s, "
            f"run {s['run_s']:.2f} s, {os.cpu_count()} processes); CPU: parent "
            f"{s['cpu_parent_s']:.2f} s, workers {s['cpu_workers_s']:.2f} s"
        )
    print(f'load average at end: {load()}')
    fig['load_end'] = os.getloadavg()
    print(json.dumps(fig))
    return 0


if __name__ == '__main__':
    sys.exit(main())
