# SPDX-FileCopyrightText: 2026 nt_event_control maintainers
# SPDX-License-Identifier: Apache-2.0

"""
Stop signals to a running ``ros2 launch nt_event_control nt_event_control.launch.py``, counted.

Prints figures.

    python bench/bench_launch_stop.py [--trials 20] [--gap-ms 5] [--busy 0 2] [--patterns ...]

Each trial starts the launch (the real ``ros2 launch``, from test/ros_tools.py) with a run that
never ends by itself, waits until samples and commands flow (a third ``joint_states``
subscriber in this process), then sends the pattern's signals ``--gap-ms`` apart:

* ``1xSIGINT-group``: SIGINT to the launch's process group (Ctrl-C in its terminal);
* ``2xSIGINT-group``: that twice (``timeout -s INT``, a service manager's group stop, a second
  Ctrl-C): every node gets two SIGINTs of its own plus the one ``ros2 launch`` forwards;
* ``SIGTERM-nodes+SIGINT-launch``: SIGTERM to each node (a supervisor), then SIGINT to ros2
  launch, which forwards SIGINT to each node once more.

Counted per pattern and load: trials where every node exited 0, where all three summaries were
printed, launch's exit code, trials where launch had to escalate (it sent SIGTERM after its
``sigterm_timeout``, 5 s), trials where ``ros2 launch`` stayed alive 10 s after its last node
had ended (then it is killed), and the stop time (first signal to the last node's exit: median
and max, s).  ``--busy N``: N busy loops beside it (2 = one per core of a 2-core machine); each
value given is one load.  Run it inside a private network namespace (DDS traffic): ``unshare -n
sh -c 'ip link set lo up && exec python bench/bench_launch_stop.py'``.  Prints a markdown table
and, as the last line, one JSON object.  Not a test.
"""

from __future__ import annotations

import argparse
import json
import os
import re
import signal
import statistics
import subprocess
import sys
import tempfile
import threading
import time


ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, os.path.join(ROOT, 'test'))  # the tools and the witness are the tests'
sys.path.insert(0, ROOT)

import domains  # noqa: E402

domains.set_session_domain()

from fault_helpers import Domain  # noqa: E402
from fault_helpers import Witness  # noqa: E402
import ros_tools  # noqa: E402
import yaml  # noqa: E402


NODES = ('observer', 'controller', 'plant')
HANG_S = 300.0
ALIVE_S = 10.0  # launch still running this long after its last node ended: it stayed alive
PATTERNS = ('1xSIGINT-group', '2xSIGINT-group', 'SIGTERM-nodes+SIGINT-launch')


def long_run_params(directory: str) -> str:
    with open(os.path.join(ROOT, 'config', 'pmsm.yaml')) as fh:
        doc = yaml.safe_load(fh)
    doc['/**']['ros__parameters']['duration_s'] = 600.0
    doc['/**/plant']['ros__parameters']['lockstep_peers'] = 3  # the witness is the third
    path = os.path.join(directory, 'params.yaml')
    with open(path, 'w') as fh:
        yaml.safe_dump(doc, fh)
    return path


def children(pid: int) -> list:
    with open(f'/proc/{pid}/task/{pid}/children') as fh:
        return [int(p) for p in fh.read().split()]


def trial(env: dict, directory: str, pattern: str, gap_s: float) -> dict:
    os.makedirs(directory, exist_ok=True)
    params = long_run_params(directory)
    lines = []  # (time.monotonic(), line)
    dom = Domain({})
    try:
        witness = Witness(dom)
        proc = subprocess.Popen(
            [
                'ros2',
                'launch',
                'nt_event_control',
                'nt_event_control.launch.py',
                f'params_file:={params}',
            ],
            cwd=directory,
            env=dict(env, ROS_DOMAIN_ID=str(dom.domain_id), ROS_LOG_DIR=directory),
            stdin=subprocess.DEVNULL,
            stdout=subprocess.PIPE,
            stderr=subprocess.STDOUT,
            text=True,
            start_new_session=True,
        )

        def read():
            for line in proc.stdout:
                lines.append((time.monotonic(), line))

        reader = threading.Thread(target=read, daemon=True)
        reader.start()
        running = dom.spin_until(
            lambda: len(witness.applied) > 100 and len(witness.commands) > 0, timeout=HANG_S
        )
    finally:
        dom.close()
    out = {'pattern': pattern, 'running': running}
    t_signal = time.monotonic()
    if pattern == 'SIGTERM-nodes+SIGINT-launch':
        for pid in children(proc.pid):
            os.kill(pid, signal.SIGTERM)
        time.sleep(gap_s)
        proc.send_signal(signal.SIGINT)
    else:
        for i in range(int(pattern[0])):
            if i:
                time.sleep(gap_s)
            os.killpg(proc.pid, signal.SIGINT)
    # every node ends (launch's 'process has ...' line), then launch itself must end
    end = time.monotonic() + HANG_S

    def node_ends():
        text = ''.join(ln for _, ln in lines)
        return re.findall(r'\[(\w+)-\d+\]: process has (?:finished cleanly|died)', text)

    while len(node_ends()) < len(NODES) and time.monotonic() < end and proc.poll() is None:
        time.sleep(0.02)
    last_node = max((t for t, ln in lines if 'process has' in ln), default=time.monotonic())
    try:
        proc.wait(timeout=max(0.0, last_node + ALIVE_S - time.monotonic()))
        out['stayed_alive'] = False
    except subprocess.TimeoutExpired:
        out['stayed_alive'] = True
        os.killpg(proc.pid, signal.SIGKILL)
        proc.wait()
    reader.join(10.0)
    text = ''.join(ln for _, ln in lines)
    codes = {}
    for name in NODES:
        if re.search(rf'\[{name}-\d+\]: process has finished cleanly', text):
            codes[name] = 0
        else:
            found = re.search(
                rf'\[{name}-\d+\]: process has died \[pid \d+, exit code (-?\d+)', text
            )
            codes[name] = int(found.group(1)) if found else None
    out['codes'] = codes
    out['all_exit_0'] = all(c == 0 for c in codes.values())
    out['summaries'] = sum(f'{n} summary:' in text for n in NODES)
    out['launch_rc'] = proc.returncode
    out['escalated'] = "sending signal 'SIGTERM'" in text
    out['traceback'] = 'Traceback' in text
    out['stop_s'] = last_node - t_signal
    # the launch's output, each line with its arrival time relative to the first signal (s)
    with open(os.path.join(directory, 'launch.out'), 'w') as fh:
        fh.writelines(f'{t - t_signal:+8.3f} {ln}' for t, ln in lines)
    return out


def busy_loops(n: int) -> list:
    return [
        subprocess.Popen([sys.executable, '-c', 'while True: pass'], stdin=subprocess.DEVNULL)
        for _ in range(n)
    ]


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    ap.add_argument('--trials', type=int, default=20, help='trials per pattern and load')
    ap.add_argument('--gap-ms', type=float, default=5.0, help='between signals (default 5 ms)')
    ap.add_argument('--busy', type=int, nargs='+', default=[0, 2], help='busy loops per load')
    ap.add_argument('--patterns', nargs='+', default=list(PATTERNS), choices=PATTERNS)
    ap.add_argument('--keep', help='directory for the trials (kept); default a temporary one')
    args = ap.parse_args(argv)
    env = ros_tools.tools_env_or_exit()
    results = []
    with tempfile.TemporaryDirectory() as tmp:
        base = args.keep or tmp
        for busy in args.busy:
            loops = busy_loops(busy)
            try:
                for pattern in args.patterns:
                    rows = []
                    for i in range(args.trials):
                        d = os.path.join(base, f'busy{busy}-{pattern}-{i}')
                        r = trial(env, d, pattern, args.gap_ms / 1e3)
                        r['load1'] = os.getloadavg()[0]
                        rows.append(r)
                        print(json.dumps(r), file=sys.stderr, flush=True)
                    results.append((busy, pattern, rows))
            finally:
                for p in loops:
                    p.kill()
                    p.wait()
    print()
    print(
        '| pattern | busy loops | load avg (1 min) | trials | every node exit 0 | 3 summaries '
        '| launch exit 0 | launch escalated | launch stayed alive | stop s median | stop s max |'
    )
    print('|---|---|---|---|---|---|---|---|---|---|---|')
    table = []
    for busy, pattern, rows in results:
        n = len(rows)
        stops = [r['stop_s'] for r in rows]
        loads = [r['load1'] for r in rows]
        row = {
            'pattern': pattern,
            'busy': busy,
            'load1_min': min(loads),
            'load1_max': max(loads),
            'trials': n,
            'all_exit_0': sum(r['all_exit_0'] for r in rows),
            'summaries_3': sum(r['summaries'] == 3 for r in rows),
            'launch_rc_0': sum(r['launch_rc'] == 0 for r in rows),
            'escalated': sum(r['escalated'] for r in rows),
            'stayed_alive': sum(r['stayed_alive'] for r in rows),
            'stop_s_median': statistics.median(stops),
            'stop_s_max': max(stops),
        }
        table.append(row)
        print(
            f"| {pattern} | {busy} | {row['load1_min']:.1f}-{row['load1_max']:.1f} | {n} "
            f"| {row['all_exit_0']}/{n} | {row['summaries_3']}/{n} | {row['launch_rc_0']}/{n} "
            f"| {row['escalated']}/{n} | {row['stayed_alive']}/{n} "
            f"| {row['stop_s_median']:.2f} | {row['stop_s_max']:.2f} |"
        )
    print(json.dumps(table))
    return 0


if __name__ == '__main__':
    sys.exit(main())
