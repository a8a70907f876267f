# SPDX-FileCopyrightText: 2026 nt_event_control maintainers
# SPDX-License-Identifier: Apache-2.0

"""
A broken or hostile publisher against the observer and the controller, in process.

A seeded generator interleaves a valid closed loop (the core's PMSM, driven by the commands the
controller sends) with bursts of hostile ``joint_states`` and ``disturbance_estimates``: stamps
an hour or 1,999 samples ahead, near the int32 limit, behind, repeated, nanosec >= 1e9,
negative; values +-1e308, NaN, inf, -0.0, NaN in the ``_u_q`` entry, plausible-looking ones;
names of 100 kB, missing entries, short arrays; confirmed hostile timelines (three consistent
messages), ratchets within the gap tolerance; estimates out of layout, extreme, ahead, behind.

Asserted, from counts and states (never from wall time):

* every command is finite and within the voltage limit, and is one the controller decided on a
  sample whose message passed every check (traceable);
* every published estimate is finite and within the controller's bounds;
* bounded work per message: the observer never steps more than ``max_gap_samples`` for one
  message, the controller's stores stay within their caps;
* after every hostile burst the valid samples are decided again, and estimated again, within a
  bound derived from the rules (confirmation, gap tolerance, estimate timeout);
* both nodes still answer parameter calls; log lines stay short and throttled.

``NT_FUZZ_SEED`` and ``NT_FUZZ_EPISODES`` run other or longer streams.
"""

import faulthandler
import math
import os
import random
import time

import domains
from nt_event_control.core.build import build_plant
from nt_event_control.core.params import read_params_file
from nt_event_control.core.params import resolve
from nt_event_control.nodes.contract import QOS_COMMAND
from nt_event_control.nodes.contract import QOS_DECIDED
from nt_event_control.nodes.contract import QOS_ESTIMATES
from nt_event_control.nodes.contract import QOS_MEASUREMENT
from nt_event_control.nodes.contract import sample_index
from nt_event_control.nodes.contract import sample_ns
from nt_event_control.nodes.contract import stamp_to_ns
from nt_event_control.nodes.contract import TIMELINE_CONFIRM_MESSAGES
from nt_event_control.nodes.controller_node import ControllerNode
from nt_event_control.nodes.controller_state import QOS_STATE
from nt_event_control.nodes.inputs import ECHO_CHARS
from nt_event_control.nodes.observer_node import ObserverNode
from nt_event_control.nodes.runner import make_executor
import pytest
from rcl_interfaces.srv import GetParameters
from rcl_interfaces.srv import SetParameters
import rclpy
from rclpy.parameter import Parameter
from rclpy.serialization import deserialize_message
from ros_helpers import PMSM_YAML
from ros_helpers import RosContext
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray
from std_msgs.msg import UInt64MultiArray


FS = 20000.0
MAX_GAP = 20  # max_gap_samples for this test (the default is 50)
TIMEOUT = 10  # estimate_timeout_samples
OVERRIDES = {
    'max_gap_samples': MAX_GAP,
    'estimate_timeout_samples': TIMEOUT,
    'estimate_loss_policy': 'hold_command',
}
LABELS = ['z_1_2', 'z_1_3', 'z_2_2']
SEED = int(os.environ.get('NT_FUZZ_SEED', '15'))
EPISODES = int(os.environ.get('NT_FUZZ_EPISODES', '100'))
HANG_S = 60.0  # hang guard of each wait (a hung node fails the test, it does not block it)


class RecordingLogger:
    """Stands in for a node logger in RejectCounter / ThrottledLog: keeps the lines."""

    def __init__(self):
        self.lines = []

    def warning(self, text, **kw):
        self.lines.append(text)

    error = info = warning


def stamp(msg, ns):
    msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(int(ns), 1_000_000_000)


def measurement(k=None, speed=0.0, i_q=0.0, u_q=0.0, names=('motor', 'motor_u_q'), ns=None):
    m = JointState()
    stamp(m, sample_ns(k, FS) if ns is None else ns)
    m.name = list(names)
    m.position = [0.0, math.nan][: len(names)]
    m.velocity = [speed, math.nan][: len(names)]
    m.effort = [i_q, u_q][: len(names)]
    return m


def estimates(k, values=(0.0, 0.0, 0.0), names=LABELS, ns=None):
    e = JointState()
    stamp(e, sample_ns(k, FS) if ns is None else ns)
    e.name = list(names)
    e.position = [float(v) for v in values]
    return e


class Hostile:
    """The generator of hostile bursts; each item is (topic, message, passes_every_check)."""

    def __init__(self, rng):
        self.rng = rng
        self.timelines = 0  # hostile timelines sent (3 consistent messages each)
        self.ratchets = 0

    def burst(self, k):
        """Return a burst of hostile messages around the valid sample clock k."""
        rng = self.rng
        r = rng.random
        ok_speed = lambda: rng.uniform(-800.0, 800.0)  # noqa: E731  plausible values
        ok_iq = lambda: rng.uniform(-90.0, 90.0)  # noqa: E731
        ok_u = lambda: rng.uniform(-13.8, 13.8)  # noqa: E731
        classes = [
            # the class 1: an hour ahead, and near the int32 limit
            lambda: [('m', measurement(k + 3600 * 20000, ok_speed(), ok_iq(), ok_u()), True)],
            lambda: [('m', measurement(ns=(2**31 - 1) * 10**9, speed=1.0), True)],
            # class 2: finite extremes, non-finite, -0.0, NaN in the _u_q entry
            lambda: [('m', measurement(k + 1, rng.choice([1e308, -1e308, 1e300]), 0.0), False)],
            lambda: [('m', measurement(k + 1, 0.0, rng.choice([1e308, -1e308]), 1.0), False)],
            lambda: [('m', measurement(k + 1, 1.0, 1.0, rng.choice([1e308, 1e30])), False)],
            lambda: [('m', measurement(k + 1, math.nan, 0.0), False)],
            lambda: [('m', measurement(k + 1, 0.0, -math.inf), False)],
            lambda: [('m', measurement(k + 1, 0.0, 0.0, math.nan), False)],
            lambda: [('m', measurement(k + 1, -0.0, -0.0, -0.0), True)],
            # class 3: a little ahead (1,999 samples) and estimates ahead
            lambda: [('m', measurement(k + 1999, ok_speed(), ok_iq(), ok_u()), True)],
            lambda: [('e', estimates(k + 1999, (7e4, 0.0, 0.0)), True)],
            lambda: [('e', estimates(k + rng.randint(1, 900), (1e6, -1e8, 1e8)), True)],
            # class 4: clock resets (one message, and three that confirm a hostile timeline)
            lambda: [('m', measurement(rng.randint(0, max(0, k - 2100)), 1.0, 0.0), True)],
            lambda: self._timeline(rng.randint(0, max(0, k - 2100))),
            lambda: self._timeline(k + rng.randint(MAX_GAP + 1, 5000)),
            # class 5: log flooding (100 kB names)
            lambda: [('m', measurement(k + 1, names=('x' * 100_000, 'y' * 100_000)), False)],
            lambda: [('e', estimates(k + 1, names=['z' * 100_000] * 3), False)],
            # stamps that are no time
            lambda: [('m', measurement(ns=sample_ns(k + 1, FS) // 10**9 * 10**9), True)],
            lambda: [('m', self._nanosec(measurement(k + 1)), False)],
            lambda: [('m', self._negative(measurement(k + 1)), False)],
            # layouts
            lambda: [('m', measurement(k + 1, 1.0, 1.0, names=('motor',)), False)],
            lambda: [('m', self._swapped(measurement(k + 1, ok_speed(), ok_iq(), ok_u())), True)],
            lambda: [('m', self._short(measurement(k + 1)), False)],
            lambda: [('e', estimates(k + 1, (0.0, 0.0)), False)],
            lambda: [('e', estimates(k + 1, names=['a', 'b', 'c']), False)],
            lambda: [('e', estimates(k + 1, (math.nan, 0.0, 0.0)), False)],
            lambda: [('e', estimates(k + 1, (1e308, 0.0, 0.0)), False)],
            # duplicates, behind, a ratchet within the gap tolerance
            lambda: [('m', measurement(max(0, k - rng.randint(0, 30)), ok_speed()), True)],
            lambda: [('e', estimates(max(0, k - rng.randint(0, 30))), True)],
            lambda: self._ratchet(measurement(k - 1 + MAX_GAP, ok_speed(), ok_iq(), ok_u())),
        ]
        out = []
        for _ in range(1 + int(r() * 24)):
            out += rng.choice(classes)()
        return out

    def _timeline(self, k0):
        rng = self.rng
        self.timelines += 1
        return [
            ('m', measurement(k0 + j, rng.uniform(-50, 50), rng.uniform(-2, 2), 0.5), True)
            for j in range(TIMELINE_CONFIRM_MESSAGES)
        ]

    def _ratchet(self, m):
        self.ratchets += 1  # accepted (within the gap tolerance): the valid stream resyncs back
        return [('m', m, True)]

    @staticmethod
    def _nanosec(m):
        m.header.stamp.nanosec = 1_000_000_000 + m.header.stamp.nanosec % 1000
        return m

    @staticmethod
    def _negative(m):
        m.header.stamp.sec = -1
        return m

    @staticmethod
    def _swapped(m):
        m.name = m.name[::-1]  # entries are found by name, not by position
        m.position, m.velocity, m.effort = m.position[::-1], m.velocity[::-1], m.effort[::-1]
        return m

    @staticmethod
    def _short(m):
        m.effort = [1.0]
        return m


def sample_of(msg) -> int:
    return sample_index(stamp_to_ns(msg.header.stamp), FS)


class Tap:
    """Stands in for the observer's publisher: records (sample, estimates), then publishes."""

    def __init__(self, pub, out):
        self.pub, self.out = pub, out

    def publish(self, msg):
        # the observer publishes bytes (nodes/wire.py): the message as a subscriber gets it
        m = deserialize_message(msg, JointState) if isinstance(msg, bytes) else msg
        self.out.append((sample_of(m), list(m.position)))
        self.pub.publish(msg)


class Loop:
    """Observer + controller under test, and the io node that plays plant and attacker."""

    def __init__(self, ctx):
        self.obs = ObserverNode(context=ctx)
        self.ctrl = ControllerNode(context=ctx)
        self.logs = []
        for node in (self.obs, self.ctrl):
            rec = RecordingLogger()
            node.rejects.logger = rec
            node.log_once.logger = rec
            self.logs.append(rec)
        self.io = rclpy.create_node('fuzzer', context=ctx)
        self.pub_m = self.io.create_publisher(JointState, 'joint_states', QOS_MEASUREMENT)
        # hostile estimates go out through the observer's own writer (a broken observer): one
        # writer per input, a second estimates writer would be a fault (test_second_writer_...)
        self.pub_e = self.obs.pub
        self.commands, self.decided, self.published = [], [], []  # published: (k, estimates)
        self.io.create_subscription(
            Float64MultiArray,
            'u_q_command',
            lambda m: self.commands.append(m.data[0]),
            QOS_COMMAND,
        )
        self.io.create_subscription(
            UInt64MultiArray,
            'lockstep/decided',
            lambda m: self.decided.append(m.data[0]),
            QOS_DECIDED,
        )
        self.ex = make_executor(context=ctx)
        for n in (self.obs, self.ctrl, self.io):
            self.ex.add_node(n)
        self.sent_m = self.sent_e = 0
        assert self.spin_until(
            lambda: (
                self.pub_m.get_subscription_count() >= 2
                and self.obs.pub.get_subscription_count() >= 1
            )
        )
        self.obs.pub = Tap(self.obs.pub, self.published)  # what the observer publishes

    def spin_until(self, cond, timeout=HANG_S):
        end = time.monotonic() + timeout
        while not cond() and time.monotonic() < end:
            self.ex.spin_once(timeout_sec=0.01)
        return cond()

    def send(self, topic, msg):
        if topic == 'm':
            self.pub_m.publish(msg)
            self.sent_m += 1
        else:
            self.pub_e.publish(msg)
            self.sent_e += 1

    def barrier(self):
        """Wait until both nodes have taken every message sent so far (a hang guard)."""
        c = self.ctrl.received
        assert self.spin_until(
            lambda: (
                self.obs.received == self.sent_m
                and c['joint_states'] == self.sent_m
                # the observer publishes once per accepted sample and once per re-offer (an
                # exact repeat of the last accepted measurement)
                and c['disturbance_estimates']
                == self.sent_e + self.obs.samples + self.obs.reoffers
            )
        ), (self.obs.received, dict(c), self.sent_m, self.sent_e, self.obs.samples)


def test_hostile_streams_never_actuate_nan_lock_out_or_hang():
    faulthandler.dump_traceback_later(600, exit=True)  # a hung callback ends the run, loudly
    t_start = time.monotonic()
    rng = random.Random(SEED)
    hostile = Hostile(rng)
    params = resolve(read_params_file(PMSM_YAML), {'speed_noise_rpm': 3.0})
    plant = build_plant(params)
    v_lim = plant.voltage_limit
    # a domain of its own: its writers, until its participant is gone, would be second writers
    # on the loop topics of the tests after it (one writer per input)
    with RosContext(OVERRIDES, domain_id=domains.private()) as ctx:
        loop = Loop(ctx)
        ctrl, obs = loop.ctrl, loop.obs
        passes = set()  # stamps (samples) of every message that passes every check
        k = 5000  # the valid timeline starts at 0.25 s: restarts far back are possible from it
        u_applied = 0.0
        recovery = []  # (first valid sample after a burst, last decided, last estimated)
        n_valid = n_hostile = 0
        n_outside = 0  # plausible hostile measurements outside the gap tolerance of the clock

        def valid_run(n):
            nonlocal k, u_applied, n_valid
            for j in range(n):
                if j % 8 == 0:
                    loop.barrier()
                u = loop.commands[-1] if loop.commands else 0.0
                speed, i_q = plant.measure()
                loop.send('m', measurement(k, speed, i_q, u_applied))
                passes.add(k)
                u_applied, _ = plant.advance(u, k / FS)
                k += 1
                n_valid += 1
            loop.barrier()

        valid_run(60)
        assert loop.decided and ctrl.counters()['commands_total'] > 0
        # valid samples after hostile ones are decided again within this many: a confirmed
        # break (3 messages), then at worst the estimate timeout (a decision without estimates)
        bound = 3 + TIMEOUT + 2
        assert TIMELINE_CONFIRM_MESSAGES == 3
        for _ in range(EPISODES):
            for topic, msg, ok in hostile.burst(k):
                loop.send(topic, msg)
                n_hostile += 1
                if ok and topic == 'm':
                    passes.add(sample_of(msg))
                    n_outside += not k <= sample_of(msg) <= k - 1 + MAX_GAP
            loop.barrier()
            first = k
            valid_run(bound + 1)  # samples first .. first + bound
            recovery.append((first, ctrl.last_k, loop.published[-1][0], obs.clock.last))
            valid_run(rng.randint(0, 30))
        # -- every command finite, within the limit and traceable to an accepted sample
        assert loop.spin_until(lambda: len(loop.commands) == ctrl.totals['commands'])
        assert len(loop.commands) == len(ctrl.decisions) > 0
        for u, (kd, ud) in zip(loop.commands, ctrl.decisions):
            assert math.isfinite(u) and abs(u) <= v_lim and u == ud
            assert kd in passes
        # -- every estimate the observer published is finite and within the controller's bounds
        for _, values in loop.published:
            assert all(
                math.isfinite(v) and abs(v) <= lim for v, lim in zip(values, ctrl.est_limits)
            )
        # -- no single message resets or resyncs a node: each break took 3 consistent messages
        # (a chain of them, then the valid stream's chain back), or a ratchet within the gap
        # tolerance (the valid stream's chain back); stray messages chain by chance at most
        # once per 3
        confirm = 3  # the contract's rule (not the constant: the test checks the constant)
        singles = n_outside - confirm * hostile.timelines
        budget = 2 * (hostile.timelines + singles // confirm) + hostile.ratchets + 1
        for d in (obs.counters(), ctrl.counters()):
            assert d['timeline_restarts'] + d['resyncs'] <= budget, (d, budget)
        # -- after the hostile ones: decided and estimated again within the bound, every time
        for first, decided, estimated, clock in recovery:
            assert decided == estimated == clock == first + bound, (first, decided, estimated)
        # -- bounded work per message
        d_obs, d_ctrl = obs.counters(), ctrl.counters()
        assert 0 < d_obs['observer_steps_max_per_message'] <= MAX_GAP
        assert len(ctrl.pairing.est) <= ctrl.pairing.cap and len(ctrl.pairing.meas) <= TIMEOUT + 1
        assert d_ctrl['non_finite_candidates'] == 0  # nothing non-finite got past the inputs
        assert d_ctrl.get('rejected_implausible') and d_obs.get('rejected_ahead_of_sample_clock')
        assert d_ctrl['triggers_total'] == d_ctrl['commands_total'] == len(loop.commands)
        # -- log lines: short, and at most one per cause per second (plus one per cause)
        elapsed = time.monotonic() - t_start
        for rec, d in zip(loop.logs, (d_obs, d_ctrl)):
            assert max(len(line) for line in rec.lines) <= 6 * ECHO_CHARS
            causes = sum(1 for key in d if key.startswith('rejected_')) + 4
            assert len(rec.lines) <= causes * (math.ceil(elapsed) + 1)
        # -- both nodes still answer parameter calls
        set_m = loop.io.create_client(SetParameters, '/controller/set_parameters')
        get_b = loop.io.create_client(GetParameters, '/observer/get_parameters')
        assert set_m.wait_for_service(timeout_sec=HANG_S) and get_b.wait_for_service(HANG_S)
        f1 = set_m.call_async(
            SetParameters.Request(parameters=[Parameter('m', value=0.3).to_parameter_msg()])
        )
        f2 = get_b.call_async(GetParameters.Request(names=['observer_bandwidth_1']))
        assert loop.spin_until(lambda: f1.done() and f2.done())
        assert f1.result().results[0].successful and ctrl.ctrl.trigger.m == 0.3
        assert f2.result().values[0].double_value == 4500.0
        print(
            f'fuzz seed {SEED}: {n_valid} valid + {n_hostile} hostile messages, '
            f'{len(loop.commands)} commands, {time.monotonic() - t_start:.1f} s; '
            f'observer {d_obs}; controller {d_ctrl}'
        )
        for n in (obs, ctrl, loop.io):
            n.destroy_node()
    faulthandler.cancel_dump_traceback_later()


# ---- the rules one by one (no transport) ----------------------------------------------------


def test_sample_clock_needs_three_consistent_messages_for_a_break():
    from nt_event_control.nodes.inputs import Reject
    from nt_event_control.nodes.inputs import SampleClock

    clock = SampleClock(reset_samples=2000, max_gap=50)
    assert clock.admit(10_100) == ('start', 0)
    assert clock.admit(10_150) == ('next', 50)  # a gap within the tolerance is stepped over

    def cause(k):
        try:
            clock.admit(k)
        except Reject as err:
            return err.cause
        return None

    assert cause(10_150 + 3600 * 20000) == 'ahead_of_sample_clock'  # an hour ahead: rejected
    assert clock.admit(10_151) == ('next', 1)  # and the real stream goes on, not locked out
    assert [cause(k) for k in (12_150, 12_151)] == ['ahead_of_sample_clock'] * 2
    assert clock.admit(12_152) == ('resync', 2001)  # the third consistent message: a resync
    assert [cause(k) for k in (10_152, 10_153)] == ['duplicate_or_out_of_order'] * 2
    assert clock.admit(10_154) == ('resync', -1998)  # the real stream takes the clock back
    assert [cause(k) for k in (3, 4)] == ['clock_jumped_back'] * 2
    assert clock.admit(5) == ('start', 0)  # a restart: three messages far back
    assert clock.starts == 2 and clock.resyncs == 2
    # interleaved streams never take turns: the accepted messages end the other's chain
    for j in range(20):
        assert clock.admit(6 + j) == ('next', 1)
        assert cause(5000 + j) == 'ahead_of_sample_clock'
    assert clock.last == 25
    # a restarted lockstep plant: sample 0 once, then offered again (the same stamp) until decided
    clock = SampleClock(reset_samples=20, max_gap=50)
    assert clock.admit(100) == ('start', 0)
    assert [cause(0), cause(0)] == ['clock_jumped_back'] * 2
    assert clock.admit(0) == ('start', 0) and clock.starts == 2  # the repeats confirmed it


def test_pairing_keys_estimates_by_the_measurement_clock_in_bounded_stores():
    from nt_event_control.nodes.inputs import Pairing
    from nt_event_control.nodes.inputs import Reject

    p = Pairing(timeout=20, max_gap=50, ahead=1000)
    assert p.measurement(10, 'm10') == ('wait', None)
    assert p.estimates(10, 'e10') == 'm10'
    p.decided(10)
    with pytest.raises(Reject) as err:  # one estimates message stamped ahead ...
        p.estimates(10 + 1999, 'hostile')
    assert err.value.cause == 'ahead_of_sample_clock'
    assert p.estimates(11, 'e11') is None  # ... does not make it ignore the next real ones
    assert p.measurement(11, 'm11') == ('fresh', 'e11')
    p.decided(11)
    for j in range(1, 2000):  # a flood of estimates ahead: kept within the window only
        try:
            p.estimates(11 + j, j)
        except Reject:
            pass
    assert len(p.est) <= p.cap == 1000 + 20 + 50 + 2
    with pytest.raises(Reject):
        p.estimates(11, 'again')  # a duplicate of a decided sample
    # no estimates for more than the timeout (the observer silent): stale
    q = Pairing(timeout=5, max_gap=50)
    assert q.measurement(0, 'm') == ('wait', None)
    assert [q.measurement(k, 'm')[0] for k in range(1, 8)] == ['wait'] * 5 + ['stale'] * 2
    assert len(q.meas) <= 6


def test_parse_rejects_implausible_values_bad_stamps_and_cuts_echoes():
    from nt_event_control.core.build import pmsm_parameters
    from nt_event_control.core.plausibility import measurement_limits
    from nt_event_control.nodes.inputs import parse_measurement
    from nt_event_control.nodes.inputs import parse_sample
    from nt_event_control.nodes.inputs import Reject

    params = resolve(read_params_file(PMSM_YAML))
    lim = measurement_limits(pmsm_parameters(params), params['input_speed_limit_multiple'])
    assert round(lim.speed_rad_s, 1) == 860.2 and round(lim.current_a, 1) == 99.7
    assert round(lim.voltage_v, 2) == 13.99  # V_dc / sqrt(3) + 1 %

    def cause(msg):
        try:
            parse_sample(msg.header.stamp, FS)
            parse_measurement(msg, 'motor', lim)
        except Reject as err:
            assert len(str(err)) <= 4 * ECHO_CHARS
            return err.cause
        return None

    assert cause(measurement(1, 1e308)) == 'implausible'
    assert cause(measurement(1, 0.0, -1e308)) == 'implausible'
    assert cause(measurement(1, 0.0, 0.0, 20.0)) == 'implausible'
    assert cause(measurement(1, 0.0, 0.0, math.nan)) == 'non_finite'  # NaN in _u_q
    assert cause(measurement(1, names=('x' * 100_000, 'y'))) == 'bad_layout'
    assert cause(measurement(1, names=('motor',))) == 'bad_layout'  # no _u_q entry
    assert cause(Hostile._nanosec(measurement(1))) == 'bad_stamp'
    assert cause(Hostile._negative(measurement(1))) == 'bad_stamp'
    speed, i_q, u_q = parse_measurement(measurement(1, -0.0, -0.0, -0.0), 'motor', lim)
    assert math.copysign(1.0, speed) == math.copysign(1.0, i_q) == math.copysign(1.0, u_q) == 1.0


@pytest.mark.parametrize('compiled', [False, True])
def test_no_trigger_rule_holds_a_non_finite_candidate(compiled):
    from nt_event_control.core.compiled import jit
    from nt_event_control.core.trigger import FixedThresholdTrigger
    from nt_event_control.core.trigger import PeriodicTrigger
    from nt_event_control.core.trigger import RelativeAbsoluteTrigger

    for trig in (
        FixedThresholdTrigger(0.2),
        PeriodicTrigger(),
        RelativeAbsoluteTrigger(0.03, 0.5, 0.5),
    ):
        update = (
            (lambda t, w: (jit.generic_kernels().trigger_update(trig.state, t, w), trig.u))
            if compiled
            else trig.update
        )
        assert update(0.0, math.nan) == (False, 0.0)  # not even the first sample fires
        assert update(1e-4, 2.0) == (True, 2.0)
        for bad in (math.nan, math.inf, -math.inf):
            assert update(2e-4, bad) == (False, 2.0) and trig.u == 2.0
        assert trig.count == 1


def test_shipped_observers_cannot_reach_the_controllers_estimate_bounds():
    from nt_event_control.core.build import build_model
    from nt_event_control.core.build import build_observer
    from nt_event_control.core.build import pmsm_parameters
    from nt_event_control.core.plausibility import estimate_limits
    from nt_event_control.core.plausibility import measurement_limits
    from nt_event_control.core.plausibility import observer_reach
    from nt_event_control.core.steady_state import SteadyState

    for name in ('pmsm.yaml', 'simplefoc.yaml', 'pmsm_paper_literal.yaml'):
        params = resolve(read_params_file(os.path.join(os.path.dirname(PMSM_YAML), name)))
        pm = pmsm_parameters(params)
        model = build_model(params)
        lim = measurement_limits(pm, params['input_speed_limit_multiple'])
        reach = observer_reach(build_observer(params, model, compiled=False), pm, lim)
        bounds = estimate_limits(SteadyState(model), model.input_gain, model.u_limit)
        assert all(0 < r < b < math.inf for r, b in zip(reach, bounds)), (name, reach, bounds)


# ---- a second writer on an input (one writer per input) -------------------------------------


def _level(node) -> int:
    status = node.diagnostics.publish()
    return status.level[0], status.message


def test_a_second_writer_on_an_input_is_never_used_and_stops_the_commands():
    """
    Rogue writers on joint_states and disturbance_estimates, each attack of the one-writer rule.

    Per episode a rogue node matches, sends its stream interleaved with the valid one, and
    leaves: a sign-flipped speed between the real samples, a stream 10 or 50 samples ahead
    (stamp capture), estimates up to 1000 samples ahead (forged).  Asserted from counts: while it
    is matched, nothing of that topic is used (every message of it counted ``second_writer``,
    the valid ones included: they cannot be told apart), no command goes out, the controller's
    liveliness is not asserted and /diagnostics is ERROR naming the rogue; after it left the
    valid samples are decided again and a command fires; every command traces to a valid sample.
    """
    rng = random.Random(SEED + 1)
    params = resolve(read_params_file(PMSM_YAML), {'speed_noise_rpm': 3.0})
    plant = build_plant(params)
    # a domain of its own: a writer left in the shared domain by another test is a second writer
    with RosContext(OVERRIDES, domain_id=domains.private()) as ctx:
        loop = Loop(ctx)
        ctrl, obs = loop.ctrl, loop.obs
        k = 5000
        u_applied = 0.0
        valid = set()

        def valid_step(rogue=None):
            nonlocal k, u_applied
            u = loop.commands[-1] if loop.commands else 0.0
            speed, i_q = plant.measure()
            loop.send('m', measurement(k, speed, i_q, u_applied))
            valid.add(k)
            if rogue is not None:
                rogue(k, speed, i_q, u_applied)
            u_applied, _ = plant.advance(u, k / FS)
            k += 1

        for j in range(60):
            valid_step()
            if j % 8 == 0:
                loop.barrier()
        loop.barrier()
        assert ctrl.totals['commands'] > 0 and not ctrl.fault
        kinds = ['interleave', 'capture10', 'capture50', 'forged_estimates'] * 2
        rng.shuffle(kinds)
        for n, kind in enumerate(kinds):
            node = rclpy.create_node(f'rogue_{n}', context=ctx)
            topic = 'disturbance_estimates' if kind == 'forged_estimates' else 'joint_states'
            qos = QOS_ESTIMATES if topic == 'disturbance_estimates' else QOS_MEASUREMENT
            pub = node.create_publisher(JointState, topic, qos)
            loop.ex.add_node(node)
            if topic == 'disturbance_estimates':
                rules = [ctrl.est_writer]
            else:
                rules = [obs.meas_writer, ctrl.meas_writer]
            assert loop.spin_until(lambda: all(r.fault for r in rules) and ctrl.fault)
            before = {id(r): r.counts['second_writer'] for r in rules}
            commands = ctrl.totals['commands']
            received = dict(ctrl.received)
            obs_received = obs.received
            sent = 0

            def rogue(kv, speed, i_q, u):
                nonlocal sent
                if kind == 'interleave':  # sign-flipped speed, stamped 0.4 sample later
                    ns = sample_ns(kv, FS) + int(0.4e9 / FS)
                    pub.publish(measurement(speed=-speed, i_q=-i_q, u_q=u, ns=ns))
                    loop.sent_m += 1
                    sent += 1
                elif kind.startswith('capture'):
                    ahead = int(kind[len('capture'):])
                    pub.publish(measurement(kv + ahead, -speed, -i_q, u))
                    loop.sent_m += 1
                    sent += 1
                else:  # ~3 forged estimates per real sample, up to 1000 samples ahead
                    for a in (1, 500, 1000):
                        pub.publish(estimates(kv + a, (1e3, -1e3, 1e3)))
                        loop.sent_e += 1
                        sent += 1

            for j in range(rng.randint(20, 40)):
                valid_step(rogue)
                if j % 8 == 0:
                    loop.barrier()
            loop.barrier()
            # nothing of the topic used: all of it counted (valid messages included)
            if topic == 'joint_states':
                got = {
                    id(obs.meas_writer): obs.received - obs_received,
                    id(ctrl.meas_writer): ctrl.received['joint_states'] - received['joint_states'],
                }
            else:
                got = {
                    id(ctrl.est_writer): ctrl.received['disturbance_estimates']
                    - received['disturbance_estimates']
                }
            for r in rules:
                assert r.counts['second_writer'] - before[id(r)] == got[id(r)] >= sent
            assert ctrl.totals['commands'] == commands  # no command while contested
            level, message = _level(ctrl)
            assert level == 2 and f'rogue_{n}' in message, message
            if topic == 'joint_states':
                level, message = _level(obs)
                assert level == 2 and f'rogue_{n}' in message, message
            # the rogue leaves: one writer again, decisions and a command come back
            loop.ex.remove_node(node)
            node.destroy_node()
            assert loop.spin_until(lambda: not ctrl.fault and not any(r.fault for r in rules))
            for j in range(3 + TIMEOUT + 2 + 1 + MAX_GAP):
                valid_step()
                if j % 8 == 0:
                    loop.barrier()
            loop.barrier()
            assert ctrl.last_k == k - 1, (kind, ctrl.last_k, k)
            assert ctrl.totals['commands'] > commands, kind  # the first decision fired
        assert loop.spin_until(lambda: len(loop.commands) == ctrl.totals['commands'])
        for u, (kd, ud) in zip(loop.commands, ctrl.decisions):
            assert kd in valid and u == ud and math.isfinite(u)
        d = ctrl.counters()
        assert d['input_faults_writer'] == len(kinds)
        assert d['joint_states_second_writer'] > 0 and d['estimates_second_writer'] > 0
        print(f'second writers: {d}')
        for nd in (obs, ctrl, loop.io):
            nd.destroy_node()


def test_a_contested_sample_clock_holds_the_safe_output_and_says_so_on_the_state_topic():
    """
    Stamp capture by the followed writer itself: no second writer to blame, the clock is.

    The one writer sends, beside each real sample k, a sign-flipped one stamped 50 samples
    ahead.  Asserted from what the controller did: the clock is contested, no command goes out
    while it is, /diagnostics is ERROR naming the contested clock, the cause is counted, and
    ~/controller_state says so (``input_fault`` 1, no candidate, no command in force); once the
    real stream alone has been confirmed, decisions and a command come back and the state says
    ``input_fault`` 0 again.
    """
    params = resolve(read_params_file(PMSM_YAML), {'speed_noise_rpm': 3.0})
    plant = build_plant(params)
    with RosContext(OVERRIDES, domain_id=domains.private()) as ctx:
        loop = Loop(ctx)
        ctrl = loop.ctrl
        states = []
        loop.io.create_subscription(
            JointState,
            '/controller/controller_state',
            lambda m: states.append((sample_of(m), dict(zip(m.name, m.position)))),
            QOS_STATE,
        )
        assert loop.spin_until(lambda: ctrl.state._pub.get_subscription_count() >= 1)
        k = 5000
        u_applied = 0.0

        def step(ahead=0, n=1):
            nonlocal k, u_applied
            for j in range(n):
                u = loop.commands[-1] if loop.commands else 0.0
                speed, i_q = plant.measure()
                loop.send('m', measurement(k, speed, i_q, u_applied))
                if ahead:
                    loop.send('m', measurement(k + ahead, -speed, -i_q, u_applied))
                u_applied, _ = plant.advance(u, k / FS)
                k += 1
                if j % 8 == 0:
                    loop.barrier()
            loop.barrier()

        step(n=60)
        assert ctrl.totals['commands'] > 0 and not ctrl.fault
        commands = ctrl.totals['commands']
        step(ahead=50, n=80)
        assert ctrl.clock_contest.contested and ctrl.fault
        assert ctrl.totals['commands'] == commands  # nothing sent while contested
        level, message = _level(ctrl)
        assert level == 2 and 'contested' in message, message
        captured_to = k + 50
        step(n=50 + 10 + 3 + TIMEOUT + 2 + MAX_GAP + 1)  # past the captured stamps, confirmed
        assert not ctrl.fault and not ctrl.clock_contest.contested
        assert ctrl.totals['commands'] > commands  # the first decision fired
        assert ctrl.counters()['input_faults_clock_contested'] == 1
        assert loop.spin_until(lambda: len(states) >= ctrl.state.published)
        faulted = [(kk, v) for kk, v in states if v['input_fault'] == 1.0]
        assert faulted, 'no state message during the contest'
        for kk, v in faulted:
            assert math.isnan(v['candidate_w_v']) and math.isnan(v['held_u_v']), (kk, v)
            assert v['fired'] == 0.0 and v['fired_in_window'] == 0.0, (kk, v)
        last_k, last = states[-1]
        assert last['input_fault'] == 0.0 and last_k > captured_to
        assert math.isfinite(last['held_u_v'])
        print(f'state messages in the contest: {len(faulted)} of {len(states)}')
        for nd in (loop.obs, ctrl, loop.io):
            nd.destroy_node()


def test_a_contested_sample_clock_is_told_from_timeline_breaks():
    from nt_event_control.nodes.inputs import ClockContest
    from nt_event_control.nodes.inputs import CONTEST_CLEAR_MESSAGES
    from nt_event_control.nodes.inputs import CONTEST_STRIKES

    assert CONTEST_STRIKES == 7 and CONTEST_CLEAR_MESSAGES == 10
    c = ClockContest()
    # two timeline breaks in a row (each rejected twice before it is confirmed): no contest
    for cause in ('clock_jumped_back', 'clock_jumped_back'):
        assert not c.rejected(cause)
    c.accepted()
    for cause in ('clock_jumped_back', 'clock_jumped_back'):
        assert not c.rejected(cause)
    c.accepted()
    assert not c.contested
    # non-clock causes never count
    assert not any(c.rejected('non_finite') for _ in range(20)) and not c.contested
    # a capture: each real sample rejected, the writer ahead accepted between (the four
    # rejections above still count: fewer than 10 accepted since)
    began = [c.rejected('duplicate_or_out_of_order') or c.accepted() for _ in range(3)]
    assert began == [False, False, True] and c.contested and c.episodes == 1
    # one consistent stream confirmed: 10 accepted in a row end it, not 9
    assert not any(c.accepted() for _ in range(CONTEST_CLEAR_MESSAGES - 1))
    assert c.contested and c.accepted() and not c.contested
    # and the strikes start over after a clean run
    assert not any(c.rejected('ahead_of_sample_clock') for _ in range(CONTEST_STRIKES - 1))
    assert c.rejected('ahead_of_sample_clock') and c.episodes == 2
