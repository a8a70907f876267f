# SPDX-FileCopyrightText: 2026 nt_event_control maintainers
# SPDX-License-Identifier: Apache-2.0

"""
The bridge's lifecycle against the simulated board, as doc/simplefoc_hardware.md shows it.

    python bench/lifecycle_walkthrough.py [--out DIR]

Four processes, as a user runs them: ``simplefoc_sim`` (the simulated board, logging every line
it receives), ``bridge`` (autostart off: the default), ``observer`` and ``controller``
(config/simplefoc.yaml).  This process is the operator: it requests each transition through
``/bridge/change_state`` exactly as ``ros2 lifecycle set /bridge <transition>`` does, and after
each one prints the lifecycle state (``/bridge/get_state``) and what the board received since the
previous step, from its wire log: configuration lines, targets (counted), the enable commands
``ME0`` / ``ME1`` and the status polls ``ME`` (counted).  Last, the board's own summary (its
enable state and target).  Steps wait for a state, never for a time (bounds only catch a hang).
"""

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time


ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
YAML = os.path.join(ROOT, 'config', 'simplefoc.yaml')
BOUND_S = 120.0


def _env():
    env = dict(os.environ, PYTHONUNBUFFERED='1')
    env.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    env['PYTHONPATH'] = ROOT + os.pathsep + env.get('PYTHONPATH', '')
    return env


def _node(module, log, *args):
    return subprocess.Popen(
        [sys.executable, '-m', module, '--ros-args', '--params-file', YAML, *args],
        stdout=log,
        stderr=subprocess.STDOUT,
        env=_env(),
    )


class Wire:
    """The board's wire log, read on from where the last look ended."""

    def __init__(self, path):
        self.path, self.seen = path, 0

    def lines(self):
        with open(self.path) as fh:
            rx = [json.loads(r)['rx'] for r in fh if '"rx"' in r]
        seen = self.seen
        new, self.seen = rx[seen:], len(rx)
        return new


def describe(lines) -> str:
    """
    Return the lines in order: runs of targets, status polls and configurations counted.

    A configuration is the flush (eol, ``ME0``, zero target) and the setup from ``@3`` to the
    monitoring's ``MMD``: shown as ``configure[@3..MMD10]``, a repeated one as ``xN``.
    """
    out, run, kind = [], 0, None
    lines = _configurations(lines)

    def flush():
        if run:
            out.append(
                f'{run} target(s)'
                if kind == 'target'
                else f'{run} status poll(s) ME'
                if kind == 'poll'
                else CONFIG + (f' x{run}' if run > 1 else '')
            )

    for ln in lines:
        k = (
            'target'
            if ln[:1] == 'M' and ln[1:2] in '-0123456789.' and ln[1:2]
            else 'poll'
            if ln == 'ME'
            else 'config'
            if ln == CONFIG
            else None
        )
        if k is not None and k == kind:
            run += 1
            continue
        flush()
        run, kind = (1, k) if k else (0, None)
        if k is None:
            out.append(repr(ln) if ln == '' else ln)
    flush()
    return ', '.join(out) if out else '(nothing)'


CONFIG = 'configure[@3..MMD10]'


def _configurations(lines):
    """Replace each flush + setup (``ME0``, ``M0.000``, ``@3`` ... ``MMD<n>``) by CONFIG."""
    out, i = [], 0
    while i < len(lines):
        if lines[i] == '@3':
            j = i
            while j < len(lines) and not lines[j].startswith('MMD'):
                j += 1
            if j < len(lines):
                while out and out[-1] in ('ME0', 'M0.000', ''):  # the flush preamble
                    out.pop()
                out.append(CONFIG)
                i = j + 1
                continue
        out.append(lines[i])
        i += 1
    return out


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[1])
    ap.add_argument(
        '--out', default=None, help='directory for the logs (default: a temporary one)'
    )
    args = ap.parse_args()
    out = args.out or tempfile.mkdtemp(prefix='lifecycle_')
    os.makedirs(out, exist_ok=True)
    link, wire_path = os.path.join(out, 'ttyACM0'), os.path.join(out, 'wire.jsonl')

    from lifecycle_msgs.msg import Transition
    from lifecycle_msgs.srv import ChangeState
    from lifecycle_msgs.srv import GetState
    import rclpy

    board = subprocess.Popen(
        [
            sys.executable,
            '-m',
            'nt_event_control.simplefoc.sim_device',
            '--params-file',
            YAML,
            '--link',
            link,
            '--log',
            wire_path,
        ],
        stdin=subprocess.PIPE,
        stdout=subprocess.PIPE,
        text=True,
        env=_env(),
    )
    assert board.stdout.readline().startswith('plugged '), 'the simulated board did not start'
    logs = {n: open(os.path.join(out, f'{n}.log'), 'w') for n in ('bridge', 'observer', 'ctrl')}
    procs = [
        _node(
            'nt_event_control.nodes.bridge_node',
            logs['bridge'],
            *('-p', f'bridge:port:={link}'),
            # the simulated board is a Python process on a shared machine, not firmware: as in
            # the tests, its late replies and lines are not what this shows
            *('-p', 'bridge:reply_timeout_s:=5.0', '-p', 'bridge:sample_timeout_s:=30.0'),
            *('-p', 'bridge:configure_attempts:=100'),
        ),
        _node('nt_event_control.nodes.observer_node', logs['observer']),
        _node('nt_event_control.nodes.controller_node', logs['ctrl']),
    ]
    rclpy.init()
    node = rclpy.create_node('operator')
    change = node.create_client(ChangeState, '/bridge/change_state')
    get = node.create_client(GetState, '/bridge/get_state')
    wire = Wire(wire_path)

    def call(client, request):
        assert client.wait_for_service(timeout_sec=BOUND_S), 'the bridge has no lifecycle services'
        future = client.call_async(request)
        rclpy.spin_until_future_complete(node, future, timeout_sec=BOUND_S)
        return future.result()

    def state():
        return call(get, GetState.Request()).current_state.label

    def settle(lines_wanted=None):
        """Wait until the board received ``lines_wanted`` (a predicate on the new lines)."""
        end, got = time.monotonic() + BOUND_S, []
        while time.monotonic() < end:
            got += wire.lines()
            if lines_wanted is None or lines_wanted(got):
                break
            rclpy.spin_once(node, timeout_sec=0.05)
        return got

    def step(label, wanted=None, pause_s=0.0):
        ok = call(change, ChangeState.Request(transition=Transition(label=label))).success
        end = time.monotonic() + pause_s
        while time.monotonic() < end:  # let the loop run a moment (what is shown is counted)
            rclpy.spin_once(node, timeout_sec=0.05)
        got = settle(wanted)
        print(f'$ ros2 lifecycle set /bridge {label}')
        now = 'finalized (the process exits)' if label == 'shutdown' else state()
        print(f"  {'Transitioning successful' if ok else 'Transitioning failed'}; state {now}")
        print(f'  board received: {describe(got)}')

    try:
        print(f'state at start: {state()}; board received: {describe(settle())}')
        step('activate')  # refused: unconfigured
        step('configure', lambda got: 'ME0' in got and any(ln.startswith('MMS') for ln in got))
        step('activate', lambda got: 'ME1' in got and sum(ln[:2] == 'M' for ln in got) > 5, 1.0)
        step('deactivate', lambda got: 'ME0' in got)
        step('activate', lambda got: 'ME1' in got, 1.0)
        step('deactivate', lambda got: 'ME0' in got)
        step('cleanup', lambda got: 'ME0' in got)
        step('configure', lambda got: 'ME0' in got and any(ln.startswith('MMS') for ln in got))
        step('shutdown', lambda got: 'ME0' in got)
    finally:
        node.destroy_node()
        rclpy.shutdown()
        for p in procs:
            if p.poll() is None:
                p.send_signal(2)
        for p in procs:
            try:
                p.wait(BOUND_S)
            except subprocess.TimeoutExpired:
                p.kill()
        board.stdin.write('quit\n')
        board.stdin.flush()
        summary = json.loads(board.stdout.read().strip().splitlines()[-1])
        board.wait(BOUND_S)
        for log in logs.values():
            log.close()
    print(
        f"board at the end: enabled {summary['enabled']}, target {summary['target']} V, "
        f"targets received {summary['targets_received']}; logs in {out}"
    )
    return 0


if __name__ == '__main__':
    sys.exit(main())
