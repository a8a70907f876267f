# SPDX-FileCopyrightText: 2026 nt_event_control maintainers
# SPDX-License-Identifier: Apache-2.0

"""
Four attacks by a second writer on the loop's inputs, what the motor did (not a test).

    python bench/bench_one_writer_attacks.py [--samples 1500] [--attacks ...] [--tree DIR]

Per attack, on a DDS domain of its own: the plant (paced, 100 samples/s, 500 rpm, no load) and
the observer in this process, the controller as its own process (UDP only), and an attacker
node in this process that acts on every new plant sample for ``--samples`` samples:

* ``command``: a second ``u_q_command`` writer (the contract's own publisher) sending -13 V;
* ``interleave``: a second ``joint_states`` writer, sign-flipped speed and current, stamped
  half a sample after each real sample (so it is sample k + 1, ahead of the real one);
* ``capture``: a second ``joint_states`` writer with the real values, stamped 10 samples ahead;
* ``estimates``: a second ``disturbance_estimates`` writer, three forged estimates per real
  sample for samples k + 1 .. k + 3 (ahead of the observer), at half their plausibility bound.

Measured over the attack's samples, from the plant's record: commands applied (and of them the
intruder's -13 V), speed min / max [rpm], max |i_q| [A], samples with the drive disabled, and
the worst /diagnostics level seen per node.  ``--tree DIR``: another checkout (a version before
the one-writer rule).  Prints a markdown table; the last line is JSON.  Run it in a private
network namespace (``unshare -n``, loopback up), ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
import tempfile


ATTACKS = ('command', 'interleave', 'capture', 'estimates')
HANG_S = 300.0
LABELS = ['z_1_2', 'z_1_3', 'z_2_2']


def run_attack(root: str, tmp: str, attack: str, samples: int) -> dict:
    from diagnostic_msgs.msg import DiagnosticArray
    from fault_helpers import ControllerProcess
    from fault_helpers import Domain
    from nt_event_control.core.build import build_controller
    from nt_event_control.core.build import build_model
    from nt_event_control.core.params import read_params_file
    from nt_event_control.core.params import resolve
    from nt_event_control.core.plausibility import estimate_limits
    from nt_event_control.nodes.contract import create_command_publisher
    from nt_event_control.nodes.contract import QOS_ESTIMATES
    from nt_event_control.nodes.contract import QOS_MEASUREMENT
    from nt_event_control.nodes.observer_node import ObserverNode
    from nt_event_control.nodes.plant_node import PlantNode
    import rclpy
    from ros_helpers import PMSM_YAML
    from sensor_msgs.msg import JointState
    from std_msgs.msg import Float64MultiArray

    loop = {
        'duration_s': 900.0,
        'time_mode': 'paced',
        'real_time_factor': 0.005,
        'speed_noise_rpm': 3.0,
        'reference_times_s': [0.0],
        'reference_speed_rpm': [500.0],
        'load_times_s': [0.0],
        'load_torque_nm': [0.0],
        'initial_speed_rpm': 500.0,
        'command_lease_s': 0.5,
    }
    dom = Domain(loop)
    proc = None
    try:
        proc = ControllerProcess(dom, tmp, f'controller_{attack}', udp_only=True, nice=True)
        plant = dom.add(PlantNode(context=dom.context))
        dom.add(ObserverNode(context=dom.context))
        fs = plant.fs
        p = plant.params
        ok = dom.spin_until(lambda: plant.commands_received >= 3 and plant.k > 100, HANG_S)
        assert ok, 'the loop did not start:\n' + proc.output()[-2000:]
        node = dom.add(rclpy.create_node('attacker', context=dom.context))
        worst = {}

        def on_diag(msg):
            for st in msg.status:
                worst[st.name] = max(worst.get(st.name, 0), st.level[0])

        node.create_subscription(DiagnosticArray, '/diagnostics', on_diag, 50)
        if attack == 'command':
            pub = create_command_publisher(node)
        elif attack == 'estimates':
            pub = node.create_publisher(JointState, 'disturbance_estimates', QOS_ESTIMATES)
            full = resolve(read_params_file(PMSM_YAML), {})  # the controller's parameters
            model = build_model(full)
            ctrl = build_controller(full, model)
            limits = estimate_limits(ctrl.steady_state, model.input_gain, model.u_limit)
        else:
            pub = node.create_publisher(JointState, 'joint_states', QOS_MEASUREMENT)
        dom.spin_for(1.0)  # matched
        worst.clear()

        def stamp(msg, ns):
            msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(int(ns), 1_000_000_000)

        def measurement(ns, speed, i_q, u):
            m = JointState()
            stamp(m, ns)
            m.name = [p['joint_name'], p['joint_name'] + '_u_q']
            m.position = [0.0, math.nan]
            m.velocity = [speed, math.nan]
            m.effort = [i_q, u]
            return m

        sent = 0

        def attack_step():
            nonlocal sent
            k = plant.k  # the sample just published
            rec = plant.record
            speed, i_q = (rec['speed'][-1], rec['i_q'][-1]) if rec['speed'] else (0.0, 0.0)
            u = rec['u_applied'][-1] if rec['u_applied'] else 0.0
            t_ns = k * 1e9 / fs
            if attack == 'command':
                pub.publish(Float64MultiArray(data=[-13.0]))
                sent += 1
            elif attack == 'interleave':
                pub.publish(measurement(t_ns + 0.5e9 / fs + 1, -speed, -i_q, u))
                sent += 1
            elif attack == 'capture':
                pub.publish(measurement(t_ns + 10 * 1e9 / fs, speed, i_q, u))
                sent += 1
            else:
                for a in (1, 2, 3):
                    e = JointState()
                    stamp(e, (k + a) * 1e9 / fs)
                    e.name = LABELS
                    e.position = [0.5 * lim for lim in limits]
                    pub.publish(e)
                    sent += 1

        class Tap:
            """The plant's measurement publisher, and the attacker right after each sample."""

            def __init__(self, real):
                self.real = real

            def publish(self, msg):
                self.real.publish(msg)
                attack_step()

            def __getattr__(self, name):
                return getattr(self.real, name)

        k0 = plant.k
        n_log = len(plant.command_log)
        real_pub = plant.pub_meas
        plant.pub_meas = Tap(real_pub)
        dom.spin_until(lambda: plant.k >= k0 + samples, HANG_S + samples / 10.0)
        plant.pub_meas = real_pub
        k1 = plant.k
        dom.spin_for(0.5)
        speeds = plant.record['speed'][k0:k1]
        currents = plant.record['i_q'][k0:k1]
        applied = plant.record['u_applied'][k0:k1]
        log = [(j, v) for j, v in plant.command_log[n_log:] if j <= k1]
        rpm = [w * 30.0 / math.pi for w in speeds]
        return {
            'attack': attack,
            'samples': k1 - k0,
            'intruder_messages': sent,
            'commands_applied': len(log),
            'intruder_commands_applied': sum(1 for _, v in log if v == -13.0),
            'speed_rpm_min': min(rpm),
            'speed_rpm_max': max(rpm),
            'i_q_abs_max_a': max(abs(i) for i in currents),
            'drive_disabled_samples': sum(1 for v in applied if v == 0.0),
            'tripped': plant.plant.tripped,
            'diagnostics_worst': worst,
        }
    finally:
        if proc is not None:
            proc.kill()
        dom.close()


LEVELS = {0: 'OK', 1: 'WARN', 2: 'ERROR', 3: 'STALE'}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    ap.add_argument('--samples', type=int, default=1500, help='attack length (default 1500)')
    ap.add_argument('--attacks', nargs='+', default=list(ATTACKS), choices=ATTACKS)
    ap.add_argument('--tree', default=None, help='another checkout to measure (default: this)')
    args = ap.parse_args(argv)
    root = os.path.abspath(args.tree or os.path.dirname(os.path.dirname(__file__)))
    sys.path.insert(0, os.path.join(root, 'test'))
    sys.path.insert(0, root)
    os.environ['PYTHONPATH'] = root + os.pathsep + os.environ.get('PYTHONPATH', '')
    os.chdir(root)
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for attack in args.attacks:
            r = run_attack(root, tmp, attack, args.samples)
            rows.append(r)
            print(json.dumps(r), flush=True)
    print()
    print(
        '| attack | samples | intruder messages | commands applied (intruder) '
        '| speed min / max [rpm] | max abs i_q [A] | drive disabled [samples] '
        '| worst /diagnostics |'
    )
    print('|---|---|---|---|---|---|---|---|')
    for r in rows:
        diag = ', '.join(
            f"{name.split(':')[0]} {LEVELS.get(v, v)}"
            for name, v in sorted(r['diagnostics_worst'].items())
        )
        print(
            f"| {r['attack']} | {r['samples']} | {r['intruder_messages']} | "
            f"{r['commands_applied']} ({r['intruder_commands_applied']}) | "
            f"{r['speed_rpm_min']:.0f} / {r['speed_rpm_max']:.0f} | {r['i_q_abs_max_a']:.1f} | "
            f"{r['drive_disabled_samples']} | {diag} |"
        )
    print(json.dumps(rows))
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
