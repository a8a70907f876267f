# SPDX-FileCopyrightText: 2026 nt_event_control maintainers
# SPDX-License-Identifier: Apache-2.0

"""
Simulated PMSM plant node: the time source of a simulated run.

Publishes one ``joint_states`` message per sample and ``/clock``; applies each
``u_q_command`` from the sample after it arrives.  Two time modes:

* ``lockstep``: advance sample k -> k+1 only after ``lockstep/decided`` says the
  controller has decided on sample k *and* all the commands it counted have
  arrived, so a run is deterministic and equals the offline simulator; a sample
  still undecided ``lockstep_reoffer_s`` after it was offered is published again,
  unchanged (the start-up handshake of the topic contract: a message lost to an
  endpoint that had not matched yet cannot stall the loop);
* ``paced``: advance at ``real_time_factor`` simulated seconds per wall second
  whatever the controller does.  Every sample's decision latency is measured
  (:mod:`.latency`): from the wall instant the sample is due, t_0 + k / (fs x
  real_time_factor), to the receipt of ``lockstep/decided`` for it; p50 / p99 / max
  and the samples never decided are in the summary and on /diagnostics, and so is the
  controller's lag in samples (the plant's sample minus the decided one, at each
  decision), all per sample in fixed-size histograms.  The samples due are published by
  a timer every sample of wall time (at most every 0.25 ms, at least every 1 ms); how late
  that publishes them (``publish_late_ms_*``) is part of the latency.

The physics is :class:`nt_event_control.core.pmsm.PMSMPlant`, the same object
the offline simulator integrates.

Faults (``doc/faults_and_safety.md``).  The safe state is the drive **off**: all inverter
switches open, the motor coasts (:class:`~nt_event_control.core.pmsm.PMSMPlant`, ``enabled``;
i_q decays to 0 and stays there while the back-EMF is within the DC link), as SimpleFOC's
``ME0`` (``motor.disable()``) leaves a driver with an enable pin.  It is not 0 V, which would
short the windings and brake.

* **dead or frozen controller**: the ``u_q_command`` subscription requests a DDS
  liveliness lease of ``command_lease_s``; when no publisher of the topic is
  alive any more (its alive count drops to 0 after having been > 0) the plant
  disables the drive from the next sample, logs one error and counts it; the next
  command that arrives enables it again and applies.  Event-triggered
  silence is *not* a fault: the controller's DDS participant keeps asserting
  liveliness while it sends nothing;
* **before the first command, late join / restart**: the topic is volatile, so the plant
  receives no old command; the drive stays disabled until the next trigger (in lockstep the
  command of sample 0 arrives before sample 0 is integrated, as offline);
* **over-current**: the simulated drive trips above ``overcurrent_trip_multiple``
  x rated current and latches off (logged once, ``tripped`` in the summary).

While the drive is off the measurement's applied u_q is 0 V (what the inverter applies).
"""

from __future__ import annotations

import math
import time

from rclpy.clock import Clock as RosClock
from rclpy.clock import ClockType
from rclpy.node import Node
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray
from std_msgs.msg import UInt64MultiArray

from .contract import COMMAND_LEASE_OFFERED_S
from .contract import CommandLiveliness
from .contract import ns_to_stamp
from .contract import qos_command_subscription
from .contract import QOS_DECIDED
from .contract import QOS_MEASUREMENT
from .contract import sample_ns
from .contract import TOPIC_COMMAND
from .contract import TOPIC_DECIDED
from .contract import TOPIC_ESTIMATES
from .contract import TOPIC_MEASUREMENT
from .diagnostics import declare_period
from .health import plant_diagnostics
from .history import declare_record
from .history import history
from .latency import DecisionLatency
from .parameters import declare_core_parameters
from .parameters import StartupError
from .realtime import declare_realtime
from .runner import run_node
from .wire import command_layout
from .wire import decided_layout
from .wire import measurement_layout
from .wire import raw_callback
from .writers import declare_writer_parameter
from .writers import OneWriter
from ..core.build import build_plant
from ..core.errors import ParameterError
from ..core.params import PLANT
from ..histogram import LogHistogram


# the applied u_q the plant reports while its drive is off (no live controller, before the first
# command, tripped): the drive is disabled and coasts, it applies nothing
SAFE_U_Q_V = 0.0
SAFE_STATE = 'drive disabled (all switches off: it coasts, i_q -> 0)'
# paced: the timer that publishes the samples due runs every sample of wall time, but not more
# often than every 0.25 ms (a Python timer callback costs tens of us) nor less than every 1 ms
PACED_TICK_MIN_S = 0.25e-3
PACED_TICK_MAX_S = 1e-3


class PlantNode(Node):
    """The simulated motor behind the topic contract."""

    def __init__(self, **kwargs):
        super().__init__('plant', **kwargs)
        # before declare_core_parameters, whose unknown-override warning would name it
        self.diagnostics_period_s = declare_period(self)
        self.realtime = declare_realtime(self)  # applied by the runner (module realtime)
        self.record_samples = declare_record(self)
        follow = declare_writer_parameter(self, 'command_writer', TOPIC_COMMAND)
        self.params = p = declare_core_parameters(self, PLANT)
        if p['time_mode'] not in ('lockstep', 'paced'):
            raise StartupError(
                f"parameter 'time_mode': must be 'lockstep' or 'paced', got {p['time_mode']!r}"
            )
        try:
            self.plant = build_plant(p)
        except ParameterError as err:
            raise StartupError(str(err)) from None
        self.plant.enabled = False  # until the first command arrives
        if not p['real_time_factor'] > 0 or not math.isfinite(p['real_time_factor']):
            raise StartupError(
                f"parameter 'real_time_factor': must be > 0, got {p['real_time_factor']}"
            )
        if p['clock_every_samples'] < 1:
            raise StartupError(
                f"parameter 'clock_every_samples': must be >= 1, got {p['clock_every_samples']}"
            )
        reoffer = p['lockstep_reoffer_s']
        if not (math.isfinite(reoffer) and reoffer > 0):
            raise StartupError(f"parameter 'lockstep_reoffer_s': must be > 0 s, got {reoffer}")
        if not p['duration_s'] > 0:
            raise StartupError(f"parameter 'duration_s': must be > 0, got {p['duration_s']}")
        lease = p['command_lease_s']
        if not (math.isfinite(lease) and lease >= COMMAND_LEASE_OFFERED_S):
            raise StartupError(
                f"parameter 'command_lease_s': must be >= {COMMAND_LEASE_OFFERED_S} s, "
                f'the liveliness lease the controller offers on {TOPIC_COMMAND} '
                f'(a shorter request is incompatible: no command would arrive), got {lease}'
            )
        self.fs = p['sample_rate_hz']
        self.n_samples = int(round(p['duration_s'] * self.fs)) + 1
        self.lockstep = p['time_mode'] == 'lockstep'

        # the state first: the command writer's check runs as its subscription is made, and its
        # fault handler (a second writer already matched) takes the drive to its safe state
        joint = p['joint_name']
        self._layout = measurement_layout(joint)  # joint_states as bytes (nodes/wire.py)
        self._msg = b''  # the last measurement published
        self._clock_msg = Clock()
        self.k = 0  # the sample whose measurement was published last
        self.u_q = SAFE_U_Q_V  # command in force (V); none before the first one: drive disabled
        self.u_applied = 0.0  # what was applied over [t_{k-1}, t_k)
        self.commands_received = 0
        self.decided_k = -1
        self.decided_triggers = 0
        self.finished = False
        # bounded by record_samples (nodes/history.py): nothing by default, -1 the whole run
        n = self.record_samples
        self.record = {'speed': history(n), 'i_q': history(n), 'u_applied': history(n)}
        self.record['load'] = history(n)
        self.command_log = history(n)  # (sample at which it is applied, u_q)
        self.safe_log = history(n)  # (sample from which 0 V applies, time.monotonic()) per loss
        # paced, per sample, fixed memory: due instant -> lockstep/decided receipt [s], and the
        # lag at each decision (plant sample - decided sample) [samples; 0 lands in underflow]
        self.latency = DecisionLatency()
        self.lag = LogHistogram(low=1.0, high=1e12)
        self.lag_last = None  # plant sample - controller's last decided sample, at the last tick

        self.pub_meas = self.create_publisher(JointState, TOPIC_MEASUREMENT, QOS_MEASUREMENT)
        self.liveliness = CommandLiveliness(
            self,
            self._on_controller_lost,
            'applying commands as they arrive (the drive stays disabled until the next one)',
        )
        self.pub_clock = self.create_publisher(Clock, '/clock', 10)
        # one writer per input (nodes/writers.py): the controller's, or none; while a second
        # writer is matched the drive is disabled (its commands cannot be told apart)
        qos_cmd = qos_command_subscription(lease)
        self.command_writer = OneWriter(
            self,
            TOPIC_COMMAND,
            qos_cmd,
            follow,
            on_fault=self._on_command_writer_fault,
            remember=True,
        )
        self.sub_cmd = self.command_writer.subscribe(
            Float64MultiArray,
            raw_callback(command_layout(), self._on_command, self.get_logger()),
            admit=True,
            liveliness=self._on_command_liveliness,
            incompatible_qos=self._on_command_incompatible,
            message_lost=self._on_command_lost,
        )
        self.sub_decided = self.create_subscription(
            UInt64MultiArray,
            TOPIC_DECIDED,
            raw_callback(decided_layout(), self._on_decided, self.get_logger()),
            QOS_DECIDED,
            raw=True,
        )

        self._ns_per_sample = 1e9 / (p['real_time_factor'] * self.fs)  # wall time per sample
        # the paced timer: one sample of wall time, within [PACED_TICK_MIN_S, PACED_TICK_MAX_S]
        self.paced_tick_s = min(
            PACED_TICK_MAX_S, max(PACED_TICK_MIN_S, self._ns_per_sample * 1e-9)
        )
        # due instant -> publish (the plant's own lateness, inside the latency above) [s]
        self.publish_late = LogHistogram()
        self.commands_lost = 0  # reported by DDS (message_lost); should stay 0
        self.reoffers = 0  # lockstep: samples published again (the start-up handshake)
        self._reoffer_k = None  # the sample offered at the previous re-offer tick
        self._trip_logged = False
        self._started = False
        self._t0 = None
        self.diagnostics = plant_diagnostics(self)
        # Start only when the loop is wired: a volatile first measurement sent before the
        # observer and controller subscribe would be lost and lockstep would never start.
        self._start_timer = self.create_timer(0.01, self._try_start)

    def _loop_ready(self) -> bool:
        # our own endpoints must be matched, not just present in the graph: a volatile first
        # decision or command sent before the match would be lost and lockstep would stall
        return (
            self.pub_meas.get_subscription_count() >= self.params['lockstep_peers']
            and self.sub_decided.get_publisher_count() >= 1
            and self.sub_cmd.get_publisher_count() >= 1
            and self.count_publishers(TOPIC_ESTIMATES) >= 1
            and self.count_subscribers(TOPIC_ESTIMATES) >= 1
        )

    def _try_start(self) -> None:
        if self._started or not self._loop_ready():
            return
        self._started = True
        self._start_timer.cancel()
        if self.lockstep:
            self._publish_measurement()
            # wall time, steady: a sample the loop has not decided is offered again (README,
            # "Lockstep handshake"); after one to two periods without progress
            self.create_timer(
                self.params['lockstep_reoffer_s'],
                self._on_reoffer_tick,
                clock=RosClock(clock_type=ClockType.STEADY_TIME),
            )
        else:
            self._paced_timer = self.create_timer(self.paced_tick_s, self._on_paced_tick)

    # ---- inputs -------------------------------------------------------------------------
    def _on_command(self, msg: Float64MultiArray) -> None:
        self.commands_received += 1
        if len(msg.data) != 1 or not math.isfinite(msg.data[0]):
            self.get_logger().warning(
                f'ignoring malformed u_q_command {list(msg.data)!r}', throttle_duration_sec=1.0
            )
            return
        self.u_q = float(msg.data[0])
        self.plant.enabled = True  # a tripped drive stays off (latched)
        self.command_log.append((self.k + 1, self.u_q))
        if self.lockstep:
            self._try_advance()

    def _on_decided(self, msg: UInt64MultiArray) -> None:
        if len(msg.data) != 2:
            return
        self.decided_k, self.decided_triggers = int(msg.data[0]), int(msg.data[1])
        if self.lockstep:
            self._try_advance()
        elif self._t0 is not None:
            self.latency.decide(self.decided_k, time.monotonic_ns())
            self.lag.add(self.k - self.decided_k)

    @property
    def controller_alive(self) -> bool:
        """Return whether some u_q_command publisher is alive (DDS liveliness)."""
        return self.liveliness.alive

    @property
    def controller_lost(self) -> int:
        """Return the number of times the alive count dropped to 0 after having been alive."""
        return self.liveliness.lost

    def _on_controller_lost(self) -> None:
        self.u_q = SAFE_U_Q_V
        self.plant.enabled = False
        self.safe_log.append((self.k + 1, time.monotonic()))
        lease = self.params['command_lease_s']
        self.get_logger().error(
            f'controller lost: no live {TOPIC_COMMAND} publisher (liveliness lease {lease} s '
            f'expired or publisher gone); safe state from sample {self.k + 1} until a command '
            f'arrives: {SAFE_STATE} (loss {self.controller_lost})'
        )

    def _on_command_liveliness(self, info) -> None:
        self.command_writer.liveliness(info)  # first: which writer is followed
        self.liveliness(info)

    def _on_command_writer_fault(self, text: str) -> None:
        """Go to the safe state now: a second writer on u_q_command (or another one alone)."""
        self.u_q = SAFE_U_Q_V
        self.plant.enabled = False
        self.safe_log.append((self.k + 1, time.monotonic()))
        self.get_logger().error(
            f'{TOPIC_COMMAND}: safe state from sample {self.k + 1}: {SAFE_STATE}, until one '
            f'writer is left and it sends a command'
        )
        if getattr(self, 'diagnostics', None) is not None:
            self.diagnostics.force_update()

    def _on_command_incompatible(self, info) -> None:
        self.get_logger().error(
            f'a {TOPIC_COMMAND} publisher offers QoS incompatible with this plant (policy '
            f"{getattr(info.last_policy_kind, 'name', info.last_policy_kind)}); publishers must "
            f'be reliable with AUTOMATIC liveliness and a lease <= command_lease_s = '
            f"{self.params['command_lease_s']} s (contract.QOS_COMMAND); its commands are not "
            f'received',
            throttle_duration_sec=5.0,
        )

    def _on_command_lost(self, info) -> None:
        self.commands_lost += info.total_count_change
        self.get_logger().error(
            f'{info.total_count_change} {TOPIC_COMMAND} message(s) lost in transport',
            throttle_duration_sec=1.0,
        )

    # ---- time ---------------------------------------------------------------------------
    def _try_advance(self) -> None:
        while (
            not self.finished
            and self.decided_k == self.k
            and self.commands_received >= self.decided_triggers
        ):
            self._advance()

    def _advance(self) -> None:
        """Integrate [t_k, t_{k+1}) with the command in force and publish sample k+1."""
        t = self.k / self.fs
        rec = self.record
        speed, i_q = self.plant.speed, self.plant.i_q
        # the last interval is integrated too (not published), as the offline simulator does, so
        # the record and the clip and trip counts are the simulator's
        u_applied, tl = self.plant.advance(self.u_q, t)
        if self.plant.tripped and not self._trip_logged:
            self._log_trip()
        if self.record_samples:
            rec['speed'].append(speed)
            rec['i_q'].append(i_q)
            rec['load'].append(tl)
            rec['u_applied'].append(u_applied)
        if self.k + 1 >= self.n_samples:
            self.finished = True
            return
        self.u_applied = u_applied
        self.k += 1
        self._publish_measurement()

    def _on_reoffer_tick(self) -> None:
        if self.finished:
            return
        if self._reoffer_k == self.k:  # no progress for a whole period: offer sample k again
            self.reoffers += 1
            self.pub_meas.publish(self._msg)  # unchanged since it was published: same content
            if self.reoffers == 1:
                self.get_logger().info(
                    f'lockstep: sample {self.k} still undecided after '
                    f"{self.params['lockstep_reoffer_s']} s; offered again (and every "
                    f'period until it is decided)'
                )
        self._reoffer_k = self.k

    def _publish_measurement(self) -> None:
        speed, i_q = self.plant.measure()
        ns = sample_ns(self.k, self.fs)
        sec, nanosec = divmod(ns, 1_000_000_000)
        self._msg = self._layout.pack(
            sec, nanosec, self.plant.theta, math.nan, speed, math.nan, i_q, self.u_applied
        )
        if self.k % self.params['clock_every_samples'] == 0:
            ns_to_stamp(ns, self._clock_msg.clock)
            self.pub_clock.publish(self._clock_msg)
        if self._t0 is not None:  # paced: the sample was due at t_0 + k x wall time per sample
            due = self._t0 + int(self.k * self._ns_per_sample)
            self.latency.offer(self.k, due)
            self.publish_late.add(max(0, time.monotonic_ns() - due) * 1e-9)
        self.pub_meas.publish(self._msg)

    def _on_paced_tick(self) -> None:
        now = time.monotonic_ns()
        if self._t0 is None:
            # sample 0 is due at this call's scheduled instant, so that the samples fall due on
            # the timer's later ticks, not just after them (a call runs a little late)
            timer = self._paced_timer
            until = timer.time_until_next_call()
            scheduled = now if until is None else now + until - timer.timer_period_ns
            self._t0 = min(now, scheduled)
            self._publish_measurement()
            return
        target = int((now - self._t0) / self._ns_per_sample)
        while self.k < target and not self.finished:
            self._advance()
        self.lag_last = self.k - self.decided_k

    def _log_trip(self) -> None:
        self._trip_logged = True
        pl = self.plant
        self.get_logger().error(
            f'over-current trip: |i_q| = {abs(pl.trip_i_q_a):.2f} A > {pl.trip_current:.2f} A '
            f"({self.params['overcurrent_trip_multiple']:g} x rated) "
            f'at t = {pl.trip_time_s:.6f} s; '
            f'the drive is latched off from now on: {SAFE_STATE}'
        )

    # ---- end ----------------------------------------------------------------------------
    def summary(self) -> dict:
        """
        Return the run's counts.

        ``controller_triggers`` is the count carried by the last ``lockstep/decided`` message
        received, that of sample ``last_decided_sample`` (-1: none yet).  The controller publishes
        a sample's command before its ``lockstep/decided``, on another topic, and either may
        arrive first; the plant advances past sample k once both are in.  So in lockstep,
        ``commands_received`` equals ``controller_triggers`` once the run has ``finished``; in a
        stopped run it is one more when the last command arrived without its decision
        (``last_decided_sample`` < ``samples`` - 1), one less when the decision of the last
        sample arrived before its command (``last_decided_sample`` = ``samples`` - 1).
        """
        pl = self.plant
        out = {
            'samples': self.k + 1,
            'commands_received': self.commands_received,
            'controller_triggers': self.decided_triggers,
            'last_decided_sample': self.decided_k,
            'finished': self.finished,
            'voltage_clipped_samples': pl.voltage_clipped,
            'time_mode': self.params['time_mode'],
            'tripped': pl.tripped,
            'overcurrent_trips': int(pl.tripped),
            'controller_lost': self.controller_lost,
            'commands_lost': self.commands_lost,
            'reoffers': self.reoffers,
        }
        out.update(self.command_writer.counters('commands'))
        if pl.tripped:
            out['trip_time_s'] = pl.trip_time_s
            out['trip_i_q_a'] = pl.trip_i_q_a
        if not self.lockstep:  # per sample over the run (module latency: fixed memory)
            out.update(self.latency.summary())
            h = self.publish_late
            for name, q in (('p50', 0.5), ('p99', 0.99)):
                v = h.quantile(q)
                out[f'publish_late_ms_{name}'] = None if v is None else round(1e3 * v, 3)
            out['publish_late_ms_max'] = None if h.max is None else round(1e3 * h.max, 3)
        if self.lag.count:  # at each decision; the median to the histogram's resolution
            out['controller_lag_samples_median'] = round(self.lag.quantile(0.5))
            out['controller_lag_samples_max'] = self.lag.max
        return out

    def on_exit(self) -> int:
        s = self.summary()
        self.get_logger().info('plant summary: ' + ', '.join(f'{k}={v}' for k, v in s.items()))
        # only a finished run must balance: a stopped one may end between a command and its
        # sample's lockstep/decided message (summary())
        if self.lockstep and self.finished and s['commands_received'] != s['controller_triggers']:
            self.get_logger().error("commands received != controller's trigger count")
            return 1
        return 0


def main(args=None) -> int:
    return run_node(PlantNode, args)


if __name__ == '__main__':
    raise SystemExit(main())
