# SPDX-FileCopyrightText: 2026 nt_event_control maintainers
# SPDX-License-Identifier: Apache-2.0

"""
A rogue ``u_q_command`` writer, then the controller SIGKILLed: the time to the safe output.

    python bench/bench_rogue_writer.py [--trials 20] [--target plant|bridge|both] [--tree DIR]

Per trial, on a DDS domain of its own:

* **plant**: the plant (paced, 100 samples/s, ``command_lease_s`` 0.5 s) and the observer in
  this process, the controller as its own process (UDP only, as the fault tests deploy it);
* **bridge**: the simulated board and the bridge as processes (``test/bridge_helpers.py``), the
  observer in this process, the controller as its own process;

the loop runs; then a rogue process starts with the contract's own command publisher
(``contract.create_command_publisher``: reliable, 0.25 s MANUAL_BY_TOPIC lease) and publishes
-13 V every 10 ms; 1 s after the plant (or a probe beside the bridge) sees it matched, the
controller is SIGKILLed; 3 s after that the rogue is killed.
Measured per trial: the rogue's commands applied (plant: ``command_log`` entries of -13 V;
bridge: ``M-13.000`` targets the board received), the time from the rogue's start to the safe
output, and from the SIGKILL to the safe output (0 when it was safe already) with the samples
the drive was still enabled after the kill (plant).  The safe output: the plant's drive disabled
(its ``safe_log``), the bridge's zero target and ``ME0`` (the board's wire log).  A trial that
is not safe before the rogue is killed counts as "not safe while the rogue lived".

``--tree DIR``: run against another checkout of the package (its ``nt_event_control`` and
``test`` helpers), to measure a version before the one-writer rule.  Prints one line per trial,
a markdown table, and as the last line one JSON object.  Run it in a private network namespace
(``unshare -n``, loopback up), ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST.
"""

from __future__ import annotations

import argparse
import json
import os
import signal
import statistics
import subprocess
import sys
import tempfile
import time


ROGUE_U_V = -13.0
ROGUE_AFTER_S = 1.0  # the rogue runs this long before the controller is killed
AFTER_KILL_S = 3.0  # then this long before the rogue is killed
LEASE_S = 0.5
HANG_S = 120.0

ROGUE = """
import sys, time, rclpy
sys.path.insert(0, {root!r})
from std_msgs.msg import Float64MultiArray
from nt_event_control.nodes.contract import create_command_publisher
rclpy.init()
node = rclpy.create_node('rogue')
pub = create_command_publisher(node)
next_t = time.monotonic()
while rclpy.ok():
    rclpy.spin_once(node, timeout_sec=0.002)
    if time.monotonic() >= next_t:
        pub.publish(Float64MultiArray(data=[{u!r}]))
        next_t += 0.01
"""


def rogue_process(root: str, env: dict) -> subprocess.Popen:
    return subprocess.Popen(
        [sys.executable, '-c', ROGUE.format(root=root, u=ROGUE_U_V)],
        env=env,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )


def plant_trial(root: str, tmp: str, i: int) -> dict:
    from fault_helpers import ControllerProcess
    from fault_helpers import Domain
    from nt_event_control.nodes.observer_node import ObserverNode
    from nt_event_control.nodes.plant_node import PlantNode
    from ros_helpers import udp_only_env

    quiet = {
        'duration_s': 600.0,
        'time_mode': 'paced',
        'real_time_factor': 0.005,
        'speed_noise_rpm': 0.0,
        'current_noise_a': 0.0,
        'reference_times_s': [0.0],
        'reference_speed_rpm': [500.0],
        'load_times_s': [0.0],
        'load_torque_nm': [0.0],
        'initial_speed_rpm': 500.0,
        'command_lease_s': LEASE_S,
    }
    dom = Domain(quiet)
    ctrl = rogue = None
    try:
        ctrl = ControllerProcess(dom, tmp, f'controller{i}', udp_only=True, nice=True)
        plant = dom.add(PlantNode(context=dom.context))
        dom.add(ObserverNode(context=dom.context))
        ok = dom.spin_until(lambda: plant.commands_received >= 1 and plant.k > 50, HANG_S)
        assert ok, 'the loop did not start:\n' + ctrl.output()[-2000:]
        env = dict(os.environ, ROS_DOMAIN_ID=str(dom.domain_id))
        n_log = len(plant.command_log)
        n_safe = len(plant.safe_log)
        t_rogue = time.monotonic()
        rogue = rogue_process(root, udp_only_env(env))
        assert dom.spin_until(lambda: plant.sub_cmd.get_publisher_count() >= 2, HANG_S)
        t_matched = time.monotonic()
        dom.spin_for(ROGUE_AFTER_S)
        k_kill = plant.k
        enabled_at_kill = plant.plant.enabled
        t_kill = time.monotonic()
        ctrl.kill()
        end = t_kill + AFTER_KILL_S
        while time.monotonic() < end and plant.plant.enabled:
            dom.spin_for(0.005)
        t_safe_kill = None if plant.plant.enabled else time.monotonic()
        dom.spin_for(max(0.0, end - time.monotonic()))
        safes = plant.safe_log[n_safe:]
        t_first_safe = safes[0][1] if safes else None
        applied = list(plant.record['u_applied'])
        return {
            'rogue_applied': sum(1 for _, u in plant.command_log[n_log:] if u == ROGUE_U_V),
            'rogue_start_to_safe_s': None if t_first_safe is None else t_first_safe - t_rogue,
            'rogue_matched_to_safe_s': (
                None if t_first_safe is None else t_first_safe - t_matched
            ),
            'safe_at_kill': not enabled_at_kill,
            'kill_to_safe_s': (
                0.0
                if not enabled_at_kill
                else (None if t_safe_kill is None else safes[-1][1] - t_kill)
            ),
            'enabled_samples_after_kill': sum(1 for u in applied[k_kill:] if u != 0.0),
            'commands_not_used': sum(
                v for k, v in plant.summary().items() if k.startswith('commands_') and
                k.endswith(('second_writer', 'other_writer', 'unattributed'))
            ),
        }
    finally:
        for p in (rogue,):
            if p is not None:
                p.kill()
                p.wait()
        if ctrl is not None:
            ctrl.kill()
        dom.close()


def bridge_trial(root: str, tmp: str, i: int) -> dict:
    import bridge_helpers as B
    from nt_event_control.nodes.observer_node import ObserverNode
    from nt_event_control.nodes.runner import make_executor
    import rclpy
    from ros_helpers import udp_only_env
    from ros_helpers import RosContext

    directory = os.path.join(tmp, f'bridge{i}')
    os.makedirs(directory)
    link = os.path.join(directory, 'link')
    wire_log = os.path.join(directory, 'wire.jsonl')
    domain = str(200 + i % 30)
    os.environ['ROS_DOMAIN_ID'] = domain
    board = B.board_process(link, wire_log)
    log = open(os.path.join(directory, 'bridge.log'), 'wb')
    bridge = B.bridge_process(
        link,
        log,
        '-p',
        'bridge:reply_timeout_s:=30.0',
        '-p',
        f'bridge:command_lease_s:={LEASE_S}',
        udp_only=True,
    )
    env = udp_only_env(B._env())
    ctrl = subprocess.Popen(
        [
            sys.executable,
            '-m',
            'nt_event_control.nodes.controller_node',
            '--ros-args',
            '--params-file',
            B.SIMPLEFOC_YAML,
        ],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
        env=env,
        preexec_fn=B.loop_priority,
    )
    rogue = None

    def rx():
        out = []
        try:
            with open(wire_log) as fh:
                for raw in fh:
                    if '"rx"' in raw:
                        rec = json.loads(raw)
                        out.append((rec['t'], rec['rx']))
        except (OSError, ValueError):
            pass
        return out

    try:
        with RosContext(params_file=B.SIMPLEFOC_YAML, domain_id=int(domain)) as ctx:
            observer = ObserverNode(context=ctx)
            ex = make_executor(ctx)
            ex.add_node(observer)
            probe = rclpy.create_node('probe', context=ctx)
            ex.add_node(probe)

            def spin(seconds):
                end = time.monotonic() + seconds
                while time.monotonic() < end:
                    ex.spin_once(timeout_sec=0.01)

            end = time.monotonic() + HANG_S
            while time.monotonic() < end:
                spin(0.2)
                targets = [line for _, line in rx() if line.startswith('M') and line != 'M0.000']
                if len(targets) >= 10:
                    break
            else:
                raise AssertionError('the bridge loop did not run')
            t_rogue = time.monotonic()
            rogue = rogue_process(root, env)
            end = time.monotonic() + HANG_S
            while probe.count_publishers('u_q_command') < 2 and time.monotonic() < end:
                spin(0.01)
            spin(ROGUE_AFTER_S)
            t_kill = time.monotonic()
            ctrl.kill()
            spin(AFTER_KILL_S)
            observer.destroy_node()
            probe.destroy_node()
    finally:
        if rogue is not None:
            rogue.kill()
            rogue.wait()
        if ctrl.poll() is None:
            ctrl.kill()
        ctrl.wait(60)
        bridge.send_signal(signal.SIGINT)
        try:
            bridge.wait(60)
        except subprocess.TimeoutExpired:
            bridge.kill()
            bridge.wait()
        log.close()
        board.kill()
        board.wait()
    rows = [(t, line) for t, line in rx() if t > t_rogue]
    rogue_line = f'M{ROGUE_U_V:.3f}'
    stops = [
        t for (t, a), (_, b) in zip(rows, rows[1:]) if a == 'M0.000' and b == 'ME0'
    ]
    first_stop = stops[0] if stops else None
    enabled_at_kill = True
    for t, line in rows:
        if t > t_kill:
            break
        if line == 'ME0':
            enabled_at_kill = False
        elif line == 'ME1':
            enabled_at_kill = True
    # only while the rogue lived (the bridge's own stop at the end of the trial is no answer)
    after_kill = [t for t in stops if t_kill < t <= t_kill + AFTER_KILL_S]
    return {
        'rogue_applied': sum(1 for _, line in rows if line == rogue_line),
        'rogue_start_to_safe_s': None if first_stop is None else first_stop - t_rogue,
        'safe_at_kill': not enabled_at_kill,
        'kill_to_safe_s': (
            0.0 if not enabled_at_kill else (after_kill[0] - t_kill if after_kill else None)
        ),
        'rogue_matched_to_safe_s': None,  # the probe's view of the match lags the bridge's
        'enabled_samples_after_kill': None,
        'commands_not_used': None,
    }


def summarize(rows: list) -> dict:
    def med(key):
        vals = [r[key] for r in rows if r[key] is not None]
        return None if not vals else statistics.median(vals)

    def worst(key):
        vals = [r[key] for r in rows if r[key] is not None]
        return None if not vals else max(vals)

    return {
        'trials': len(rows),
        'rogue_commands_applied_total': sum(r['rogue_applied'] for r in rows),
        'rogue_start_to_safe_s_median': med('rogue_start_to_safe_s'),
        'rogue_start_to_safe_s_max': worst('rogue_start_to_safe_s'),
        'rogue_matched_to_safe_s_median': med('rogue_matched_to_safe_s'),
        'rogue_matched_to_safe_s_max': worst('rogue_matched_to_safe_s'),
        'safe_already_at_kill': sum(r['safe_at_kill'] for r in rows),
        'kill_to_safe_s_median': med('kill_to_safe_s'),
        'kill_to_safe_s_max': worst('kill_to_safe_s'),
        'not_safe_while_rogue_lived': sum(r['kill_to_safe_s'] is None for r in rows),
        'enabled_samples_after_kill_max': worst('enabled_samples_after_kill'),
    }


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    ap.add_argument('--trials', type=int, default=20, help='trials per target (default 20)')
    ap.add_argument('--target', choices=('plant', 'bridge', 'both'), default='both')
    ap.add_argument('--tree', default=None, help='another checkout to measure (default: this)')
    ap.add_argument(
        '--keep',
        default=None,
        metavar='DIR',
        help='keep the logs of each trial (bridge log, board wire log) in DIR (default: a '
        'temporary folder, removed)',
    )
    args = ap.parse_args(argv)
    root = os.path.abspath(args.tree or os.path.dirname(os.path.dirname(__file__)))
    sys.path.insert(0, os.path.join(root, 'test'))
    sys.path.insert(0, root)
    os.environ['PYTHONPATH'] = root + os.pathsep + os.environ.get('PYTHONPATH', '')
    os.chdir(root)
    targets = ('plant', 'bridge') if args.target == 'both' else (args.target,)
    results = {}
    if args.keep:
        os.makedirs(args.keep, exist_ok=True)
    with tempfile.TemporaryDirectory(dir=args.keep) as tmp_dir:
        tmp = os.path.abspath(args.keep) if args.keep else tmp_dir
        for target in targets:
            rows = []
            for i in range(args.trials):
                trial = plant_trial if target == 'plant' else bridge_trial
                r = trial(root, tmp, i)
                rows.append(r)
                print(f'{target} #{i + 1}: {json.dumps(r)}', flush=True)
            results[target] = summarize(rows)
    print()
    print(
        '| target | trials | rogue commands applied | rogue matched -> safe, median / max [s] '
        '| safe already at the kill | kill -> safe, median / max [s] '
        '| not safe while the rogue lived |'
    )
    print('|---|---|---|---|---|---|---|')

    def fmt(x):
        return '-' if x is None else f'{x:.3f}'

    for target, s in results.items():
        print(
            f"| {target} | {s['trials']} | {s['rogue_commands_applied_total']} | "
            f"{fmt(s['rogue_matched_to_safe_s_median'])} / "
            f"{fmt(s['rogue_matched_to_safe_s_max'])} | "
            f"{s['safe_already_at_kill']} | {fmt(s['kill_to_safe_s_median'])} / "
            f"{fmt(s['kill_to_safe_s_max'])} | {s['not_safe_while_rogue_lived']} |"
        )
    print(json.dumps({'lease_s': LEASE_S, 'results': results}))
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
