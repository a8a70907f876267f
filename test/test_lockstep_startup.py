# SPDX-FileCopyrightText: 2026 nt_event_control maintainers
# SPDX-License-Identifier: Apache-2.0

"""
The lockstep start-up cannot deadlock (doc/ros_interface.md, "Lockstep handshake").

Before the handshake was complete, a plant written from the README alone stalled at sample 0 in
6 of 46 start-ups: it cannot see whether the observer's estimates writer has matched the
controller's reader, and an estimate of sample 0 written before that match is dropped by DDS
(volatile), so the controller waited for it forever.  Now a lockstep plant offers an undecided
sample again; the observer answers a re-offer with the estimates it already computed (no second
step), the controller decides each sample once and only says again that it decided, and it takes
no measurement while nobody is matched on ``u_q_command`` (a command sent then would be lost).

The stress test starts and stops the loop many times, every node with its own DDS participant,
the plant in this process or in another one, and asserts what happened in each start-up: sample
100 reached, commands received = triggers, no input rejected.  Waits are hang guards only.
"""

import itertools
import os
import select
import subprocess
import sys
import time

from conftest import load
import domains
from nt_event_control.core.simulator import simulate
from nt_event_control.nodes.contract import QOS_COMMAND
from nt_event_control.nodes.contract import QOS_DECIDED
from nt_event_control.nodes.contract import QOS_ESTIMATES
from nt_event_control.nodes.contract import QOS_MEASUREMENT
from nt_event_control.nodes.controller_node import ControllerNode
from nt_event_control.nodes.inputs import Pairing
from nt_event_control.nodes.plant_node import PlantNode
from nt_event_control.nodes.runner import make_executor
import numpy as np
import pytest
import rclpy
from rclpy.executors import SingleThreadedExecutor
from ros_helpers import RosContext
from sensor_msgs.msg import JointState
from startup_helpers import free_participants
from startup_helpers import GUARD_S
from startup_helpers import LAST_SAMPLE
from startup_helpers import LOOP
from startup_helpers import node_args
from startup_helpers import plant_commands
from startup_helpers import plant_reached
from startup_helpers import Startup
from std_msgs.msg import Float64MultiArray
from std_msgs.msg import UInt64MultiArray
from test_faults_data import Rig


HERE = os.path.dirname(os.path.abspath(__file__))
# the processes run this checkout's package, as this test does
ENV = dict(
    os.environ,
    PYTHONPATH=os.pathsep.join(
        [os.path.dirname(HERE), HERE] + [p for p in [os.environ.get('PYTHONPATH')] if p]
    ),
)
IN_PROCESS = 40  # start-ups with all three nodes here (three participants)
BATCH = 5  # start-ups at the same time (each in its namespace)
PLANT_PROCESS = 15  # start-ups with the plant in one other process (a new participant each)
MODULE_PROCESS = 2  # start-ups with the plant as `python -m nt_event_control.nodes.plant_node`
ORDERS = list(itertools.permutations(['plant', 'observer', 'controller']))


def _check_loop(s, plant):
    """Return what one start-up did; every value is asserted by the caller."""
    obs, ctrl = s.nodes['observer'], s.nodes['controller']
    received, triggers = plant_commands(plant) if plant is not None else (None, None)
    return {
        'reached': plant_reached(plant) if plant is not None else None,
        'controller_last': ctrl.last_k,
        'received': received,
        'triggers': triggers,
        'controller_triggers': ctrl.trigger_count,
        'rejected': obs.rejects.total + ctrl.rejects.total,
        'plant_reoffers': getattr(plant, 'reoffers', 0),
        'observer_reoffers': obs.reoffers,
        'controller_reoffers': ctrl.reoffers,
        'no_command_subscriber': ctrl.no_command_subscriber,
    }


def _spinner(ex):
    """Return spin_until(cond, timeout) on ``ex``: True once cond() holds (a hang guard only)."""

    def spin_until(cond, timeout=10.0):
        end = time.monotonic() + timeout
        while not cond() and time.monotonic() < end:
            ex.spin_once(timeout_sec=0.02)
        return cond()

    return spin_until


def _done(s):
    plant = s.nodes['plant']
    received, triggers = plant_commands(plant)
    # the last decision's commands may be in flight when the plant finishes
    return plant.finished and received >= triggers


def _in_process_batch(first, ex, offline):
    """Run start-ups first .. first + BATCH - 1 at the same time, one namespace each."""
    batch = []
    try:
        for i in range(first, first + BATCH):
            kind = ('project', 'readme')[i % 2]
            order = ORDERS[(i // 2) % len(ORDERS)]
            s = Startup(f'/startup_{os.getpid()}_{i}', order, kind, (0.0, 0.05)[i % 3 == 0], ex)
            s.where = f"in process, {kind} plant, made {'/'.join(order)}"
            batch.append(s)
        end = time.monotonic() + GUARD_S
        while not all(_done(s) for s in batch) and time.monotonic() < end:
            ex.spin_once(timeout_sec=0.01)
        results = []
        for s in batch:
            plant = s.nodes['plant']
            out = _check_loop(s, plant)
            out['where'] = s.where
            if isinstance(plant, PlantNode):  # equals the offline simulator, re-offered or not
                fired = [k for k, _ in s.nodes['controller'].decisions]
                out['equals_offline'] = fired == list(
                    np.nonzero(offline.fired)[0]
                ) and np.array_equal(plant.record['u_applied'], offline.signals['u_q_applied_v'])
            results.append(out)
        return results
    finally:
        for s in batch:
            s.close()


def _pair_order(i):
    return [('observer', 'controller'), ('controller', 'observer')][(i // 2) % 2]


def _plant_process_batch(child, first, ex):
    """Start-ups first .. first + BATCH - 1 at the same time, their plants in ``child``."""
    kinds = {
        f'/startup_{os.getpid()}_p{i}': ('project', 'readme')[i % 2]
        for i in range(first, first + BATCH)
    }
    child.stdin.write(
        f'start {GUARD_S} ' + ' '.join(f'{ns} {k}' for ns, k in kinds.items()) + '\n'
    )
    child.stdin.flush()
    batch = {
        ns: Startup(ns, _pair_order(i), ex=ex) for i, ns in zip(range(first, first + BATCH), kinds)
    }
    try:
        lines = []
        end = time.monotonic() + GUARD_S + 30.0
        while len(lines) < len(batch) and time.monotonic() < end and child.poll() is None:
            ex.spin_once(timeout_sec=0.01)
            while select.select([child.stdout], [], [], 0)[0] and len(lines) < len(batch):
                lines.append(child.stdout.readline().strip())
        assert len(lines) == len(batch), f'plant process answered {lines!r}'
        results = []
        for line in lines:
            words = line.split()
            assert words[0] == 'done' and words[1] in batch, f'plant process: {line!r}'
            out = _check_loop(batch[words[1]], None)
            out.update(reached=int(words[2]), received=int(words[3]), triggers=int(words[4]))
            out['plant_reoffers'] = int(words[5])
            out['where'] = f'plant process, {kinds[words[1]]} plant'
            results.append(out)
        return results
    finally:
        for s in batch.values():
            s.close()


def _module_processes(tmp_path, ex):
    """Start-ups with `python -m` plants, all at the same time."""
    procs, loops, logs = {}, {}, {}
    for i in range(MODULE_PROCESS):
        ns = f'/startup_{os.getpid()}_m{i}'
        logs[ns] = tmp_path / f'plant_m{i}.log'
        with open(logs[ns], 'w') as log:
            procs[ns] = subprocess.Popen(
                [sys.executable, '-m', 'nt_event_control.nodes.plant_node'] + node_args(ns)[1:],
                stdout=log,
                stderr=subprocess.STDOUT,
                env=ENV,
            )
        loops[ns] = Startup(ns, _pair_order(i), ex=ex)
    results = []
    try:
        end = time.monotonic() + GUARD_S + 30.0
        while any(p.poll() is None for p in procs.values()) and time.monotonic() < end:
            ex.spin_once(timeout_sec=0.01)
        for ns, proc in procs.items():
            out = _check_loop(loops[ns], None)
            if proc.poll() is None:
                proc.kill()
            proc.wait()
            text = open(logs[ns]).read()
            summary = [line for line in text.splitlines() if 'plant summary:' in line]
            assert proc.returncode == 0 and summary, text[-2000:]
            fields = dict(
                f.split('=', 1) for f in summary[0].split('plant summary: ')[1].split(', ')
            )
            out.update(
                reached=int(fields['samples']) - 1,
                received=int(fields['commands_received']),
                triggers=int(fields['controller_triggers']),
                plant_reoffers=int(fields['reoffers']),
                where='python -m plant process',
            )
            results.append(out)
        return results
    finally:
        for p in procs.values():
            if p.poll() is None:
                p.kill()
                p.wait()
        for s in loops.values():
            s.close()


# The test process frees the participants of earlier tests first (free_participants):
# with ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST, Fast DDS discovers at most 32 participants per host
# and domain, and participants that lingered made 12 of 57 start-ups stall at sample 0 once.
@pytest.mark.realtime
def test_every_one_of_many_start_ups_reaches_sample_100(tmp_path):
    offline = simulate(load('pmsm.yaml', **LOOP))
    free_participants()
    t0 = time.monotonic()
    runner = rclpy.Context()  # the shared executor's own (no node in it)
    rclpy.init(args=['runner'], context=runner)
    ex = SingleThreadedExecutor(context=runner)
    results = []
    child = subprocess.Popen(
        [sys.executable, os.path.join(HERE, 'startup_helpers.py')],
        stdin=subprocess.PIPE,
        stdout=subprocess.PIPE,
        stderr=open(tmp_path / 'plant_process.log', 'w'),
        text=True,
        bufsize=1,
        env=ENV,
    )
    try:
        for first in range(0, IN_PROCESS, BATCH):
            results += _in_process_batch(first, ex, offline)
        assert child.stdout.readline().strip() == 'ready'
        for first in range(0, PLANT_PROCESS, BATCH):
            results += _plant_process_batch(child, first, ex)
        child.stdin.write('quit\n')
        child.stdin.flush()
        assert child.wait(timeout=60) == 0
        results += _module_processes(tmp_path, ex)
    finally:
        if child.poll() is None:
            child.kill()
            child.wait()
        ex.shutdown()
        rclpy.shutdown(context=runner)
    elapsed = time.monotonic() - t0

    reached = sum(r['reached'] == LAST_SAMPLE for r in results)
    reoffered = [r for r in results if r['plant_reoffers']]
    total = {
        key: sum(r[key] for r in results)
        for key in ('plant_reoffers', 'observer_reoffers', 'controller_reoffers')
    }
    dropped = sum(r['no_command_subscriber'] for r in results)
    print(
        f'{len(results)} start-ups tried, {reached} reached sample {LAST_SAMPLE} '
        f'({elapsed:.1f} s); {len(reoffered)} needed a re-offer (plant re-offers '
        f"{total['plant_reoffers']}, observer answered {total['observer_reoffers']}, "
        f"controller {total['controller_reoffers']}); measurements dropped while nobody was "
        f'matched on u_q_command: {dropped}'
    )
    for r in reoffered:
        print('  re-offered:', r)
    assert len(results) >= 50
    for r in results:
        assert r['reached'] == LAST_SAMPLE, r
        assert r['controller_last'] == LAST_SAMPLE, r
        # count equality: every trigger arrived as one command, nothing more
        assert r['received'] == r['triggers'] == r['controller_triggers'] > 0, r
        assert r['rejected'] == 0, r  # a re-offer is never a rejected input
        assert r.get('equals_offline', True), r


def test_a_reoffered_sample_is_decided_once_and_only_its_decision_repeated():
    with RosContext() as ctx:
        rig = Rig(ctx)
        for k in range(5):
            rig.send(k)
        assert rig.spin_until(lambda: rig.ctrl.last_k == 4 and len(rig.decided) == 5)
        rig.settle(0.1)
        n_cmd, triggers = len(rig.commands), rig.ctrl.trigger_count
        rig.send(4)  # measurement and estimates of the decided sample again, unchanged
        assert rig.spin_until(lambda: len(rig.decided) == 6)
        rig.settle(0.1)
        assert rig.decided[-1] == [4, triggers] and len(rig.commands) == n_cmd
        assert rig.ctrl.reoffers == 1 and rig.ctrl.pairing.repeats == 1
        assert rig.ctrl.rejects.total == 0 and rig.ctrl.totals['samples'] == 5
        # a sample that waits for its estimates: a re-offer says nothing, the estimates decide
        rig.send(5, with_estimates=False)
        rig.send(5, with_estimates=False)
        rig.settle(0.2)
        assert len(rig.decided) == 6 and rig.ctrl.reoffers == 2 and rig.ctrl.last_k == 4
        e = JointState()
        e.header.stamp = rig.measurement(5).header.stamp
        e.name = ['z_1_2', 'z_1_3', 'z_2_2']
        e.position = [0.0, 0.0, 0.0]
        rig.pub_est.publish(e)
        assert rig.spin_until(lambda: rig.ctrl.last_k == 5 and len(rig.decided) == 7)
        # the same stamp with other values is no re-offer: rejected as before
        rig.send(5, with_estimates=False, speed=800.0)
        assert rig.spin_until(lambda: rig.ctrl.rejects.counts['duplicate_or_out_of_order'] == 1)
        rig.settle(0.1)
        assert len(rig.decided) == 7 and rig.ctrl.totals['samples'] == 6
        rig.destroy()


@pytest.mark.realtime  # see above
def test_no_measurement_is_taken_while_nobody_is_matched_on_the_command_topic():
    with RosContext() as ctx:
        ctrl = ControllerNode(context=ctx)
        io = rclpy.create_node('io', context=ctx)
        pub_meas = io.create_publisher(JointState, 'joint_states', QOS_MEASUREMENT)
        pub_est = io.create_publisher(JointState, 'disturbance_estimates', QOS_ESTIMATES)
        decided = []
        io.create_subscription(
            UInt64MultiArray,
            'lockstep/decided',
            lambda m: decided.append(list(m.data)),
            QOS_DECIDED,
        )
        ex = make_executor(context=ctx)
        ex.add_node(ctrl)
        ex.add_node(io)
        spin_until = _spinner(ex)

        def send(k):
            meas = Rig.measurement(k)
            pub_meas.publish(meas)
            est = JointState(name=['z_1_2', 'z_1_3', 'z_2_2'], position=[0.0, 0.0, 0.0])
            est.header.stamp = meas.header.stamp
            pub_est.publish(est)

        assert spin_until(
            lambda: pub_meas.get_subscription_count() >= 1 and pub_est.get_subscription_count()
        )
        for k in range(3):
            send(k)
        assert spin_until(
            lambda: ctrl.no_command_subscriber == 3 and ctrl.received['disturbance_estimates'] == 3
        )
        assert ctrl.last_k == -1 and ctrl.clock.last is None and not decided
        commands = []
        io.create_subscription(
            Float64MultiArray, 'u_q_command', lambda m: commands.append(m.data[0]), QOS_COMMAND
        )
        assert spin_until(lambda: ctrl.pub_cmd.get_subscription_count() >= 1)
        send(2)  # offered again: now it is taken, and decided once with its estimates
        assert spin_until(lambda: decided == [[2, 1]] and len(commands) == 1)
        spin_until(lambda: ctrl.received['disturbance_estimates'] == 4)
        assert ctrl.rejects.total == 0 and ctrl.pairing.repeats == 1
        ex.shutdown()
        ctrl.destroy_node()
        io.destroy_node()


def test_pairing_ignores_repeated_estimates_and_rejects_changed_ones():
    from nt_event_control.nodes.inputs import Reject

    p = Pairing(timeout=20, max_gap=50)
    assert p.estimates(3, [1.0]) is None
    assert p.estimates(3, [1.0]) is None and p.repeats == 1  # held, then the same again
    try:
        p.estimates(3, [2.0])
        raise AssertionError('changed estimates of a held sample were taken')
    except Reject as err:
        assert err.cause == 'duplicate_or_out_of_order'
    assert p.measurement(3, 'm3') == ('fresh', [1.0])
    p.decided(3)
    assert p.estimates(3, [1.0]) is None and p.repeats == 2  # paired, then the same again
    try:
        p.estimates(3, [2.0])
        raise AssertionError('changed estimates of a decided sample were taken')
    except Reject as err:
        assert err.cause == 'duplicate_or_out_of_order'


def test_a_sample_waiting_for_estimates_with_no_observer_matched_says_so():
    """Re-offers of a sample whose estimates cannot come: a warning and a STALE status say why."""
    # a domain of its own: "no observer anywhere" must hold for the whole graph
    with RosContext(domain_id=domains.private()) as ctx:
        ctrl = ControllerNode(context=ctx)
        io = rclpy.create_node('io', context=ctx)
        pub_meas = io.create_publisher(JointState, 'joint_states', QOS_MEASUREMENT)
        io.create_subscription(Float64MultiArray, 'u_q_command', lambda m: None, QOS_COMMAND)
        ex = make_executor(context=ctx)
        ex.add_node(ctrl)
        ex.add_node(io)
        spin_until = _spinner(ex)

        assert spin_until(
            lambda: (
                pub_meas.get_subscription_count() >= 1
                and ctrl.pub_cmd.get_subscription_count() >= 1
            )
        )
        status = ctrl.diagnostics.publish()
        assert 'waiting for joint_states' in status.message  # nothing arrived yet
        for _ in range(3):  # sample 0, then offered again twice: it waits, no observer anywhere
            pub_meas.publish(Rig.measurement(0))
            assert spin_until(
                lambda n=ctrl.received['joint_states']: ctrl.received['joint_states'] > n
            )
        assert ctrl.reoffers == 2 and ctrl.last_k == -1 and ctrl.sub_est.get_publisher_count() == 0
        assert 'no_estimates_publisher' in ctrl.log_once._last
        status = ctrl.diagnostics.publish()
        assert status.message.startswith(
            'waiting for disturbance_estimates: no publisher matched'
        ), status.message
        ex.shutdown()
        ctrl.destroy_node()
        io.destroy_node()


def test_a_plant_restarted_under_a_running_loop_is_taken_as_a_new_timeline():
    """
    A lockstep plant restarted while the observer and controller run: its sample 0 is far behind.

    A step back that far is a restart only once 3 consistent messages confirm it (contract); a
    lockstep plant sends sample 0 and then only offers it again, so the re-offers must count, or
    the new plant waits at sample 0 for good.
    """
    # clock_reset_s 1 ms (20 samples): the first run's 100 samples back is a restart, not a resync
    s = Startup(
        f'/restart_{os.getpid()}',
        ['observer', 'controller', 'plant'],
        extra_args=['-p', 'clock_reset_s:=0.001'],
    )
    try:
        first = s.nodes['plant']
        assert s.spin_until(lambda: _done(s)), _check_loop(s, first)
        ctrl, obs = s.nodes['controller'], s.nodes['observer']
        triggers_first = ctrl.trigger_count
        s.ex.remove_node(first)
        first.destroy_node()
        second = PlantNode(context=s.contexts[-1])
        s.nodes['plant'] = second
        s.ex.add_node(second)
        assert s.spin_until(lambda: _done(s)), _check_loop(s, second)
        assert second.reoffers >= 2  # sample 0 was confirmed by its re-offers
        assert ctrl.clock.starts == 2 and obs.clock.starts == 2
        received, triggers = plant_commands(second)
        assert received == triggers == ctrl.trigger_count > 0 and triggers_first > 0
        assert ctrl.last_k == LAST_SAMPLE
    finally:
        s.close()
