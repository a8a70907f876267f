# SPDX-FileCopyrightText: 2026 nt_event_control maintainers
# SPDX-License-Identifier: Apache-2.0

"""
Before/after benchmark of the core: two source trees, alternating, in the same run (not a test).

    python bench/bench_trees.py TREE [TREE ...] [--rounds 3] [--params-file config/pmsm.yaml]

For each round, for each tree in turn (so that the load of a shared machine hits every tree
alike), in processes of that tree (``PYTHONPATH=TREE``), on the 12 s PMSM scenario at 20 kHz:

1. one compiled whole run, ``simulate()`` (the kernels loaded from the cache first; median of
   3 runs within the process) [s wall];
2. the sweep command over 1,000 configurations of m (``python -m nt_event_control.sweep``,
   default outputs), whole process [s wall];
3. the offline CLI, whole process, start to exit, with the compiled kernels in the cache:
   ``cold`` a parameter set not run before (a new noise seed), ``warm`` the same set again
   (what a repeat of an identical run costs) [s wall];
4. with ``--ros``: ``bench/bench_ros.py`` of that tree (the one-process lockstep ROS loop,
   1 simulated second, one run): its real-time factor.  Run the whole script inside a private
   network namespace (``unshare -n``) so that no other DDS participant meets it.

Besides wall time, every subprocess's CPU time (user + system, children included) is kept:
on a loaded machine it varies less than wall time.

Every tree gets its own kernel cache directory (``--cache-root``, warmed before the first
round).  The
medians over the rounds are printed per tree with the 1-minute load average of each round; the
last line is one JSON object with every figure.
"""

from __future__ import annotations

import argparse
import json
import os
import re
import resource
import statistics
import subprocess
import sys
import tempfile
import time


ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))

RUN_PROBE = r"""
import json, sys, time
from nt_event_control.core.params import read_params_file, resolve
from nt_event_control.core.simulator import build_loop, simulate
p = resolve(read_params_file(sys.argv[1]))
tr = simulate(p)
walls = []
for _ in range(3):
    loop = build_loop(p)
    t0 = time.perf_counter()
    tr = simulate(p, loop=loop)
    walls.append(time.perf_counter() - t0)
walls.sort()
print(json.dumps({'run_s': walls[1], 'triggers': int(tr.fired.sum())}))
"""


CPU: list = []  # CPU seconds of the latest run()


def children_cpu() -> float:
    r = resource.getrusage(resource.RUSAGE_CHILDREN)
    return r.ru_utime + r.ru_stime


def run(cmd, tree, cache, check=True):
    env = dict(os.environ, PYTHONPATH=tree, NT_EVENT_CONTROL_CACHE_DIR=cache)
    t0, c0 = time.perf_counter(), children_cpu()
    r = subprocess.run(cmd, cwd=tree, env=env, capture_output=True, text=True, check=False)
    wall = time.perf_counter() - t0
    CPU[:] = [children_cpu() - c0]
    if check and r.returncode != 0:
        raise RuntimeError(f'{cmd} in {tree}: {r.stderr[-2000:]}')
    return wall, r.stdout


def ros_rtf(tree, cache, params_file) -> float:
    cmd = [sys.executable, os.path.join(tree, 'bench', 'bench_ros.py'), '--duration', '1',
           '--repeats', '1', '--params-file', params_file]  # fmt: skip
    _, out = run(cmd, tree, cache)
    return float(re.search(r'real-time factor ([0-9.]+)', out).group(1))


def cli(tree, cache, params_file, out, seed):
    cmd = [sys.executable, '-m', 'nt_event_control.offline', '--params-file', params_file,
           '--out', out, '--progress', 'off', '--set', f'noise_seed={seed}']  # fmt: skip
    return run(cmd, tree, cache)[0]


def sweep(tree, cache, params_file, out):
    cmd = [sys.executable, '-m', 'nt_event_control.sweep', '--params-file', params_file,
           '--grid', 'm=0:0.999:0.001', '--set', 'm_bar=1.2', '--out', out,
           '--progress', 'off']  # fmt: skip
    wall, stdout = run(cmd, tree, cache)
    n = json.loads(stdout.strip().splitlines()[-1])['configurations']
    if n != 1000:
        raise RuntimeError(f'sweep ran {n} configurations')
    return wall


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument('trees', nargs='+')
    ap.add_argument('--rounds', type=int, default=3)
    ap.add_argument('--params-file', default=os.path.join(ROOT, 'config', 'pmsm.yaml'))
    ap.add_argument('--no-sweep', action='store_true')
    ap.add_argument('--ros', action='store_true', help='also bench/bench_ros.py (lockstep)')
    ap.add_argument('--cache-root', help='kernel cache directories here (kept between calls)')
    args = ap.parse_args()
    trees = [os.path.abspath(t) for t in args.trees]
    pf = os.path.abspath(args.params_file)
    keys = ('run_s', 'sweep_s', 'sweep_cpu_s', 'cli_cold_s', 'cli_cold_cpu_s', 'cli_warm_s',
            'cli_warm_cpu_s', 'ros_rtf')  # fmt: skip
    figs = {t: {k: [] for k in keys + ('load',)} for t in trees}
    with tempfile.TemporaryDirectory() as tmp:
        root = args.cache_root or tmp
        caches = {t: os.path.join(root, f'cache{i}') for i, t in enumerate(trees)}
        for i, t in enumerate(trees):  # warm the kernel caches (compile once)
            out = os.path.join(tmp, f'warm{i}')
            run([sys.executable, '-c', RUN_PROBE, pf], t, caches[t])
            cli(t, caches[t], pf, out, 1)
            if not args.no_sweep:
                sweep(t, caches[t], pf, out)
        seed = 100
        for rnd in range(args.rounds):
            for i, t in enumerate(trees):
                f = figs[t]
                f['load'].append(os.getloadavg()[0])
                out = os.path.join(tmp, f'out{i}')
                _, stdout = run([sys.executable, '-c', RUN_PROBE, pf], t, caches[t])
                probe = json.loads(stdout.strip().splitlines()[-1])
                f['run_s'].append(probe['run_s'])
                f['triggers'] = probe['triggers']
                if not args.no_sweep:
                    f['sweep_s'].append(sweep(t, caches[t], pf, out))
                    f['sweep_cpu_s'].append(CPU[0])
                seed += 1
                f['cli_cold_s'].append(cli(t, caches[t], pf, out, seed))
                f['cli_cold_cpu_s'].append(CPU[0])
                f['cli_warm_s'].append(cli(t, caches[t], pf, out, seed))
                f['cli_warm_cpu_s'].append(CPU[0])
                if args.ros:
                    f['ros_rtf'].append(ros_rtf(t, caches[t], pf))
                print(f'round {rnd + 1} {t}: ' + ', '.join(
                    f'{k} {v[-1]:.3f}' for k, v in f.items() if isinstance(v, list) and v
                ), file=sys.stderr, flush=True)  # fmt: skip
    for t in trees:
        f = figs[t]
        print(f'{t}:')
        for k in keys:
            if f[k]:
                runs = ', '.join(f'{v:.3f}' for v in f[k])
                print(f'  {k:11s} median {statistics.median(f[k]):.3f}  (runs {runs})')
        print(f"  load (1 min) per round: {', '.join(f'{v:.1f}' for v in f['load'])}")
        print(f"  triggers of the 12 s run: {f['triggers']}")
    print(json.dumps(figs))
    return 0


if __name__ == '__main__':
    sys.exit(main())
