# SPDX-FileCopyrightText: 2026 nt_event_control maintainers
# SPDX-License-Identifier: Apache-2.0

"""
Serial traffic of the SimpleFOC bridge in the real closed loop, periodic vs event-triggered.

Prints figures.

    python bench/bench_bridge.py [--seconds 4] [--m 0 0.2 0.4]

For each m: the simulated SimpleFOC board (20 kHz loop, 2 kHz monitoring) on a pseudo-terminal,
the ``bridge`` node and observer + controller each in its own process, ``config/simplefoc.yaml``
with a speed step 500 -> 1200 rpm at 1 s and a 0.09 N m load from 2 s (within the motor's
ratings).  After ``--seconds`` of
loop time the controller, then the bridge are stopped with SIGINT and the counters are read from
their summary lines (controller triggers vs targets the bridge wrote); host -> board rates are
per second the controller ran, board -> host rates per second the bridge was connected,
so the bytes are what crossed the pty, counted by the bridge.  (A pty has no baud rate: the
shares of 115,200 bit/s are what the same bytes would need on a UART, 10 bits per byte.)

Prints a markdown table and, as the last line, one JSON object.  Not a test.
"""

from __future__ import annotations

import argparse
import json
import os
import re
import signal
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


def _node(module: str, args: list, env: dict, log) -> subprocess.Popen:
    return subprocess.Popen(
        [sys.executable, '-m', module, '--ros-args', '--params-file', YAML] + args,
        stdout=log,
        stderr=subprocess.STDOUT,
        env=env,
    )


def run_once(m: float, seconds: float, domain: int, tmp: str) -> dict:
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
    procs = {
        'observer': _node('nt_event_control.nodes.observer_node', [], env, logs['observer']),
        'controller': _node(
            'nt_event_control.nodes.controller_node', ref, env, logs['controller']
        ),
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
            procs[name].send_signal(signal.SIGINT)
            procs[name].wait(15)
        time.sleep(0.1)
        procs['bridge'].send_signal(signal.SIGINT)
        procs['bridge'].wait(15)
    finally:
        for p in procs.values():
            if p.poll() is None:
                p.kill()
        for f in logs.values():
            f.close()
        device.stdin.write('quit\n')
        device.stdin.flush()
        device.wait(10)
    text = open(logs['bridge'].name).read()
    s = dict(
        kv.split('=', 1) for kv in re.search(r'bridge summary: (.*)', text).group(1).split(', ')
    )
    ctl = re.search(
        r'controller summary: samples=(\d+), triggers=(\d+)', open(logs['controller'].name).read()
    )
    samples = int(s['samples'])
    run_s = samples / 2000.0  # the bridge's connection: board -> host bytes were counted over it
    ctl_s = (
        int(ctl.group(1)) / 2000.0
    )  # the controller's decisions: every target was written within it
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
    }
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
    a = ap.parse_args(argv)
    if not (a.seconds > 0) or any(not (m >= 0) for m in a.m):
        print('error: --seconds must be > 0 and every --m >= 0', file=sys.stderr)
        return 2
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for i, m in enumerate(a.m):
            rows.append(run_once(m, a.seconds, 140 + (os.getpid() + i) % 90, tmp))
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
    print(json.dumps({'bench': 'bridge_wire', 'runs': rows}))
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
