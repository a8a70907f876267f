# SPDX-FileCopyrightText: 2026 nt_event_control maintainers
# SPDX-License-Identifier: Apache-2.0

"""
Serial traffic of the SimpleFOC bridge in the real closed loop, periodic vs event-triggered.

Prints figures.

    python bench/bench_bridge.py [--seconds 4] [--m 0 0.2 0.4]
    python bench/bench_bridge.py --m 0.2 --priorities 0 80 --repeats 3   (decision latency)

For each m: the simulated SimpleFOC board (20 kHz loop, 2 kHz monitoring) on a pseudo-terminal,
the ``bridge`` node and observer + controller each in its own process, ``config/simplefoc.yaml``
with a speed step 500 -> 1200 rpm at 1 s and a 0.09 N m load from 2 s (within the motor's
ratings).  After ``--seconds`` of
loop time the controller, then the bridge are stopped with SIGINT and the counters are read from
their summary lines (controller triggers vs targets the bridge wrote); host -> board rates are
per second the controller ran, board -> host rates per second the bridge was connected,
so the bytes are what crossed the pty, counted by the bridge.  (A pty has no baud rate: the
shares of 115,200 bit/s are what the same bytes would need on a UART, 10 bits per byte.)

Decision latency: the bridge's summary gives, per sample, the time from the monitoring
line's arrival to the receipt of the controller's ``lockstep/decided`` for it (nodes/latency.py;
the sample's command, when it fires, is written before that), p50 / p99 / max, and the samples
never decided (of them, the last ones published after the controller was stopped: ``pending``).
``--priorities`` runs every m with each ``realtime_priority`` (0 = off; SCHED_FIFO on every
thread of the bridge, observer and controller processes), ``--repeats`` times, interleaved; the
second table has the medians, with the load average (1 min) at the start of each run.  The
simulated board is a host process too: on a loaded host it is starved and prints its lines in
bursts, which a real board does not; ``--board-priority`` runs it under SCHED_FIFO in every run
(the same for both settings of the nodes).

Prints markdown tables and, as the last line, one JSON object.  Not a test.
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
import time


ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
YAML = os.path.join(ROOT, 'config', 'simplefoc.yaml')
BAUD = 115200
BITS_PER_BYTE = 10


def _env(domain: int) -> dict:
    env = dict(os.environ, PYTHONUNBUFFERED='1', ROS_DOMAIN_ID=str(domain))
    env.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    env['PYTHONPATH'] = ROOT + os.pathsep + env.get('PYTHONPATH', '')
    return env


sys.path.insert(0, ROOT)
from nt_event_control.nodes.latency import FIGURES as LATENCY  # noqa: E402 (no ROS in it)


def _node(module: str, args: list, env: dict, log, priority: int = 0) -> subprocess.Popen:
    rt = ['-p', f'realtime_priority:={priority}'] if priority else []
    return subprocess.Popen(
        [sys.executable, '-m', module, '--ros-args', '--params-file', YAML] + args + rt,
        stdout=log,
        stderr=subprocess.STDOUT,
        env=env,
    )


def _fifo(priority: int):
    """Return a preexec_fn that runs the child under SCHED_FIFO at ``priority`` (0: None)."""
    if not priority:
        return None

    def preexec():
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(priority))

    return preexec


def run_once(
    m: float,
    seconds: float,
    domain: int,
    tmp: str,
    priority: int = 0,
    board_priority: int = 0,
    composed: bool = False,
) -> dict:
    env = _env(domain)
    link = os.path.join(tmp, f'tty_{domain}')
    device = subprocess.Popen(
        [
            sys.executable,
            '-m',
            'nt_event_control.simplefoc.sim_device',
            '--params-file',
            YAML,
            '--link',
            link,
            '--set',
            'load_times_s=[0.0, 2.0]',
            '--set',
            'load_torque_nm=[0.0, 0.09]',
        ],
        stdin=subprocess.PIPE,
        stdout=subprocess.PIPE,
        stderr=subprocess.DEVNULL,
        text=True,
        env=env,
        preexec_fn=_fifo(board_priority),  # the board stands for hardware: host load aside
    )
    assert device.stdout.readline().startswith('plugged'), 'the simulated board did not start'
    logs = {
        name: open(os.path.join(tmp, f'{name}_{domain}.log'), 'w')
        for name in ('bridge', 'observer', 'controller')
    }
    ref = [
        '-p',
        'controller:reference_times_s:=[0.0, 1.0]',
        '-p',
        'controller:reference_speed_rpm:=[500.0, 1200.0]',
        '-p',
        f'controller:m:={m}',
    ]
    if composed:  # observer + controller on one executor (the recommended hardware setup)
        logs['observer'].close()
        logs['observer'] = logs['controller']
        loop = {
            'controller': _node(
                'nt_event_control.nodes.composed', ref, env, logs['controller'], priority
            )
        }
    else:
        loop = {
            'observer': _node(
                'nt_event_control.nodes.observer_node', [], env, logs['observer'], priority
            ),
            'controller': _node(
                'nt_event_control.nodes.controller_node', ref, env, logs['controller'], priority
            ),
        }
    procs = {
        **loop,
        'bridge': _node(
            'nt_event_control.nodes.bridge_node',
            # the simulated board is a process on a busy machine: its replies and lines can
            # wait longer than the real-time defaults (0.5 s, 0.1 s); a reconfiguration would
            # restart the timeline and spoil the counts
            [
                '-p',
                f'bridge:port:={link}',
                '-p',
                'bridge:autostart:=true',
                '-p',
                'bridge:configure_attempts:=100',
                '-p',
                'bridge:reply_timeout_s:=5.0',
                '-p',
                'bridge:sample_timeout_s:=30.0',
            ],
            env,
            logs['bridge'],
            priority,
        ),
    }
    try:
        deadline = time.monotonic() + 60.0
        while time.monotonic() < deadline:  # the timeline starts at the enable
            if 'motor enabled' in open(logs['bridge'].name).read():
                break
            time.sleep(0.05)
        else:
            raise RuntimeError(
                'the bridge never enabled the motor:\n' + open(logs['bridge'].name).read()[-2000:]
            )
        time.sleep(seconds)
        # the controller first, so that every command it decided reaches the bridge; the bridge
        # within the 0.5 s liveliness lease after it (no safe stop in the counts)
        for name in ('controller', 'observer'):
            if name in procs:
                procs[name].send_signal(signal.SIGINT)
                procs[name].wait(15)
        time.sleep(0.1)
        procs['bridge'].send_signal(signal.SIGINT)
        procs['bridge'].wait(15)
    finally:
        for p in procs.values():
            if p.poll() is None:
                p.kill()
        for f in set(logs.values()):
            f.close()
        device.stdin.write('quit\n')
        device.stdin.flush()
        device.wait(10)
    text = open(logs['bridge'].name).read()
    s = dict(
        kv.split('=', 1) for kv in re.search(r'bridge summary: (.*)', text).group(1).split(', ')
    )
    # samples_total: the samples it decided (last_sample= is an index, on the board's time)
    ctl = re.search(
        r'controller summary: samples_total=(\d+), triggers=(\d+)',
        open(logs['controller'].name).read(),
    )
    samples = int(s['samples'])
    run_s = samples / 2000.0  # the bridge's connection: board -> host bytes were counted over it
    ctl_s = int(ctl.group(1)) / 2000.0  # the controller's decisions: every target within it
    out = {
        'm_v': m,
        'loop_s': round(ctl_s, 3),
        'bridge_s': round(run_s, 3),
        'samples': samples,
        'controller_samples': int(ctl.group(1)),
        'controller_triggers': int(ctl.group(2)),
        'targets_sent': int(s['targets_sent']),
        'target_acks': int(s['target_acks']),
        'status_polls': int(s['status_polls']),
        'reconfigurations': int(s['reconfigurations']),
        'bytes_sent': int(s['bytes_sent']),
        'bytes_received': int(s['bytes_received']),
        'bytes_received_running': int(s['bytes_received_running']),
        'dropped': int(s['dropped_partial'])
        + int(s['dropped_malformed'])
        + int(s['dropped_out_of_range']),
        'realtime_priority': priority,
        'realtime_applied': sum(
            'real-time options:' in open(f.name).read() for f in set(logs.values())
        ),
        'layout': 'composed' if composed else 'three',
    }
    for key in LATENCY:
        out[key] = None if s[key] == 'None' else float(s[key])
    out['host_to_board_bit_s'] = round(out['bytes_sent'] * BITS_PER_BYTE / ctl_s)
    # while the timeline ran: the configuration and the wait for the nodes are not in run_s
    out['board_to_host_bit_s'] = round(out['bytes_received_running'] * BITS_PER_BYTE / run_s)
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('--seconds', type=float, default=4.0, help='loop time per run [s] (default 4)')
    ap.add_argument(
        '--m', type=float, nargs='+', default=[0.0, 0.2, 0.4], help='trigger thresholds [V]'
    )
    ap.add_argument(
        '--priorities', type=int, nargs='+', default=[0], help='realtime_priority values (0: off)'
    )
    ap.add_argument('--repeats', type=int, default=1, help='runs of each (m, priority)')
    ap.add_argument(
        '--composed',
        action='store_true',
        help='observer + controller in one process (the composed executable) beside the bridge',
    )
    ap.add_argument(
        '--board-priority',
        type=int,
        default=0,
        help='SCHED_FIFO priority of the simulated board process in every run (0: normal)',
    )
    a = ap.parse_args(argv)
    if not (a.seconds > 0) or any(not (m >= 0) for m in a.m) or a.repeats < 1:
        print('error: --seconds must be > 0, every --m >= 0, --repeats >= 1', file=sys.stderr)
        return 2
    runs = {(m, p): [] for m in a.m for p in a.priorities}
    with tempfile.TemporaryDirectory() as tmp:
        i = 0
        for rep in range(a.repeats):
            for (m, p), rs in runs.items():
                load = os.getloadavg()[0]
                r = run_once(
                    m,
                    a.seconds,
                    140 + (os.getpid() + i) % 90,
                    tmp,
                    p,
                    a.board_priority,
                    a.composed,
                )
                r['load_1min'] = round(load, 2)
                rs.append(r)
                i += 1
                print(
                    f'run {rep + 1}/{a.repeats} m {m:g} V, realtime_priority {p}: '
                    + ', '.join(f'{k} {r[k]}' for k in LATENCY)
                    + f", load {load:.2f}, real-time options in {r['realtime_applied']} processes",
                    file=sys.stderr,
                    flush=True,
                )
    rows = [rs[0] for (m, p), rs in runs.items() if p == a.priorities[0]]
    print(
        '| m [V] | loop [s] | triggers | targets written | host → board [bit/s] '
        '| share of 115,200 | board → host [bit/s] | share of 115,200 |'
    )
    print('|---|---|---|---|---|---|---|---|')
    for r in rows:
        print(
            f"| {r['m_v']:g} | {r['loop_s']:.2f} | {r['controller_triggers']} | "
            f"{r['targets_sent']} | "
            f"{r['host_to_board_bit_s']:,} | {100 * r['host_to_board_bit_s'] / BAUD:.1f} % | "
            f"{r['board_to_host_bit_s']:,} | {100 * r['board_to_host_bit_s'] / BAUD:.0f} % |"
        )
    base = rows[0]['bytes_sent'] / rows[0]['loop_s']
    for r in rows[1:]:
        print(
            f"m = {r['m_v']:g} V writes {base / (r['bytes_sent'] / r['loop_s']):.1f}x "
            'fewer bytes per second '
            f"than m = {rows[0]['m_v']:g} V"
        )
    print(
        f'\ndecision latency at the bridge (line arrival -> lockstep/decided), medians of '
        f'{a.repeats} run(s), {os.cpu_count()} cores, board SCHED_FIFO priority '
        f"{a.board_priority or 'off'}:"
    )
    print(
        '| m [V] | realtime_priority | p50 [ms] | p99 [ms] | max [ms] | undecided '
        '| of them: after the controller stopped, before its first decision | load avg (runs) |'
    )
    print('|---|---|---|---|---|---|---|---|')
    for (m, p), rs in runs.items():
        med = {
            k: statistics.median(r[k] for r in rs if r[k] is not None)
            if any(r[k] is not None for r in rs)
            else float('nan')
            for k in LATENCY
        }
        loads = ', '.join(f"{r['load_1min']:.1f}" for r in rs)
        print(
            f"| {m:g} | {p or 'off'} | {med['decision_latency_ms_p50']:.3f} "
            f"| {med['decision_latency_ms_p99']:.3f} | {med['decision_latency_ms_max']:.3f} "
            f"| {med['undecided_samples']:g} "
            f"| {med['undecided_pending']:g}, {med['undecided_at_start']:g} | {loads} |"
        )
    print(json.dumps({'bench': 'bridge_wire', 'runs': [r for rs in runs.values() for r in rs]}))
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
