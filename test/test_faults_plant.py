# SPDX-FileCopyrightText: 2026 nt_event_control maintainers
# SPDX-License-Identifier: Apache-2.0

"""
Plant-side faults.

A dead or frozen controller (DDS liveliness on u_q_command), a late-joining plant, the
over-current trip, the voltage limit, and no lost actuation in command bursts.

The liveliness and burst tests run the controller as a separate OS process
(``python -m nt_event_control.nodes.controller_node``) on a private DDS domain; the plant,
the observer and an independent witness run in this process.
"""

import math
import os
import re
import signal
import time

from conftest import load
from fault_helpers import ControllerProcess
from fault_helpers import Domain
from fault_helpers import raise_priority
from fault_helpers import restore_priority
from fault_helpers import Witness
from nt_event_control.core.build import build_plant
from nt_event_control.core.build import pmsm_parameters
from nt_event_control.core.compiled.attach import attach
from nt_event_control.core.errors import ParameterError
from nt_event_control.core.pmsm import overcurrent_trip_current
from nt_event_control.core.pmsm import PMSMPlant
from nt_event_control.core.simulator import build_loop
from nt_event_control.core.simulator import simulate
from nt_event_control.nodes.contract import COMMAND_LEASE_OFFERED_S
from nt_event_control.nodes.contract import create_command_publisher
from nt_event_control.nodes.contract import QOS_DECIDED
from nt_event_control.nodes.contract import QOS_ESTIMATES
from nt_event_control.nodes.contract import QOS_MEASUREMENT
from nt_event_control.nodes.observer_node import ObserverNode
from nt_event_control.nodes.parameters import StartupError
from nt_event_control.nodes.plant_node import PlantNode
from nt_event_control.nodes.runner import make_executor
from nt_event_control.nodes.sim_main import build_nodes
from nt_event_control.nodes.sim_main import run_lockstep
import numpy as np
import pytest
import rclpy
from ros_helpers import RosContext
from ros_helpers import SHORT


FS = 20000.0
LEASE_MARGIN_S = 0.25  # executor granularity and scheduling on a loaded machine
HANG_S = 60.0  # a wait for something the system must do; exceeding it is a hang, not slowness
# Paced loops across processes run at 100 samples/s (real-time factor 0.005 at 20 kHz): a live
# controller then keeps up even on a loaded machine.  At 1000 samples/s a controller process
# starved of CPU fell behind its measurements, its liveliness assertions (a timer of the same
# executor) queued behind them past the lease, and the plant rightly saw a lost controller: an
# extra loss that made the tests' verdicts depend on the machine's load.
PACED_RTF = 0.005


# ---- over-current trip (core) -------------------------------------------------------------------


def test_trip_level_is_a_multiple_of_rated_current_and_is_checked(pmsm_params):
    pm = pmsm_parameters(pmsm_params)
    assert pmsm_params['overcurrent_trip_multiple'] == 4.5
    assert build_plant(pmsm_params).trip_current == pytest.approx(31.5)
    assert overcurrent_trip_current(pm, math.inf) == math.inf
    for bad in (0.5, 0.0, -2.0, math.nan):
        with pytest.raises(ParameterError) as ei:
            overcurrent_trip_current(pm, bad)
        assert "'overcurrent_trip_multiple'" in str(ei.value)
    with pytest.raises(ParameterError, match="'overcurrent_trip_multiple'"):
        build_loop(load('pmsm.yaml', overcurrent_trip_multiple=0.9))


def test_huge_voltage_trips_and_the_trip_latches():
    pm = pmsm_parameters(load('pmsm.yaml'))
    plant = PMSMPlant(pm, 1 / FS, trip_current_a=overcurrent_trip_current(pm, 1.0))  # 7 A
    applied = []
    for k in range(200):
        applied.append(plant.advance(1e3, k / FS)[0])  # far above the 13.86 V limit
        if plant.tripped:
            break
    k_trip = len(applied) - 1
    assert plant.tripped and 0 < k_trip < 200
    assert applied[:-1] == [pm.voltage_limit_v] * k_trip and applied[-1] == pm.voltage_limit_v
    assert abs(plant.trip_i_q_a) > 7.0 and plant.trip_time_s == pytest.approx((k_trip + 1) / FS)
    clipped = plant.voltage_clipped
    # latched: 0 V whatever is commanded, also once the current has decayed below the level
    after = [
        plant.advance(u, (k_trip + 1 + j) / FS)[0]
        for j, u in enumerate([1e3, -1e3, 5.0, 0.0] * 500)
    ]
    assert after == [0.0] * len(after)
    assert abs(plant.i_q) < 1.0 and plant.tripped and plant.voltage_clipped == clipped
    assert plant.trip_time_s == pytest.approx((k_trip + 1) / FS)  # the first trip, not overwritten


def test_offline_trip_applies_zero_and_leaves_the_run_before_it_untouched():
    free = simulate(load('pmsm.yaml', overcurrent_trip_multiple=math.inf, **SHORT))
    loop = build_loop(
        load('pmsm.yaml', overcurrent_trip_multiple=2.0, **SHORT)
    )  # 14 A: the step exceeds it
    tripped = simulate(loop.params, loop=loop)
    i_free, u_trip = free.signals['i_q_a'], tripped.signals['u_q_applied_v']
    k = int(np.argmax(np.abs(i_free) > 14.0))  # first sample whose current is above the level
    assert k > 0 and loop.plant.tripped and loop.plant.trip_time_s == pytest.approx(k / FS)
    # identical up to the sample that tripped, 0 V applied from then on
    assert np.array_equal(tripped.signals['i_q_a'][: k + 1], i_free[: k + 1])
    assert np.array_equal(u_trip[:k], free.signals['u_q_applied_v'][:k])
    assert np.all(u_trip[k:] == 0.0) and np.any(free.signals['u_q_applied_v'][k:] != 0.0)


def test_shipped_scenario_does_not_trip_and_is_bit_identical_without_a_trip_level():
    loop = build_loop(load('pmsm.yaml'))
    shipped = simulate(loop.params, loop=loop)
    peak = float(np.abs(shipped.signals['i_q_a']).max())
    print(f'shipped scenario: peak |i_q| {peak:.2f} A, trip level {loop.plant.trip_current:.1f} A')
    assert not loop.plant.tripped and loop.plant.trip_time_s is None
    assert 19.5 < peak < 31.5  # the 0.5 N m load needs 19.5 A; the peak stays below 4.5 x 7 A
    short = simulate(load('pmsm.yaml', **SHORT))
    untripped = simulate(load('pmsm.yaml', overcurrent_trip_multiple=math.inf, **SHORT))
    for name in ('i_q_a', 'speed_rpm', 'u_q_applied_v'):
        assert np.array_equal(short.signals[name], untripped.signals[name])
    assert np.array_equal(short.fired, untripped.fired)


# ---- the drive off: coasting (core) -------------------------------------------------------------


def _tripped_at_speed(compiled, fs, speed, load_nm):
    """Return a plant at ``speed`` rad/s whose drive tripped at 7 A on a step to -10 A."""
    pm = pmsm_parameters(load('pmsm.yaml'))
    plant = attach(PMSMPlant(pm, 1 / fs, speed, load_nm, trip_current_a=7.0), compiled, False)
    u = pm.torque_constant * speed - pm.stator_resistance_ohm * 10.0  # -10 A (braking)
    for _ in range(100):
        plant.step(u, load_nm)
        if plant.tripped:
            return pm, plant, u
    raise AssertionError('no trip')


def _coast_solution(pm, w0, load_nm, t):
    """Omega(t) of J omega' = -B omega - T_L (no current)."""
    b, j = pm.viscous_damping_nms_per_rad, pm.rotor_inertia_kgm2
    return (w0 + load_nm / b) * np.exp(-b * t / j) - load_nm / b


@pytest.mark.parametrize('fs', [20000.0, 2000.0])
@pytest.mark.parametrize('compiled', [False, True])
def test_a_trip_at_speed_lets_the_current_decay_to_zero_and_the_motor_coast(compiled, fs):
    """
    Tripped at 431 rad/s: all switches off, i_q decays to exactly 0, no braking current.

    Before, the trip latched 0 V with i_d held at 0 (an active short circuit): i_q went to
    -kt omega / R_s (-22 A and beyond) and braked the motor to a stop within milliseconds.
    """
    pm, plant, u = _tripped_at_speed(compiled, fs, 431.0, 0.0)
    assert plant.off and plant.enabled  # off by the latch, not by a disable
    i_trip = plant.i_q
    assert i_trip < -7.0
    speeds, currents, applied = [], [], []
    for _ in range(int(0.2 * fs)):  # 0.2 s, whatever is commanded
        applied.append(plant.step(u, 0.0))
        speeds.append(plant.speed)
        currents.append(plant.i_q)
    currents = np.array(currents)
    # the current decays against the DC link: monotonically, to exactly 0 within 0.5 ms
    k0 = int(np.argmax(currents == 0.0))
    assert currents[k0] == 0.0 and k0 / fs <= 0.5e-3
    assert np.all(np.diff(np.abs(currents[: k0 + 1])) < 0.0) and np.all(currents[k0:] == 0.0)
    assert applied == [0.0] * len(applied)
    # then it coasts: friction only (J / B = 2.7 s), the exact solution
    t = np.arange(1, len(speeds) - k0) / fs
    coast = _coast_solution(pm, speeds[k0], 0.0, t)
    after = speeds[k0 + 1 :]  # noqa: E203 (ruff format's slice spacing)
    assert np.allclose(after, coast, rtol=1e-9, atol=0.0)
    assert speeds[k0] > 400.0 and speeds[-1] > 0.92 * speeds[k0]  # exp(-0.2 B / J) = 0.928
    # the short circuit the trip used to be brakes with -kt omega / R_s
    short = attach(PMSMPlant(pm, 1 / fs, 431.0, 0.0), compiled, False)
    short.i_q = i_trip
    i_short = []
    for _ in range(int(0.2 * fs)):
        short.step(0.0, 0.0)
        i_short.append(short.i_q)
    assert min(i_short) < -20.0 and short.speed < 0.1 * 431.0


@pytest.mark.parametrize('compiled', [False, True])
def test_a_coasting_motor_follows_the_load_until_the_diodes_conduct(compiled):
    """
    0.5 N m (active, constant): the open drive does not brake, the load decelerates the motor.

    i_q stays exactly 0 while the back-EMF is within the DC link; past it (the load spinning
    the motor backwards beyond V_dc / sqrt(3) / kt = 541 rad/s) the diodes conduct and brake
    it: it settles where the rectified current carries the load.
    """
    fs, load_nm = 20000.0, 0.5
    pm, plant, u = _tripped_at_speed(compiled, fs, 431.0, load_nm)
    speeds, currents = [], []
    for _ in range(int(0.6 * fs)):
        plant.step(u, load_nm)
        speeds.append(plant.speed)
        currents.append(plant.i_q)
    speeds, currents = np.array(speeds), np.array(currents)
    kt, lim = pm.torque_constant, pm.voltage_limit_v
    k0 = int(np.argmax(currents == 0.0))
    blocked = np.abs(kt * speeds) <= lim
    k1 = int(np.argmax(~blocked[k0:])) + k0  # the first sample beyond the link
    assert 0 < k0 < 10 and k1 > k0
    assert np.all(currents[k0:k1] == 0.0)
    t = np.arange(1, k1 - k0) / fs
    coasting = speeds[k0 + 1 : k1]  # noqa: E203
    assert np.allclose(coasting, _coast_solution(pm, speeds[k0], load_nm, t))
    assert speeds[k1 - 1] < 0.0  # the load, not a braking current, turned it round
    # kt (-V - kt omega) / R = T_L + B omega: the rectified current carries load and friction
    r, b = pm.stator_resistance_ohm, pm.viscous_damping_nms_per_rad
    w_ss = -(load_nm + kt * lim / r) / (kt * kt / r + b)
    assert w_ss == pytest.approx(-814.7, abs=0.1)
    assert speeds[-1] == pytest.approx(w_ss, rel=1e-4)
    assert currents[-1] == pytest.approx((-lim - kt * w_ss) / r, rel=1e-3)


@pytest.mark.parametrize('compiled', [False, True])
def test_a_disabled_drive_coasts_and_is_enabled_again_but_a_trip_stays_latched(compiled):
    pm = pmsm_parameters(load('pmsm.yaml'))
    kt, r = pm.torque_constant, pm.stator_resistance_ohm
    tl = kt * 3.0 - pm.viscous_damping_nms_per_rad * 200.0  # 3 A at 200 rad/s
    plant = attach(PMSMPlant(pm, 1 / FS, 200.0, tl, trip_current_a=7.0), compiled)
    u = kt * 200.0 + r * 3.0
    for _ in range(200):
        plant.step(u, tl)
    assert plant.i_q == pytest.approx(3.0) and not plant.off
    plant.enabled = False
    assert plant.off and not plant.tripped
    out = [plant.step(u, tl) for _ in range(40)]  # 2 ms: the load slows it by 22 rad/s
    assert out == [0.0] * 40 and plant.i_q == 0.0 and plant.voltage_clipped == 0
    assert 170.0 < plant.speed < 190.0
    plant.enabled = True
    assert [plant.step(u, tl) for _ in range(200)] == [u] * 200 and plant.i_q > 3.0
    for _ in range(200):
        plant.step(u + 3.0, tl)  # about 11 A: trips at 7 A
    assert plant.tripped and plant.off
    plant.enabled = True  # no effect: latched
    assert [plant.step(u, tl) for _ in range(50)] == [0.0] * 50 and plant.i_q == 0.0


# ---- plant node: parameters, trip and voltage limit in lockstep ---------------------------------


@pytest.mark.parametrize(
    'overrides,name',
    [
        ({'command_lease_s': 0.2}, 'command_lease_s'),
        ({'overcurrent_trip_multiple': 0.5}, 'overcurrent_trip_multiple'),
    ],
)
def test_plant_rejects_bad_fault_parameters(overrides, name):
    with RosContext(overrides) as ctx:
        with pytest.raises(StartupError) as ei:
            PlantNode(context=ctx)
    assert f"'{name}'" in str(ei.value) and '\n' not in str(ei.value)
    if name == 'command_lease_s':
        assert str(COMMAND_LEASE_OFFERED_S) in str(ei.value)


def _lockstep(overrides, extra=()):
    dom = Domain(overrides, extra)
    try:
        plant, observer, controller, counter_node, counter = build_nodes(context=dom.context)
        run_lockstep(
            plant,
            [plant, observer, controller, counter_node],
            timeout_s=120,
            settled=lambda: counter.count >= controller.trigger_count,
        )
        out = {
            'summary': plant.summary(),
            'u_applied': np.array(plant.record['u_applied']),
            'u_cmd': [u for _, u in controller.decisions],
            'limit': plant.plant.voltage_limit,
            'ctrl_limit': controller.model.u_limit,
            'triggers': controller.trigger_count,
            'counter': counter.count,
        }
        for n in (plant, observer, controller, counter_node):
            n.destroy_node()
        return out
    finally:
        dom.close()


def test_plant_node_trips_latches_and_reports_it():
    # 2 x 7 A: the 0.5 N m load step at 150 ms draws more
    r = _lockstep(dict(SHORT, duration_s=0.2, overcurrent_trip_multiple=2.0))
    s = r['summary']
    assert s['tripped'] is True and s['overcurrent_trips'] == 1 and abs(s['trip_i_q_a']) > 14.0
    k = int(round(s['trip_time_s'] * FS))
    assert 3000 < k < 4000  # after the load step at sample 3000
    assert np.all(r['u_applied'][k:] == 0.0) and r['u_applied'][k - 1] != 0.0
    assert s['commands_received'] == s['controller_triggers'] == r['triggers'] == r['counter']


def test_drive_with_a_lower_bus_voltage_clips_and_counts_it():
    # the controller assumes 24 V (limit 13.86 V); this drive has 12 V (limit 6.93 V)
    r = _lockstep(
        dict(SHORT, duration_s=0.2), extra=['-p', 'plant:bus_voltage_v:=12.0']
    )  # load step at 0.15 s
    lim = r['limit']
    assert lim == pytest.approx(12.0 / math.sqrt(3)) and r['ctrl_limit'] == pytest.approx(
        24.0 / math.sqrt(3)
    )
    u = r['u_applied']
    assert np.max(np.abs(u)) <= lim + 1e-12 and np.any(np.abs(u) == lim)
    # every sample whose held command exceeds the drive's limit is clipped and counted
    s = r['summary']
    assert s['voltage_clipped_samples'] == int(np.sum(np.abs(u) == lim)) > 0
    assert max(abs(v) for v in r['u_cmd']) > lim
    assert s['tripped'] is False


# ---- late-joining plant -------------------------------------------------------------------------


class StandInController:
    """
    Publishes u_q_command with the contract's QoS.

    It also supplies the endpoints the plant waits for.
    """

    def __init__(self, dom):
        from sensor_msgs.msg import JointState
        from std_msgs.msg import Float64MultiArray
        from std_msgs.msg import UInt64MultiArray

        self.node = dom.add(rclpy.create_node('standin_controller', context=dom.context))
        self.msg_type = Float64MultiArray
        self.pub_cmd = create_command_publisher(self.node)
        self.pub_decided = self.node.create_publisher(
            UInt64MultiArray, 'lockstep/decided', QOS_DECIDED
        )
        self.pub_est = self.node.create_publisher(
            JointState, 'disturbance_estimates', QOS_ESTIMATES
        )
        self.node.create_subscription(
            JointState, 'disturbance_estimates', lambda m: None, QOS_ESTIMATES
        )
        self.node.create_subscription(JointState, 'joint_states', lambda m: None, QOS_MEASUREMENT)

    def send(self, u):
        self.pub_cmd.publish(self.msg_type(data=[float(u)]))


def test_late_joining_plant_gets_no_old_command_applies_zero_then_the_next_command():
    dom = Domain(
        {'duration_s': 1.0, 'time_mode': 'paced', 'real_time_factor': 0.05, 'lockstep_peers': 2}
    )
    try:
        ctrl = StandInController(dom)
        witness = Witness(dom)
        for u in (3.0, -2.0, 4.0, 1.5, 2.0):  # sent before any plant exists
            ctrl.send(u)
        dom.spin_for(0.3)
        plant = dom.add(PlantNode(context=dom.context))
        assert dom.spin_until(lambda: plant.k >= 100, timeout=20), 'the late plant did not start'
        assert plant.commands_received == 0 and plant.u_q == 0.0
        assert plant.record['u_applied'] == [0.0] * len(plant.record['u_applied'])
        ctrl.send(2.5)
        assert dom.spin_until(lambda: plant.commands_received == 1, timeout=HANG_S)
        assert plant.commands_received == 1 and plant.command_log[0][1] == 2.5
        j = plant.command_log[0][0]  # first sample that carries the new command
        # the witness has seen samples on both sides of j
        assert dom.spin_until(
            lambda: any(k > j + 10 for _, k, _ in witness.applied), timeout=HANG_S
        )
        seen = {k: u for _, k, u in witness.applied}
        assert all(seen[k] == 0.0 for k in seen if k < j) and all(
            seen[k] == 2.5 for k in seen if k >= j
        )
        assert seen and min(seen) < j < max(seen)
        assert plant.controller_alive and plant.controller_lost == 0
    finally:
        dom.close()


# ---- dead or frozen controller: liveliness, safe output, resume ---------------------------------

QUIET = {
    'duration_s': 3.0,
    'time_mode': 'paced',
    'real_time_factor': PACED_RTF,
    'speed_noise_rpm': 0.0,
    'current_noise_a': 0.0,
    'reference_times_s': [0.0],
    'reference_speed_rpm': [500.0],
    'load_times_s': [0.0],
    'load_torque_nm': [0.0],
    'initial_speed_rpm': 500.0,
}


def test_silent_in_process_controller_is_not_a_lost_controller():
    # one process (the sim job): Fast DDS asserts AUTOMATIC liveliness to a reader of the same
    # participant only when a message is written, so after the first command the lease expires
    # on every silence; the plant must not take that for a dead controller
    quiet = dict(QUIET, time_mode='lockstep', duration_s=0.5)
    dom = Domain(quiet)
    try:
        plant, observer, controller, counter_node, counter = build_nodes(context=dom.context)
        run_lockstep(
            plant,
            [plant, observer, controller, counter_node],
            timeout_s=120,
            settled=lambda: counter.count >= controller.trigger_count,
        )
        # then a silence of several leases with every node alive (the run itself may be shorter)
        silence = 3 * plant.params['command_lease_s']
        ex = make_executor(context=dom.context)
        for n in (plant, observer, controller, counter_node):
            ex.add_node(n)
        end = time.monotonic() + silence
        while time.monotonic() < end:
            ex.spin_once(timeout_sec=0.01)
        ex.shutdown()
        u = plant.record['u_applied']
        assert controller.trigger_count == plant.commands_received == counter.count == 1
        assert (
            plant.controller_lost == 0
            and plant.u_q != 0.0
            and u[1:] == [u[0]] * (len(u) - 1)
            and u[0] != 0.0
        )
        for n in (plant, observer, controller, counter_node):
            n.destroy_node()
    finally:
        dom.close()


def _time_to_safe(dom, plant, witness, t_fault, losses, lease):
    """
    Wait for loss number ``losses``; return (plant's time to safe output, time on the wire).

    The waits are hang guards (HANG_S); the time requirement is judged by the caller.
    """
    assert dom.spin_until(lambda: plant.controller_lost >= losses, timeout=HANG_S), (
        f'no liveliness loss {losses} (losses so far: {plant.controller_lost})'
    )
    assert plant.controller_lost == losses, f'more losses than faults: {plant.safe_log}'
    k_safe, t_safe = plant.safe_log[-1]
    assert dom.spin_until(
        lambda: witness.first_applied_after(t_fault, 0.0) is not None, timeout=HANG_S
    )
    t_wire, k_wire = witness.first_applied_after(t_fault, 0.0)
    assert k_wire == k_safe and plant.u_q == 0.0 and not plant.plant.enabled
    # the safe state is the drive off: i_q is 0 from the first sample integrated off (no load,
    # 500 rpm: the small current is nulled within that sample), and the motor coasts
    assert dom.spin_until(lambda: len(plant.record['i_q']) > k_safe + 5, timeout=HANG_S)
    later = [j for j, _ in plant.command_log if j > k_safe]  # a new command ends it
    end = min(later, default=len(plant.record['i_q']))
    i_off = plant.record['i_q'][k_safe:end]
    assert i_off and i_off == [0.0] * len(i_off)
    return t_safe - t_fault, t_wire - t_fault


def _applies_what_arrives(dom, plant, first: int) -> None:
    """
    Check that each command from ``command_log[first:]`` was applied over its sample.

    A command that arrives while the plant is at sample k is logged for sample k + 1 and applies
    over [t_k, t_{k+1}), which is ``record['u_applied'][k]``; of several for one sample the last
    one applies.  Waits (hang guard) until the plant has integrated the sample of the newest
    command logged so far; commands for samples not yet integrated are not judged.
    """
    j_newest = plant.command_log[-1][0]
    assert dom.spin_until(lambda: len(plant.record['u_applied']) >= j_newest, timeout=HANG_S)
    applied = list(plant.record['u_applied'])
    last = {j: u for j, u in plant.command_log[first:] if j <= len(applied)}
    safe = {k for k, _ in plant.safe_log}  # a loss in the same sample applies 0 V instead
    wrong = {
        j: (u, applied[j - 1]) for j, u in last.items() if j not in safe and applied[j - 1] != u
    }
    assert last and not wrong, f'sample: (command, applied) {wrong}'


def test_dead_or_frozen_controller_gets_the_safe_output_within_the_lease(tmp_path):
    """
    Check that a frozen, then a dead, controller process gets the safe output within the lease.

    Loss count and order are exact: one loss per fault.  A controller resumed after SIGSTOP works
    through the measurements of its frozen time first; if that takes longer than the lease, its
    liveliness lapses again while it catches up, which is right (its decisions are stale) but is
    no fault of the test's making: such losses are allowed only between SIGCONT and the moment it
    has decided on the sample at which it was resumed.
    """
    lease = 0.5
    priority = raise_priority()
    dom = Domain(dict(QUIET, command_lease_s=lease))
    procs = []
    try:
        procs.append(ControllerProcess(dom, tmp_path, 'controller1', udp_only=True, nice=True))
        plant = dom.add(PlantNode(context=dom.context))
        dom.add(ObserverNode(context=dom.context))
        witness = Witness(dom)
        assert dom.spin_until(
            lambda: plant.commands_received >= 1 and plant.k > 50, timeout=HANG_S
        ), 'loop did not start:\n' + procs[0].output()
        assert plant.controller_alive and plant.u_q != 0.0
        assert not procs[0].uses_shared_memory(), 'the controller was to use UDP only'

        # event-triggered silence (no noise, constant reference: nothing to send) is not a fault:
        # wait for a silence of 3 leases (the transient after the start may send for a while)
        def silent_for():
            return time.monotonic() - witness.commands[-1][0]

        assert dom.spin_until(lambda: silent_for() > 3 * lease, timeout=HANG_S)
        assert plant.controller_lost == 0 and plant.u_q != 0.0 and plant.controller_alive

        results = {}
        # frozen (SIGSTOP: every thread of the process stops, as a hung machine would)
        t0 = time.monotonic()
        os.kill(procs[0].pid, signal.SIGSTOP)
        results['SIGSTOP'] = _time_to_safe(dom, plant, witness, t0, 1, lease)
        n_before = plant.commands_received
        k_resumed = plant.k
        t_resumed = time.monotonic()
        os.kill(procs[0].pid, signal.SIGCONT)
        # back: it works through its backlog and sends; the plant applies what arrives
        assert dom.spin_until(
            lambda: (
                plant.controller_alive
                and plant.decided_k >= k_resumed
                and plant.commands_received > n_before
            ),
            timeout=HANG_S,
        )
        t_caught_up = time.monotonic()
        catch_up_losses = [t for _, t in plant.safe_log[1:]]
        assert all(t_resumed < t <= t_caught_up for t in catch_up_losses), plant.safe_log
        _applies_what_arrives(dom, plant, first=n_before)

        # dead (SIGKILL), then a new controller process
        t0 = time.monotonic()
        procs[0].kill()
        losses = 2 + len(catch_up_losses)
        results['SIGKILL'] = _time_to_safe(dom, plant, witness, t0, losses, lease)
        n_before = plant.commands_received
        procs.append(ControllerProcess(dom, tmp_path, 'controller2', udp_only=True, nice=True))
        assert dom.spin_until(
            lambda: plant.controller_alive and plant.commands_received > n_before, timeout=HANG_S
        ), 'restarted controller sent nothing:\n' + procs[1].output()
        assert not procs[1].uses_shared_memory(), 'the controller was to use UDP only'
        _applies_what_arrives(dom, plant, first=n_before)
        s = plant.summary()
        assert s['controller_lost'] == losses and s['commands_lost'] == 0
        assert s['tripped'] is False
        print(f'losses while the resumed controller caught up: {len(catch_up_losses)}')
        for what, (t_plant, t_wire) in results.items():
            print(
                f'{what}: safe output {t_plant:.3f} s after the fault (plant), '
                f'on the wire {t_wire:.3f} s '
                f'(lease {lease} s)'
            )
            # the requirement is the plant's: u_q = 0 from its next sample, within the lease;
            # the witness's arrival time adds this test process's own latency (printed only)
            assert 0.0 < t_plant <= lease + LEASE_MARGIN_S and t_wire >= t_plant
    finally:
        for p in procs:
            if p.popen.poll() is None:
                os.kill(p.pid, signal.SIGCONT)
        for p in procs:
            p.stop()
        dom.close()
        restore_priority(priority)


def test_hung_controller_gets_the_safe_output_within_the_lease(tmp_path):
    """
    Check that a hung controller gets the safe output within the lease.

    A controller whose callbacks are stuck (process and DDS threads alive) stops asserting its
    MANUAL_BY_TOPIC liveliness; the plant goes to 0 V within the lease.
    """
    lease = 0.5
    priority = raise_priority()
    dom = Domain(dict(QUIET, command_lease_s=lease))
    proc = None
    try:
        script = os.path.join(os.path.dirname(os.path.abspath(__file__)), 'hung_controller.py')
        proc = ControllerProcess(
            dom, tmp_path, 'hung_controller', udp_only=True, script=script, nice=True
        )
        plant = dom.add(PlantNode(context=dom.context))
        dom.add(ObserverNode(context=dom.context))
        witness = Witness(dom)
        assert dom.spin_until(
            lambda: plant.commands_received >= 1 and plant.k > 50, timeout=HANG_S
        ), 'loop did not start:\n' + proc.output()
        assert not proc.uses_shared_memory(), 'the controller was to use UDP only'
        dom.spin_for(2 * lease)
        assert plant.controller_lost == 0 and plant.u_q != 0.0
        t0 = time.monotonic()
        os.kill(proc.pid, signal.SIGUSR1)
        t_plant, t_wire = _time_to_safe(dom, plant, witness, t0, 1, lease)
        print(
            f'hung callback: safe output {t_plant:.3f} s after the hang (plant), '
            f'on the wire {t_wire:.3f} s'
        )
        assert 0.0 < t_plant <= lease + LEASE_MARGIN_S and t_wire >= t_plant
    finally:
        if proc is not None:
            proc.kill()
        dom.close()
        restore_priority(priority)


# ---- bursts: no lost actuation in paced mode ----------------------------------------------------


def test_no_lost_actuation_in_a_burst_across_processes_paced(tmp_path):
    # m = 0: every sample fires (with the shipped m = 0.2 a step fires at most ~10 samples in a
    # row); the reference step makes the values swing across the voltage range
    overrides = {
        'duration_s': 0.05,
        'time_mode': 'paced',
        'real_time_factor': PACED_RTF * 2,  # 200 samples/s, 5 s
        'm': 0.0,
        'reference_times_s': [0.0, 0.02],
        'reference_speed_rpm': [500.0, 1500.0],
    }
    dom = Domain(overrides)
    proc = None
    try:
        proc = ControllerProcess(dom, tmp_path)
        plant = dom.add(PlantNode(context=dom.context))
        dom.add(ObserverNode(context=dom.context))
        witness = Witness(dom)
        assert dom.spin_until(lambda: plant.finished, timeout=90), (
            'paced run did not finish:\n' + proc.output()
        )
        assert dom.spin_until(
            lambda: (
                plant.commands_received == len(witness.commands) == plant.decided_triggers
                and plant.decided_k >= plant.k
            ),
            timeout=10,
        )
        dom.spin_for(0.3)
        assert proc.stop() == 0
        triggers = proc.triggers_in_summary()
        print([line for line in proc.output().splitlines() if 'summary' in line])
        s = plant.summary()
        print(
            'burst: {} triggers over {} samples, plant received {}, witness saw {}, '
            'lag median/max {}/{} samples'.format(
                triggers,
                s['samples'],
                s['commands_received'],
                len(witness.commands),
                s.get('controller_lag_samples_median'),
                s.get('controller_lag_samples_max'),
            )
        )
        assert (
            triggers == s['controller_triggers'] == s['commands_received'] == len(witness.commands)
        )
        assert s['commands_lost'] == 0 and s['controller_lost'] == 0
        # hundreds of consecutive samples fired: one command applied per sample.  Judged on the
        # samples the controller decided with estimates (a loaded host makes it skip samples or
        # hold its command on stale estimates; m = 0 fires on every decided sample that is not
        # pinned at the voltage limit)
        out = proc.output()
        samples_total = int(re.search(r'controller summary: samples_total=(\d+)', out).group(1))
        stale = int(re.search(r'stale_estimate_samples=(\d+)', out).group(1))
        decided = samples_total - stale
        applied_at = [k for k, _ in plant.command_log]
        assert decided >= 100, out
        assert triggers >= 0.9 * decided and np.all(np.diff(applied_at) >= 0)
        assert [u for _, u in witness.commands] == [u for _, u in plant.command_log]
    finally:
        if proc is not None:
            proc.kill()
        dom.close()
