# SPDX-FileCopyrightText: 2026 nt_event_control maintainers
# SPDX-License-Identifier: Apache-2.0

"""
The SimpleFOC bridge in the closed loop, over a real serial path.

Three OS processes plus this one:

* the simulated SimpleFOC board (``python -m nt_event_control.simplefoc.sim_device``) on the
  far end of a pseudo-terminal, running the project's PMSM model at a 20 kHz loop on its
  own clock and printing monitoring lines every 10 loop calls (2 kHz);
* the ``bridge`` node, which talks to the pty's device path as it would to /dev/ttyACM0;
* observer and controller nodes in this process (unchanged), plus recorders.

One run: speed step 500 -> 1200 rpm at 1 s and a 0.09 N m load (within the motor's ratings) from
2 s to 2.9 s; at 3 s the board is unplugged (pty closed), commands are injected while it is
gone, and it is plugged back 1 s later.  Checked: tracking and load rejection, target commands on
the wire = triggers, nothing written while disconnected, recovery after the replug.  The stamps
are on ROS time and only go forward: the reconnect is a gap in them (more than 0.1 s), the
reference schedule goes on (1200 rpm after the replug) and the trigger count does not restart.

Judged on the sample timeline, not on wall time: the board runs with its test gate
(:mod:`nt_event_control.simplefoc.sim.board`), fed with the controller's ``lockstep/decided``,
so it never prints sample j before the controller has decided on sample j - 4 and its targets
have arrived.  When the host keeps up (sample -> command well under 2 ms) the gate never holds
and the loop runs in real time; when it does not (a loaded machine, CPU steal), the board's clock
waits instead of running ahead.  Either way the actuation delay is at most 4 samples (2 ms), so
the tracking verdict is the control's, not the machine's; the real-time latency is a figure
(printed here, measured by bench/bench_bridge.py), never a verdict.
"""

import contextlib
import json
import math
import os
import re
import signal
import subprocess
import sys
import time

from bridge_helpers import at_loop_priority  # noqa: F401 (autouse fixture)
from bridge_helpers import board_process
from bridge_helpers import bridge_process
from bridge_helpers import loop_priority
from conftest import CONFIG
from nt_event_control.nodes.contract import QOS_COMMAND
from nt_event_control.nodes.contract import QOS_DECIDED
from nt_event_control.nodes.contract import QOS_MEASUREMENT
from nt_event_control.nodes.contract import sample_index
from nt_event_control.nodes.contract import stamp_to_ns
from nt_event_control.nodes.contract import TOPIC_DECIDED
from nt_event_control.nodes.controller_node import ControllerNode
from nt_event_control.nodes.observer_node import ObserverNode
from nt_event_control.nodes.runner import make_executor
from nt_event_control.simplefoc.protocol import CommanderConfig
import pytest
import rclpy
from ros_helpers import RosContext
from ros_helpers import uses_shared_memory
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray
from std_msgs.msg import UInt64MultiArray


# The simulated board keeps the firmware's 2 kHz loop in Python, and the bridge refuses a board
# whose line rate is off (as it must on hardware): under the coverage tracer the board fell to
# 700-850 lines/s. These run in the pass without it.
pytestmark = pytest.mark.realtime


SIMPLEFOC_YAML = os.path.join(CONFIG, 'simplefoc.yaml')
RPM = 60.0 / (2.0 * math.pi)
LOOP_RATE_HZ = 20000.0
REFERENCE = {'reference_times_s': [0.0, 1.0], 'reference_speed_rpm': [500.0, 1200.0]}
# The load goes off again before the unplug: while the bridge reconfigures after the replug the
# motor is disabled (it coasts) and a load would drive it backwards.
LOAD_SET = ['--set', 'load_times_s=[0.0, 2.0, 2.9]', '--set', 'load_torque_nm=[0.0, 0.09, 0.0]']
UNPLUG_AT_S = 3.0
UNPLUGGED_S = 1.0
# With the board's command watchdog an unplug is the board stopping by itself, a latched fault
# (test_board_watchdog_faults.py); the reconnect path below is that of a board without one.
NO_WATCHDOG = ['--sketch', 'watchdog_timeout_ms=null']
# The board's watchdog widened as the bridge's timeouts are: on a busy host the bridge's lines to
# the board came up to 140 ms apart at a load average of 7 (the sketch's default is 100 ms)
WIDE_WATCHDOG = ['--sketch', 'watchdog_timeout_ms=2000']
INJECTED = [
    0.777,
    -0.555,
    0.333,
]  # commands published while the board is gone: must never reach it


_is_target = (
    CommanderConfig().is_target_reply
)  # a target line as the board received it, e.g. "M2.500"


def _env():
    env = dict(os.environ)
    env['PYTHONUNBUFFERED'] = '1'
    return env


def _wait_line(proc, pattern, timeout_s):
    deadline = time.monotonic() + timeout_s
    rx = re.compile(pattern)
    while time.monotonic() < deadline:
        line = proc.stdout.readline()
        if not line:
            break
        if rx.search(line):
            return line
    raise AssertionError(f'no line matching {pattern!r} from the device within {timeout_s} s')


def _spin_until(executor, cond, timeout_s):
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        executor.spin_once(timeout_sec=0.01)
        if cond():
            return True
    return False


def _spin_for(executor, seconds):
    deadline = time.monotonic() + seconds
    while time.monotonic() < deadline:
        executor.spin_once(timeout_sec=0.01)


def _mean_speed_rpm(record, t0, t1, session):
    v = [w for (s, t, w) in record if s == session and t0 <= t < t1]
    assert v, f'no samples in [{t0}, {t1}) s of connection {session}'
    return sum(v) / len(v) * RPM


@contextlib.contextmanager
def _board(directory, sketch=WIDE_WATCHDOG):
    """Run the simulated board as a process: (process, link path, wire log path)."""
    os.makedirs(directory, exist_ok=True)
    link = os.path.join(directory, 'ttyACM0')
    wire_log = os.path.join(directory, 'wire.jsonl')
    proc = board_process(link, wire_log, '--loop-rate-hz', str(LOOP_RATE_HZ), *LOAD_SET, *sketch)
    try:
        yield proc, link, wire_log
    finally:
        if proc.poll() is None:
            proc.kill()
        proc.wait(60)


@pytest.fixture
def board(tmp_path):
    with _board(str(tmp_path)) as b:
        yield b


def _start_bridge(link, log_path, *extra, udp_only=False):
    log = open(log_path, 'w')
    proc = bridge_process(
        link,
        log,
        '-p',
        'bridge:reconnect_backoff_max_s:=0.4',
        '-p',
        'bridge:wait_for_subscribers:=3',  # observer, controller and the probe
        # The simulated board is a process on this busy machine, not firmware: starved, it
        # can leave a reply or a line waiting for more than the real-time defaults
        # (0.5 s, 0.1 s).  These tests are not about that (test_simplefoc_firmware.py is).
        '-p',
        'bridge:reply_timeout_s:=5.0',
        '-p',
        'bridge:sample_timeout_s:=30.0',
        # nor about the line-rate check (test_simplefoc_firmware.py keeps its 2 %)
        '-p',
        'bridge:rate_tolerance:=0.5',
        # the simulated board's load schedule starts at the first ME1: the configure's
        # current-sense pulse would start it before the loop does (doc/board_watchdog.md)
        '-p',
        'bridge:current_sense_test_a:=0.0',
        *extra,
        udp_only=udp_only,
    )
    return proc, log


def _stop_bridge(bridge, log):
    """
    SIGINT the bridge (it zeroes, disables and closes).

    Return its summary line as a dict.
    """
    if bridge.poll() is None:
        bridge.send_signal(signal.SIGINT)
    try:
        bridge.wait(120)  # a liveness bound: the safe stop waits reply_timeout_s for the ME0 echo
    except subprocess.TimeoutExpired:
        bridge.kill()  # never left running after the test
        bridge.wait(60)
        raise
    finally:
        log.close()
    text = open(log.name).read()
    found = re.search(r'bridge summary: (.*)', text)
    assert found, 'the bridge printed no summary:\n' + text[-3000:]
    assert 'Traceback' not in text and 'Exception' not in text, text[
        -3000:
    ]  # a clean stop on SIGINT
    return dict(kv.split('=', 1) for kv in found.group(1).split(', '))


def _wire_targets(wire_log):
    """Per connection: the target lines the board received after it was enabled, and all lines."""
    sessions = {}
    with open(wire_log) as fh:
        for raw in fh:
            rec = json.loads(raw)
            if 'rx' in rec:  # a received command line (other records are plug/unplug events)
                sessions.setdefault(rec['session'], []).append(rec['rx'])
    out = {}
    for s, lines in sessions.items():
        enabled_at = lines.index('ME1') if 'ME1' in lines else len(lines)
        after = lines[enabled_at:] + ['']
        # a zero target followed by ME0 is the bridge's safe stop or shutdown, not an actuation
        # message
        targets = [ln for ln, nxt in zip(after, after[1:]) if _is_target(ln) and nxt != 'ME0']
        out[s] = {'lines': lines, 'targets': targets}
    return out


def _unplug_scenario(directory):
    """
    Run the module docstring's scenario once.

    Return what it measured (asserts only that it ran).
    """
    with _board(directory, NO_WATCHDOG) as (device, link, wire_log):
        bridge, bridge_log = _start_bridge(
            link,
            os.path.join(directory, 'bridge.log'),
            '-p',
            'bridge:require_board_watchdog:=false',
            # not what this scenario is about (the controller-death test below keeps 0.5 s): on a
            # loaded host this process's controller kept its liveliness late, the bridge took it
            # for lost and stopped the motor (46 times in one run at a load average of 20)
            '-p',
            'bridge:command_lease_s:=10.0',
            '-p',
            'bridge:reply_timeout_s:=30.0',
            # the bridge without its lockstep/decided subscription (the controller-death test
            # below measures the decision latency): the summary has no latency figures
            '-p',
            'bridge:decision_latency:=false',
        )
        record = []  # (connection, t_k - the connection's first stamp [s], speed [rad/s])
        # the connection seen in the stamps: its first stamp [s] and sample index, and the
        # controller's trigger count before it (the board's gate counts per connection)
        session = {'n': 1, 'last_t': None, 't0': None, 'k0': None, 'triggers0': 0}
        last_decided = {'k': -1, 'triggers': 0}
        arrivals, cmd_arrivals = (
            [],
            [],
        )  # wall times at the probe: every joint_states, every u_q_command
        gate = {'line': None}
        out = {}
        try:
            with RosContext(REFERENCE, params_file=SIMPLEFOC_YAML) as ctx:
                observer = ObserverNode(context=ctx)
                controller = ControllerNode(context=ctx)
                probe = rclpy.create_node('probe', context=ctx)

                def on_meas(msg):
                    ns = stamp_to_ns(msg.header.stamp)
                    t = ns * 1e-9
                    assert session['last_t'] is None or t > session['last_t']  # only forward
                    if session['last_t'] is None or t > session['last_t'] + 0.1:
                        if session['last_t'] is not None:
                            session['n'] += 1  # a gap in the stamps: a new connection
                        session['t0'], session['k0'] = t, sample_index(ns, 2000.0)
                        session['triggers0'] = last_decided['triggers']
                    session['last_t'] = t
                    record.append((session['n'], t - session['t0'], msg.velocity[0]))
                    arrivals.append(time.monotonic())

                def on_cmd(msg):
                    cmd_arrivals.append(time.monotonic())

                def on_decided(msg):
                    k, triggers = msg.data
                    last_decided['triggers'] = triggers
                    if session['k0'] is None or k < session['k0']:
                        # a sample of an earlier connection, decided late: its triggers are not
                        # the new connection's
                        session['triggers0'] = max(session['triggers0'], triggers)
                        return
                    # the board counts lines and targets since its enable
                    j, n = k - session['k0'], triggers - session['triggers0']
                    gate['line'] = f"gate {session['n']} {j} {n}\n"

                probe.create_subscription(JointState, 'joint_states', on_meas, QOS_MEASUREMENT)
                probe.create_subscription(Float64MultiArray, 'u_q_command', on_cmd, QOS_COMMAND)
                probe.create_subscription(UInt64MultiArray, TOPIC_DECIDED, on_decided, QOS_DECIDED)
                # injected through the controller's own writer: a writer of its own would be a
                # second writer, and the bridge would use no command at all (doc/one_writer.md)
                injector = controller.pub_cmd
                ex = make_executor(ctx)
                for n in (observer, controller, probe):
                    ex.add_node(n)

                def spin(cond, timeout_s):
                    # feed the board's gate with the latest decision after every callback
                    deadline = time.monotonic() + timeout_s
                    while time.monotonic() < deadline:
                        ex.spin_once(timeout_sec=0.01)
                        if gate['line'] is not None:
                            device.stdin.write(gate['line'])
                            device.stdin.flush()
                            gate['line'] = None
                        if cond():
                            return True
                    return False

                device.stdin.write('gate 1 -1 0\n')  # on from the first sample
                device.stdin.flush()
                # ---- connection 1: speed step and load step ----------------------------------
                assert spin(lambda: record and record[-1][1] >= UNPLUG_AT_S, 120.0), (
                    f'the loop did not run {UNPLUG_AT_S} s: {len(record)} samples; bridge log:\n'
                    + open(bridge_log.name).read()[-3000:]
                )
                out['triggers_1'] = len(controller.decisions)
                # loop latency seen in this process (a figure): a command's arrival after the
                # sample it was decided on
                k0 = session['k0']  # decisions carry the sample index on ROS time
                lat = sorted(
                    1e3 * (tc - arrivals[k - k0])
                    for (k, _), tc in zip(controller.decisions, cmd_arrivals)
                    if 0 <= k - k0 < len(arrivals)
                )
                out['latency_ms'] = (lat[len(lat) // 2], lat[int(0.99 * len(lat))])
                print(
                    '\nsample -> command latency in the test process: '
                    f"median {out['latency_ms'][0]:.2f} ms, "
                    f"p99 {out['latency_ms'][1]:.2f} ms"
                )

                # ---- unplug, inject, plug back -----------------------------------------------
                device.stdin.write('unplug\n')
                device.stdin.flush()
                _wait_line(device, r'^unplugged', 60.0)
                msg = Float64MultiArray()
                for u in INJECTED:
                    msg.data = [u]
                    injector.publish(msg)
                _spin_for(ex, UNPLUGGED_S)
                device.stdin.write('plug\n')
                device.stdin.flush()
                _wait_line(device, r'^plugged ', 60.0)
                assert spin(lambda: session['n'] == 2 and record[-1][1] >= 1.9, 120.0), (
                    'no second connection; bridge log:\n' + open(bridge_log.name).read()[-3000:]
                )
                device.stdin.write('gate off\n')
                device.stdin.flush()
                _wait_line(device, r'^ok gate off', 60.0)
                with open(os.path.join(directory, 'record.json'), 'w') as fh:
                    json.dump(record, fh)
                out['triggers'] = len(controller.decisions)
                # a reconnect is no clock reset: the trigger count goes on
                assert controller.trigger_count == out['triggers']
                assert controller.rejects.counts['clock_jumped_back'] == 0
                for n in (observer, controller, probe):
                    n.destroy_node()
        finally:
            out['summary'] = _stop_bridge(bridge, bridge_log)
        device.stdin.write('quit\n')
        device.stdin.flush()
        stdout, _ = device.communicate(timeout=60)
    out['device'] = json.loads(stdout.strip().splitlines()[-1])
    out['wire'] = _wire_targets(wire_log)
    out['record'] = record
    return out


def test_bridge_closes_the_loop_counts_match_and_it_recovers_from_an_unplug(tmp_path):
    r = _unplug_scenario(str(tmp_path))
    record, summary, dev, wire = r['record'], r['summary'], r['device'], r['wire']
    triggers, triggers_1 = r['triggers'], r['triggers_1']
    print(
        f"\ngate: the board waited for the controller {dev['gate_holds']} times, "
        f"{dev['gate_held_s']:.3f} s in all (0 when the host kept up)"
    )

    # ---- tracking, connection 1: speed step and load step ----------------------------------
    assert _mean_speed_rpm(record, 0.7, 1.0, 1) == pytest.approx(500.0, abs=25.0)
    assert _mean_speed_rpm(record, 1.7, 2.0, 1) == pytest.approx(1200.0, abs=25.0)
    dip = 1200.0 - min(w * RPM for (s, t, w) in record if s == 1 and 2.0 <= t < 2.5)
    print(f'\nload step 0.09 N m at 1200 rpm: dip {dip:.0f} rpm (offline: 146 rpm)')
    assert dip > 20.0  # the load step is felt ...
    # ... and rejected (offline the mean over 2.6-2.9 s is 1200.6 rpm)
    assert _mean_speed_rpm(record, 2.6, 2.9, 1) == pytest.approx(1200.0, abs=25.0)
    # ---- tracking, connection 2: the run (and its reference schedule) went on ----------------
    # judged once the restart is over: the motor is re-enabled by the controller's first command
    # after the reconfigure, with estimates stale from the gap, at a time the host's scheduling
    # sets (0.7-1.0 s after it once averaged 1228.9 rpm, the board's gate holding 9.1 s in all)
    assert _mean_speed_rpm(record, 1.6, 1.9, 2) == pytest.approx(1200.0, abs=25.0)

    assert dev['error'] is None and not dev['tripped'] and not dev['driver_fault'], dev
    assert int(summary['drive_faults']) == 0 and int(summary['reconfigurations']) == 0
    sent, dropped = int(summary['targets_sent']), int(summary['targets_dropped'])
    received = sum(len(w['targets']) for w in wire.values())
    print(
        f'\nbridge loop: triggers {triggers} (connection 1: {triggers_1}), '
        f'targets on the wire {received}, sent {sent}, dropped {dropped} '
        f"(injected {len(INJECTED)}), bytes sent {summary['bytes_sent']}, "
        f"received {summary['bytes_received']}, "
        f"arrival lag median {summary.get('arrival_lag_ms_median')} ms "
        f"max {summary.get('arrival_lag_ms_max')} ms; "
        f'device {dev}'
    )
    # every command was written or dropped; what was written reached the board, except what was
    # still in the pty's buffer when the board was unplugged (lost like bytes in a UART FIFO; seen:
    # 0, 3, 5: the last few ms of commands before the close).  Exactly equal where nothing is
    # unplugged:
    # test_bridge_zeroes_and_disables_the_motor_when_the_controller_dies
    IN_FLIGHT = 10
    assert 0 <= sent - received <= IN_FLIGHT
    assert int(summary['commands_received']) == triggers + len(INJECTED)
    assert sent + dropped == triggers + len(INJECTED)
    # the board got one target per trigger except those in flight at the unplug (none or a few)
    assert 0 <= triggers - received <= IN_FLIGHT
    assert len(INJECTED) <= dropped <= len(INJECTED) + IN_FLIGHT
    # nothing blind: the injected values never reached the board, the second connection began
    # with the flush and the configuration, and no target came before its enable
    all_lines = [ln for w in wire.values() for ln in w['lines']]
    for u in INJECTED:
        assert f'M{u:.3f}' not in all_lines
    assert set(wire) == {1, 2} and wire[2]['lines'][:3] == ['ME0', 'M0.000', '@3']
    pre_enable = wire[2]['lines'][: wire[2]['lines'].index('ME1')]
    pre_targets = [ln for ln in pre_enable if _is_target(ln)]  # flush and setup, per attempt
    assert pre_targets and set(pre_targets) == {'M0.000'}
    assert int(summary['connections']) == 2 and int(summary['serial_errors']) >= 1
    # on shutdown the bridge sent a zero target and disabled the motor, once
    assert summary['disable_acknowledged'] == 'True'
    assert wire[2]['lines'][-2:] == ['M0.000', 'ME0']
    assert 'decision_latency_ms_p50' not in summary  # decision_latency: false
    assert dev['enabled'] == 0 and dev['target'] == 0.0 and dev['drive'] == 'coasting'


def test_bridge_rejects_bad_parameters_with_one_line(tmp_path):
    cases = [
        ('bridge:motor_letter:=mm', 'motor_letter'),
        ('bridge:baud_rate:=115200', 'baud_rate'),
        ('bridge:monitor_variables:=[velocity]', 'monitor_variables'),
        ('bridge:command_lease_s:=0.1', 'command_lease_s'),
        # item 9: with the angle the worst-case stream does not fit 90 % of 921,600 baud
        ('bridge:monitor_variables:=[voltage_q,current_q,velocity,angle]', 'baud_rate'),
        ('bridge:velocity_lpf_tf_s:=0.0', 'velocity_lpf_tf_s'),  # item 7: 0 / 0 in the firmware
        ('bridge:sample_timeout_s:=0.001', 'sample_timeout_s'),
        ('bridge:decision_latency:=maybe', 'decision_latency'),
        ('bridge:realtime_priority:=100', 'realtime_priority'),
    ]
    for arg, name in cases:
        r = subprocess.run(
            [
                sys.executable,
                '-m',
                'nt_event_control.nodes.bridge_node',
                '--ros-args',
                '--params-file',
                SIMPLEFOC_YAML,
                '-p',
                arg,
            ],
            capture_output=True,
            text=True,
            timeout=300,  # a liveness bound: the node's start-up on a loaded machine
            env=_env(),
        )
        assert r.returncode == 2, (arg, r.stdout, r.stderr)
        assert r.stderr.strip().splitlines()[-1].startswith(f"error: parameter '{name}'"), (
            arg,
            r.stderr,
        )


def test_bridge_zeroes_and_disables_the_motor_when_the_controller_dies(board, tmp_path):
    """
    Check that the bridge zeroes and disables the motor when the controller dies.

    The controller is its own process and is SIGKILLed mid-run: its DDS liveliness on
    u_q_command expires and the bridge writes a zero target and ME0 within the lease
    (command_lease_s = 0.5 s).
    """
    device, link, wire_log = board
    # the status poll's reply timeout is not what this test is about (the lease is): at 5 s a
    # loaded host once left a poll unanswered and the bridge configured the board again
    # deployed as doc/faults_and_safety.md recommends on a shared computer: the bridge without Fast
    # DDS's shared memory, so that the dead controller's port cannot hold its publish()
    bridge, bridge_log = _start_bridge(
        link, str(tmp_path / 'bridge.log'), '-p', 'bridge:reply_timeout_s:=30.0', udp_only=True
    )
    ref_args = [
        '-p',
        'controller:reference_times_s:=[0.0, 1.0]',
        '-p',
        'controller:reference_speed_rpm:=[500.0, 1500.0]',
    ]
    controller = subprocess.Popen(
        [
            sys.executable,
            '-m',
            'nt_event_control.nodes.controller_node',
            '--ros-args',
            '--params-file',
            SIMPLEFOC_YAML,
        ]
        + ref_args,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
        env=_env(),
        preexec_fn=loop_priority,  # alive, it keeps its liveliness as a deployed one does
    )
    record = []
    commands = []
    try:
        with RosContext(params_file=SIMPLEFOC_YAML) as ctx:
            observer = ObserverNode(context=ctx)
            probe = rclpy.create_node('probe', context=ctx)
            probe.create_subscription(
                JointState,
                'joint_states',
                lambda m: record.append(m.header.stamp.sec + m.header.stamp.nanosec * 1e-9),
                QOS_MEASUREMENT,
            )
            probe.create_subscription(
                Float64MultiArray, 'u_q_command', lambda m: commands.append(m.data[0]), QOS_COMMAND
            )
            ex = make_executor(ctx)
            ex.add_node(observer)
            ex.add_node(probe)
            # stamps on ROS time: the run's time is the stamp minus the first one; and the
            # controller process is up and commanding (its start-up takes what the host gives it)
            assert _spin_until(
                ex, lambda: len(commands) >= 10 and record and record[-1] - record[0] >= 1.5, 300.0
            ), (
                'the loop did not run; bridge log:\n'
                + open(str(tmp_path / 'bridge.log')).read()[-3000:]
            )
            assert not uses_shared_memory(bridge.pid), 'the bridge was to use UDP only'
            t_kill = time.monotonic()
            n_kill = len(record)
            controller.kill()
            # the bridge stays connected and keeps publishing: 2000 more samples (1 s of the
            # board's timeline) on the same connection, however long the host takes for them
            kept_on = _spin_until(
                ex, lambda: len(record) > n_kill + 2000 and record[-1] > record[n_kill], 60.0
            )
            for n in (observer, probe):
                n.destroy_node()
    finally:
        if controller.poll() is None:
            controller.kill()
        controller.wait(60)
        summary = _stop_bridge(bridge, bridge_log)
    rows = []
    with open(wire_log) as fh:
        for raw in fh:
            rec = json.loads(raw)
            if 'rx' in rec:
                rows.append(
                    (rec['t'], rec['rx'])
                )  # the device's time.monotonic(): the same clock as ours
    after = [(t, line) for t, line in rows if t > t_kill]
    stop = next(
        i for i in range(len(after) - 1) if after[i][1] == 'M0.000' and after[i + 1][1] == 'ME0'
    )
    delay_s = after[stop][0] - t_kill
    print(
        f'\ncontroller SIGKILL -> zero target + ME0 on the wire after {delay_s:.3f} s '
        '(lease 0.5 s)'
    )
    # the requirement is the lease (0.5 s); DDS's liveliness timer and the bridge's reaction
    # add scheduling on this busy machine (0.499-0.551 s measured): one more lease at most
    assert 0.0 < delay_s < 0.5 + 0.5
    # the targets before the stop are the dead controller's last ones in flight; after it, none
    past_stop = stop + 2  # the lines after the stop's zero target and ME0
    # what the board received after the stop, but the monitoring polls: on a failure, the story
    story = [ln for _, ln in after[past_stop:] if ln != 'ME'][:40]
    why = f'after the safe stop the board received {story}; bridge summary {summary}'
    # what must hold whatever the host's load: from the stop on, only zero targets (at least
    # the shutdown's) and never an enable.  A host that falls behind may latch a drive fault
    # (the drive-follow check: not counted as a safe stop) whose stop repeats M0.000, ME0
    targets_after = [ln for _, ln in after[past_stop:] if _is_target(ln)]
    assert targets_after and set(targets_after) == {'M0.000'}, why
    assert 'ME1' not in [ln for _, ln in after[stop:]], why
    assert int(summary['controller_lost']) == 1, why
    assert int(summary['safe_stops']) == 1, why
    # nothing was unplugged: every target the bridge wrote reached the board
    assert sum(len(w['targets']) for w in _wire_targets(wire_log).values()) == int(
        summary['targets_sent']
    ), why
    assert kept_on and int(summary['connections']) == 1 and int(summary['reconfigurations']) == 0
    # decision latency per sample (line arrival -> lockstep/decided at the bridge): the 2000
    # samples after the kill were never decided, and are the newest ones (pending)
    p50, p99, largest = (float(summary[f'decision_latency_ms_{q}']) for q in ('p50', 'p99', 'max'))
    print(
        f'bridge decision latency p50 {p50} ms, p99 {p99} ms, max {largest} ms; '
        f"decided {summary['decided_samples']}, undecided {summary['undecided_samples']} "
        f"(pending {summary['undecided_pending']})"
    )
    assert 0.0 < p50 <= p99 <= largest
    assert int(summary['decided_samples']) >= 10  # it commanded 10 times before the kill
    assert int(summary['undecided_samples']) >= int(summary['undecided_pending']) >= 2000
