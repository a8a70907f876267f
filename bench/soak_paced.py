# SPDX-FileCopyrightText: 2026 nt_event_control maintainers
# SPDX-License-Identifier: Apache-2.0

"""
Paced soak of the three-process loop: trips, NaNs, stale episodes, memory (not a test).

    python bench/soak_paced.py [--minutes 10] [--rtf 0.05] [--install .colcon/install]
                               [--params-file config/pmsm.yaml] [--out out/soak]
                               [--warmup-sim-s 60] [--rss-out FILE]

Starts ``plant``, ``observer`` and ``controller`` as three OS processes (``python -m
nt_event_control.nodes.<x>_node`` from this tree, or the installed executables with
``--install``) in paced mode at ``--rtf`` simulated seconds per wall second, on a private DDS
domain, for ``--minutes`` of wall time (the plant's ``duration_s`` is set to match).  The
scenario repeats the paper's events under load: speed steps 500 <-> 1500 rpm every 8 s and the
0.5 N m load on and off (``--scenario paper`` runs config/pmsm.yaml's own 12 s schedule).

A witness in this process subscribes to ``u_q_command`` and ``joint_states``; it counts the
commands, the non-finite ones and those beyond V_dc / sqrt(3), and the largest measured |i_q|.
Every ``--sample-s`` it reads each child's resident memory (VmRSS).  At the end the observer
and controller are stopped with SIGINT and their summary lines are parsed: trips (the plant),
stale-estimate episodes and samples, rejections, resyncs and restarts (the controller, the
observer).  The last line is one JSON object with every figure.  Run it inside
a private network namespace (``unshare -n``).

Memory: each RSS sample is taken with the simulated time the plant has reached (the stamp of the
last ``joint_states`` the witness saw).  Per node the result gives the RSS at the first sample and
at the end, and the slope in MB per simulated hour: the least-squares line through the samples
after ``--warmup-sim-s`` of simulated time (imports, compiled-kernel loading and the DDS queues
filling are not growth).  ``--rss-out`` writes every sample as JSON.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import random
import re
import signal
import subprocess
import sys
import tempfile
import time


ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, ROOT)
DOMAIN = random.randint(100, 200)
os.environ['ROS_DOMAIN_ID'] = str(DOMAIN)
os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')

from nt_event_control.core.build import pmsm_parameters  # noqa: E402
from nt_event_control.core.params import read_params_file  # noqa: E402
from nt_event_control.core.params import resolve  # noqa: E402
from nt_event_control.nodes.contract import QOS_COMMAND  # noqa: E402
from nt_event_control.nodes.contract import QOS_MEASUREMENT  # noqa: E402
from nt_event_control.nodes.runner import make_executor  # noqa: E402
import rclpy  # noqa: E402
from sensor_msgs.msg import JointState  # noqa: E402
from std_msgs.msg import Float64MultiArray  # noqa: E402


NODES = ('plant', 'observer', 'controller')
# speed steps every 8 s, the 0.5 N m load on at 2 s into every 8 s, off 5 s later
PERIOD_S = 8.0


def scenario_args(duration_s: float) -> list:
    """-p arguments of the repeating scenario over ``duration_s``."""
    n = int(math.ceil(duration_s / PERIOD_S)) + 1
    ref_t = [PERIOD_S * i for i in range(n)]
    ref_v = [500.0 if i % 2 == 0 else 1500.0 for i in range(n)]
    load_t, load_v = [0.0], [0.0]
    for i in range(n):
        load_t += [PERIOD_S * i + 2.0, PERIOD_S * i + 7.0]
        load_v += [0.5, 0.0]

    def floats(v):
        return '[' + ','.join(repr(float(x)) for x in v) + ']'

    return [
        '-p', f'controller:reference_times_s:={floats(ref_t)}',
        '-p', f'controller:reference_speed_rpm:={floats(ref_v)}',
        '-p', f'plant:load_times_s:={floats(load_t)}',
        '-p', f'plant:load_torque_nm:={floats(load_v)}',
    ]  # fmt: skip


def rss_mb(pid: int) -> float:
    try:
        with open(f'/proc/{pid}/status') as fh:
            for line in fh:
                if line.startswith('VmRSS:'):
                    return int(line.split()[1]) / 1024.0
    except OSError:
        pass
    return math.nan


class Witness:
    """Counts what reaches u_q_command and joint_states, in this process."""

    def __init__(self, v_limit: float):
        self.v_limit = v_limit
        self.commands = self.non_finite = self.beyond_limit = 0
        self.samples = 0
        self.last_stamp_s = 0.0  # simulated time of the last joint_states seen
        self.max_abs_i_q = 0.0
        self.context = rclpy.Context()
        rclpy.init(args=['witness'], context=self.context, domain_id=DOMAIN)
        self.node = rclpy.create_node('soak_witness', context=self.context)
        self.node.create_subscription(
            Float64MultiArray, 'u_q_command', self._on_command, QOS_COMMAND
        )
        self.node.create_subscription(JointState, 'joint_states', self._on_meas, QOS_MEASUREMENT)
        self.ex = make_executor(context=self.context)
        self.ex.add_node(self.node)

    def _on_command(self, msg) -> None:
        self.commands += 1
        u = msg.data[0] if len(msg.data) else math.nan
        if not math.isfinite(u):
            self.non_finite += 1
        elif abs(u) > self.v_limit:
            self.beyond_limit += 1

    def _on_meas(self, msg) -> None:
        self.samples += 1
        st = msg.header.stamp
        self.last_stamp_s = st.sec + st.nanosec * 1e-9
        if len(msg.effort):
            self.max_abs_i_q = max(self.max_abs_i_q, abs(msg.effort[0]))

    def spin_for(self, seconds: float) -> None:
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            self.ex.spin_once(timeout_sec=0.05)

    def close(self) -> None:
        self.ex.shutdown()
        self.node.destroy_node()
        rclpy.try_shutdown(context=self.context)


def summary(text: str, who: str) -> dict:
    """Return the key=value pairs of a node's summary line (numbers as numbers)."""
    m = re.search(rf'{who} summary: (.*)', text)
    if not m:
        return {}
    out = {}
    for item in re.split(r', (?=[a-z_]+=)', m.group(1).split(', rejected:')[0]):
        if '=' in item:
            k, v = item.split('=', 1)
            v = v.split(' ')[0]
            try:
                out[k] = int(v)
            except ValueError:
                try:
                    out[k] = float(v)
                except ValueError:
                    out[k] = v
    rej = re.search(rf'{who} summary: .*rejected: (.*)', text)
    if rej:
        out['rejected'] = rej.group(1).strip()
    return out


def rss_slope(samples: list, warmup_sim_s: float) -> dict:
    """
    Start, end and growth of one node's RSS; ``samples`` are (wall_s, sim_s, rss_mb).

    The slope is the least-squares line of RSS against simulated time over the samples taken
    after ``warmup_sim_s``, in MB per simulated hour (None with fewer than 3 such samples).
    """
    good = [s for s in samples if math.isfinite(s[2])]
    if not good:
        return {'start_mb': None, 'end_mb': None, 'slope_mb_per_sim_h': None}
    after = [s for s in good if s[1] >= warmup_sim_s]
    out = {
        'start_mb': round(good[0][2], 2),
        'after_warmup_mb': round(after[0][2], 2) if after else None,
        'end_mb': round(good[-1][2], 2),
        'max_mb': round(max(s[2] for s in good), 2),
        'samples_after_warmup': len(after),
        'slope_mb_per_sim_h': None,
    }
    if len(after) >= 3:
        x = [s[1] for s in after]
        y = [s[2] for s in after]
        mx, my = sum(x) / len(x), sum(y) / len(y)
        sxx = sum((a - mx) ** 2 for a in x)
        if sxx > 0:
            slope = sum((a - mx) * (b - my) for a, b in zip(x, y)) / sxx  # MB per simulated s
            out['slope_mb_per_sim_h'] = round(slope * 3600.0, 3)
            out['sim_s_fitted'] = [round(x[0], 1), round(x[-1], 1)]
    return out


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split('\n\n')[1])
    ap.add_argument('--minutes', type=float, default=10.0, help='wall time of the run [min]')
    ap.add_argument('--rtf', type=float, default=0.05, help='real-time factor (paced)')
    ap.add_argument('--params-file', default=os.path.join(ROOT, 'config', 'pmsm.yaml'))
    ap.add_argument('--install', help='colcon install base: run the installed executables')
    ap.add_argument('--scenario', choices=('repeat', 'paper'), default='repeat')
    ap.add_argument('--sample-s', type=float, default=10.0, help='RSS sampling period [s]')
    ap.add_argument('--out', help='directory for the node logs (default: a temporary one)')
    ap.add_argument('--set', action='append', default=[], help='extra -p NAME:=VALUE')
    ap.add_argument(
        '--warmup-sim-s',
        type=float,
        default=60.0,
        help='simulated seconds left out of the RSS slope (start-up) [s]',
    )
    ap.add_argument('--rss-out', help='write every RSS sample (wall s, simulated s, MB) as JSON')
    args = ap.parse_args()

    params = resolve(read_params_file(args.params_file))
    v_limit = pmsm_parameters(params).voltage_limit_v
    duration = args.minutes * 60.0 * args.rtf
    workdir = args.out or tempfile.mkdtemp(prefix='soak_')
    os.makedirs(workdir, exist_ok=True)
    ros = ['--ros-args', '--params-file', args.params_file]
    ros += ['-p', 'time_mode:=paced', '-p', f'duration_s:={duration!r}']
    ros += ['-p', f'plant:real_time_factor:={args.rtf!r}', '-p', 'plant:lockstep_peers:=3']
    if args.scenario == 'repeat':
        ros += scenario_args(duration)
    for s in args.set:
        ros += ['-p', s]
    env = dict(os.environ, PYTHONUNBUFFERED='1', ROS_LOG_DIR=workdir)
    env['PYTHONPATH'] = os.pathsep.join([ROOT] + [p for p in [env.get('PYTHONPATH')] if p])
    procs = {}
    witness = Witness(v_limit)
    t0 = time.monotonic()
    for name in ('observer', 'controller', 'plant'):
        if args.install:
            argv = [
                os.path.join(args.install, 'nt_event_control', 'lib', 'nt_event_control', name)
            ]
        else:
            argv = [sys.executable, '-m', f'nt_event_control.nodes.{name}_node']
        out = open(os.path.join(workdir, f'{name}.log'), 'wb')
        procs[name] = (subprocess.Popen(argv + ros, env=env, stdout=out, stderr=out), out)
    rss = {n: [] for n in NODES}
    print(
        f'soak: {args.minutes:g} min at rtf {args.rtf:g} = {duration:g} s simulated '
        f'({args.scenario}), logs in {workdir}',
        flush=True,
    )
    deadline = t0 + args.minutes * 60.0 + 300.0  # start-up and the drain
    next_sample = time.monotonic() + args.sample_s
    while procs['plant'][0].poll() is None and time.monotonic() < deadline:
        witness.spin_for(0.5)
        if time.monotonic() >= next_sample:
            next_sample += args.sample_s
            now = round(time.monotonic() - t0, 1)
            for n in NODES:
                rss[n].append((now, witness.last_stamp_s, rss_mb(procs[n][0].pid)))
            print(
                f'  {now:6.0f} s wall, {witness.last_stamp_s:7.1f} s simulated: samples seen '
                f'{witness.samples}, commands {witness.commands}, max |i_q| '
                f'{witness.max_abs_i_q:.2f} A, RSS '
                + ' '.join(f'{n} {rss[n][-1][2]:.1f} MB' for n in NODES),
                flush=True,
            )
    witness.spin_for(2.0)
    for n in ('observer', 'controller', 'plant'):
        p = procs[n][0]
        if p.poll() is None:
            p.send_signal(signal.SIGINT)
    for n in NODES:
        p, out = procs[n]
        try:
            p.wait(timeout=60)
        except subprocess.TimeoutExpired:
            p.kill()
            p.wait()
        out.close()
    wall = time.monotonic() - t0
    witness.close()
    logs = {n: open(os.path.join(workdir, f'{n}.log'), errors='replace').read() for n in NODES}
    plant, obs, ctrl = (summary(logs[n], n) for n in NODES)
    result = {
        'minutes': args.minutes,
        'rtf': args.rtf,
        'simulated_s': duration,
        'wall_s': round(wall, 1),
        'scenario': args.scenario,
        'plant': plant,
        'observer': obs,
        'controller': ctrl,
        'witness': {
            'samples_seen': witness.samples,
            'commands': witness.commands,
            'non_finite_commands': witness.non_finite,
            'commands_beyond_limit': witness.beyond_limit,
            'max_abs_i_q_a': round(witness.max_abs_i_q, 2),
        },
        'rss_mb': {n: rss_slope(v, args.warmup_sim_s) for n, v in rss.items()},
        'simulated_s_reached': witness.last_stamp_s,
        'exit_codes': {n: procs[n][0].returncode for n in NODES},
    }
    tripped = plant.get('tripped')
    print(
        f"trips: {plant.get('overcurrent_trips')} (tripped={tripped}), NaN commands: "
        f'{witness.non_finite}, beyond the limit: {witness.beyond_limit}, stale episodes: '
        f"{ctrl.get('stale_episodes')} ({ctrl.get('stale_estimate_samples')} samples), max |i_q| "
        f"{witness.max_abs_i_q:.2f} A, lag median/max {plant.get('controller_lag_samples_median')}"
        f"/{plant.get('controller_lag_samples_max')} samples",
        flush=True,
    )
    for n in NODES:
        r = result['rss_mb'][n]
        print(
            f"RSS {n}: start {r['start_mb']} MB, end {r['end_mb']} MB, slope "
            f"{r['slope_mb_per_sim_h']} MB per simulated hour (after {args.warmup_sim_s:g} s)",
            flush=True,
        )
    if args.rss_out:
        with open(args.rss_out, 'w') as fh:
            json.dump({'result': result, 'samples': rss}, fh)
    print(json.dumps(result))
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
