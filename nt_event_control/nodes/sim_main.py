# SPDX-FileCopyrightText: 2026 nt_event_control maintainers
# SPDX-License-Identifier: Apache-2.0

r"""
The main job: the Sec. 6 PMSM scenario through the three nodes in one process, lockstep.

    sim [--params-file FILE] [--out DIR] [--duration S] [--record BAG]
        [--ros-args -p controller:m:=0.4]
    python -m nt_event_control.nodes.sim_main ...   (the same, from a source checkout)

Without a parameters file it runs the shipped ``config/pmsm.yaml`` (installed:
``$(ros2 pkg prefix --share nt_event_control)/config/pmsm.yaml``) and says so.

Creates plant, observer and controller nodes plus an independent counter of
``u_q_command`` messages, spins them with one EventsExecutor until the plant has
simulated ``duration_s``, prints a summary (samples, triggers, messages seen,
share of periodic updates saved, speed dip, recovery time) and writes plots.
``--record BAG`` also writes the run as a rosbag2 folder with MCAP, as the ``recorder`` does
(the loop topics, ``controller/controller_state`` and ``/diagnostics``).
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time

import numpy as np
import rclpy
from rclpy.task import Future
from std_msgs.msg import Float64MultiArray

from .contract import QOS_COMMAND
from .contract import TOPIC_COMMAND
from .contract import TOPIC_DECIDED
from .history import RECORD_ALL_ARGS
from .parameters import params_file_arguments
from .parameters import StartupError
from .runner import make_executor
from .wire import command_layout
from .wire import raw_callback
from ..core.metrics import summarize
from ..core.reference import rad_s_to_rpm
from ..core.simulator import Trace


class CommandCounter:
    """An independent subscriber that counts actuation messages (raw, as the plant takes them)."""

    def __init__(self, node):
        self.count = 0
        self.values = []
        node.create_subscription(
            Float64MultiArray,
            TOPIC_COMMAND,
            raw_callback(command_layout(), self._cb, node.get_logger()),
            QOS_COMMAND,
            raw=True,
        )

    def _cb(self, msg):
        self.count += 1
        self.values.append(msg.data[0] if len(msg.data) else float('nan'))


def build_nodes(ros_args=None, context=None):
    """(plant, observer, controller, counter_node, counter) with the given --ros-args."""
    from .controller_node import ControllerNode
    from .observer_node import ObserverNode
    from .plant_node import PlantNode

    kw = {'context': context} if context is not None else {}
    plant = PlantNode(**kw)
    observer = ObserverNode(**kw)
    controller = ControllerNode(**kw)
    counter_node = rclpy.create_node('command_counter', **kw)
    counter = CommandCounter(counter_node)
    return plant, observer, controller, counter_node, counter


def recorder_settled(recorder, plant, controller) -> bool:
    """Return True once the recorder holds every decided, command and state message of the run."""
    from .recorder import TOPIC_CONTROLLER_STATE

    counts = recorder.bag.message_counts()
    decided = counts.get(recorder.resolve_topic_name(TOPIC_DECIDED), 0)
    commands = counts.get(recorder.resolve_topic_name(TOPIC_COMMAND), 0)
    states = counts.get(recorder.resolve_topic_name(TOPIC_CONTROLLER_STATE), 0)
    published = controller.state.published if controller.state is not None else 0
    return decided >= plant.k + 1 and commands >= controller.trigger_count and states >= published


# Once the loop runs, the executor dispatches callbacks in its own (C++) loop for this long
# before the progress, the timeout and the end are looked at: a return to Python per callback
# (spin_once) cost about 4.5 us of CPU per message.
SPIN_SLICE_S = 0.05


def run_lockstep(plant, nodes, progress=None, timeout_s=None, settled=None, settle_timeout_s=10.0):
    """
    Spin until the plant finishes; returns wall seconds from the first sample to the last.

    (The end is seen within ``SPIN_SLICE_S``, so the figure is that much long at most.)

    ``settled`` (optional): after the last sample, go on spinning until it returns True (at most
    ``settle_timeout_s``), e.g. until an independent counter has taken the last command, so that
    counts are compared after the messages have arrived, however long that takes.
    """
    ex = make_executor(context=plant.context)
    for n in nodes:
        ex.add_node(n)
    t0 = time.perf_counter()
    t_first = None
    last_report = 0
    never = Future()  # spin in the executor's own loop, back here every SPIN_SLICE_S
    try:
        while not plant.finished:
            if t_first is None:
                if plant.k > 0:
                    t_first = time.perf_counter()
                ex.spin_once(timeout_sec=0.5)  # one callback at a time until the first sample
            else:
                ex.spin_until_future_complete(never, timeout_sec=SPIN_SLICE_S)
            if progress is not None and plant.k - last_report >= 2000:
                progress(plant.k - last_report)
                last_report = plant.k
            if timeout_s is not None and time.perf_counter() - t0 > timeout_s:
                raise TimeoutError(
                    f'lockstep run did not finish in {timeout_s} s (plant at sample {plant.k})'
                )
        t_last = time.perf_counter()
        end = t_last + settle_timeout_s
        while settled is not None and not settled() and time.perf_counter() < end:
            ex.spin_once(timeout_sec=0.05)
    finally:
        ex.shutdown()
    if progress is not None:
        progress(plant.k - last_report)
    return t_last - (t_first if t_first is not None else t0)


def assemble_trace(plant, controller) -> Trace:
    """Return a :class:`Trace` (as the offline simulator returns) from what the nodes recorded."""
    fs = plant.fs
    n = len(plant.record['speed'])
    t = np.arange(n) / fs
    fired = np.zeros(n, dtype=bool)
    u = np.empty(n)
    held = 0.0
    it = iter(controller.decisions)
    nxt = next(it, None)
    for k in range(n):
        if nxt is not None and nxt[0] == k:
            held = nxt[1]
            fired[k] = True
            nxt = next(it, None)
        u[k] = held
    speed = np.asarray(plant.record['speed'])
    wref = np.array([controller.ref.exo(tk)[0] for tk in t])
    x1 = wref - speed
    meta = {
        'model': 'pmsm',
        'controller_type': 'nonrecursive',
        'dt': 1.0 / fs,
        'reference_changes_s': controller.ref.change_times,
        'trigger_count': controller.trigger_count,
        'estimate_labels': [],
        'actuation_unit': 'V',
        'output_unit': 'rad/s',
        'load_changes_s': plant.plant.load_schedule.change_times(),
        'voltage_clipped_samples': plant.plant.voltage_clipped,
    }
    signals = {
        'speed_rpm': rad_s_to_rpm(speed),
        'speed_ref_rpm': rad_s_to_rpm(wref),
        'i_q_a': np.asarray(plant.record['i_q']),
        'u_q_applied_v': np.asarray(plant.record['u_applied']),
        'load_torque_nm': np.asarray(plant.record['load']),
    }
    nanx = np.full((n, 2), np.nan)
    return Trace(
        t,
        x1,
        np.zeros(n),
        np.column_stack([x1, np.full(n, np.nan)]),
        nanx,
        np.zeros((n, 0)),
        np.full(n, np.nan),
        u,
        fired,
        np.zeros(n, dtype=bool),
        signals,
        meta,
    )


def main(argv=None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    ros_args = []
    if '--ros-args' in argv:
        i = argv.index('--ros-args')
        argv, ros_args = argv[:i], argv[i:]
    ap = argparse.ArgumentParser(prog='sim', description=__doc__.split('\n\n')[0])
    ap.add_argument(
        '--params-file',
        help='shortcut for --ros-args --params-file FILE (default: the shipped pmsm.yaml)',
    )
    ap.add_argument('--out', default='out/sim', help='directory for plots and summary.json')
    ap.add_argument('--duration', type=float, help='override duration_s')
    ap.add_argument('--no-progress', action='store_true')
    ap.add_argument(
        '--record',
        metavar='BAG',
        help='also record the run as a rosbag2 folder with MCAP (the folder must not exist)',
    )
    args = ap.parse_args(argv)
    if args.record is not None:
        from ..recording import check_new_bag_path
        from ..recording import RecordingError

        try:
            check_new_bag_path(args.record)  # before anything is built or written
        except RecordingError as err:
            print(f'error: {err}', file=sys.stderr)
            return 2
    if args.params_file:
        ros_args = ['--ros-args', '--params-file', args.params_file] + ros_args[1:]
    if args.duration is not None:
        if not ros_args:
            ros_args = ['--ros-args']
        ros_args += ['-p', f'duration_s:={args.duration!r}']
    # the summary and the plots come from the plant's record and the controller's decisions:
    # this finite, in-process run keeps all of them (a node from ros2 run keeps none)
    ros_args = (ros_args or ['--ros-args']) + list(RECORD_ALL_ARGS)
    try:
        sim_args, note = params_file_arguments(['sim'] + ros_args, 'pmsm.yaml')
    except StartupError as err:
        print(f'error: {err}', file=sys.stderr)
        return 2
    if note:
        print(note, file=sys.stderr)
    rclpy.init(args=sim_args)
    try:
        try:
            plant, observer, controller, counter_node, counter = build_nodes()
            recorder = None
            if args.record is not None:
                from .recorder import RecorderNode

                recorder = RecorderNode(path=args.record)
        except StartupError as err:
            print(f'error: {err}', file=sys.stderr)
            return 2
        from .realtime import apply_to_nodes

        apply_to_nodes([plant, observer, controller])  # the process's real-time options, if any
        bar = None
        if not args.no_progress:
            from tqdm import tqdm

            bar = tqdm(
                total=plant.n_samples,
                unit='sample',
                unit_scale=True,
                file=sys.stderr,
                mininterval=0.5,
                desc='lockstep',
            )
        nodes = [plant, observer, controller, counter_node] + ([recorder] if recorder else [])
        try:
            wall = run_lockstep(
                plant,
                nodes,
                bar.update if bar else None,
                settled=lambda: (
                    counter.count >= controller.trigger_count
                    and (recorder is None or recorder_settled(recorder, plant, controller))
                ),
            )
        finally:
            recording = recorder.close() if recorder else None
        if bar:
            bar.close()
        trace = assemble_trace(plant, controller)
        p = controller.params
        m = summarize(trace, p['metrics_transient_s'], p['metrics_recovery_band_rpm'])
        summary = {
            'samples': plant.k + 1,
            'triggers': controller.trigger_count,
            'commands_received_by_plant': plant.commands_received,
            'commands_seen_by_counter': counter.count,
            'updates_saved_share': 1.0 - controller.trigger_count / (plant.k + 1),
            'speed_dip_rpm': m['speed_dip_rpm'],
            'recovery_time_s': m['recovery_time_s'],
            'speed_error_rms_rpm': m['speed_error_rms_rpm'],
            'wall_s': wall,
            'real_time_factor': (plant.k / plant.fs) / wall,
            'm_v': p['m'],
            'm_bar_v': p['m_bar'],
            # the lockstep handshake's repeats (doc/ros_interface.md): a recording holds
            # each re-offered joint_states, the estimates sent again and the decided sent again
            'reoffers': {
                'plant': plant.reoffers,
                'observer': observer.reoffers,
                'controller_decided_again': controller.decided_again,
            },
        }
        if recording is not None:
            summary['recording'] = recording
            summary['commands_in_recording'] = recording['messages_per_topic'][
                recorder.resolve_topic_name(TOPIC_COMMAND)
            ]
        os.makedirs(args.out, exist_ok=True)
        from ..plots import plot_pmsm_runs

        label = 'm = {:g} V (ROS lockstep)'.format(p['m'])
        paths = plot_pmsm_runs({label: trace}, args.out, prefix='sim')
        with open(os.path.join(args.out, 'summary.json'), 'w') as fh:
            json.dump(summary, fh, indent=2)
        print(
            'samples {samples}, triggers {triggers} (plant received {commands_received_by_plant}, '
            'counter saw {commands_seen_by_counter}), periodic updates saved {saved:.2f} %'.format(
                saved=100 * summary['updates_saved_share'], **summary
            )
        )
        dip = summary['speed_dip_rpm']
        rec = summary['recovery_time_s']
        dip_text = 'no load step in the run' if dip is None else f'{dip:.1f} rpm'
        rec_text = (
            'n/a' if dip is None else ('not within band' if rec is None else f'{rec * 1e3:.1f} ms')
        )
        print(
            f'speed dip after the load step {dip_text}, recovery {rec_text}; '
            'wall {:.1f} s, real-time factor {:.3f}'.format(wall, summary['real_time_factor'])
        )
        print('plots: ' + ', '.join(paths))
        if recording is not None:
            print(
                f"recording {recording['path']}: {recording['size_mb']:.1f} MB, messages "
                + ', '.join(f'{t} {n}' for t, n in recording['messages_per_topic'].items())
            )
        print(json.dumps(summary))
        ok = (
            summary['triggers']
            == summary['commands_received_by_plant']
            == summary['commands_seen_by_counter']
            == summary.get('commands_in_recording', summary['triggers'])
        )
        return 0 if ok else 1
    finally:
        rclpy.try_shutdown()


if __name__ == '__main__':
    raise SystemExit(main())
