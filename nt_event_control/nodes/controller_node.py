# SPDX-FileCopyrightText: 2026 nt_event_control maintainers
# SPDX-License-Identifier: Apache-2.0

"""
Controller node: steady-state estimates (9), control law (11) and the event trigger (12).

For each sample k it pairs the measurement and the observer's estimates with
the same stamp, makes one :meth:`EventTriggeredController.step` call (the
offline simulator's very code) and, **only when the trigger fires**, publishes
``u_q_command``.  After every decision it publishes ``lockstep/decided``
``[k, triggers]`` (the plant's lockstep handshake; never the actuation topic).

The start-up handshake (doc/ros_interface.md): a measurement is taken only while a
subscriber is matched on ``u_q_command`` (a command is never sent into an unmatched writer,
where DDS would drop it and a lockstep plant would wait for it forever); the others are
dropped and counted (``no_command_subscriber``), as if the controller were not there yet.  A
measurement that repeats the last accepted one exactly is a **re-offer**: if that sample is
decided, its ``lockstep/decided`` is published again (never a command: each sample is decided
once); if it waits for its estimates, nothing happens (the observer re-sends them).

m, m_bar, epsilon, L, K and P can be changed live through the parameter
services; a new value is checked by building the new law first, and applies
from the next sample.

Managed node (:mod:`.lifecycle`), ``autostart`` true by default: it is active when built, so
``ros2 run`` and the main job need no extra step.  Not active (deactivated, or built with
``autostart: false``): every sample is taken in (sample clock, pairing) and acknowledged on
``lockstep/decided`` with the trigger count unchanged, but nothing is decided and no command
is published, and the command publisher stops asserting its liveliness, so that a plant or
bridge in another process sees the controller lost after its lease and disables the drive.
Activated again, its next sample fires (the held command is no longer what the drive applies).

The loop's topics are handled as bytes (:mod:`.wire`: raw subscriptions, ``publish(bytes)``),
the same messages on the wire at a fraction of rclpy's per-message cost.
"""

from __future__ import annotations

from rclpy.lifecycle import LifecycleNode
from sensor_msgs.msg import JointState
from std_msgs.msg import UInt64MultiArray

from . import lifecycle
from .contract import create_command_publisher
from .contract import QOS_DECIDED
from .contract import QOS_ESTIMATES
from .contract import QOS_MEASUREMENT
from .contract import TOPIC_COMMAND
from .contract import TOPIC_DECIDED
from .contract import TOPIC_ESTIMATES
from .contract import TOPIC_MEASUREMENT
from .controller_state import ControllerState
from .controller_state import declare_every
from .diagnostics import declare_period
from .health import controller_diagnostics
from .history import declare_record
from .history import history
from .inputs import check_max_gap
from .inputs import ClockContest
from .inputs import FRESH
from .inputs import Pairing
from .inputs import read_estimates
from .inputs import read_measurement
from .inputs import Reject
from .inputs import RejectCounter
from .inputs import RESYNC
from .inputs import SampleClock
from .inputs import STALE
from .inputs import START
from .inputs import ThrottledLog
from .parameters import declare_core_parameters
from .parameters import parameter_values
from .parameters import set_parameters_result
from .parameters import StartupError
from .realtime import declare_realtime
from .runner import run_node
from .speed_reference import declare_reference_parameters
from .speed_reference import SpeedReferenceInput
from .timeline import ScheduleClock
from .wire import command_layout
from .wire import decided_layout
from .wire import estimates_layout
from .wire import measurement_layout
from .writers import declare_allowed_writers
from .writers import declare_writer_parameter
from .writers import OneWriter
from ..core.build import build_controller
from ..core.build import build_law
from ..core.build import build_model
from ..core.build import pmsm_parameters
from ..core.build import Reference
from ..core.errors import ParameterError
from ..core.params import CONTROLLER
from ..core.plausibility import estimate_limits
from ..core.plausibility import measurement_limits
from ..core.validation import check_positive


_LOSS_POLICIES = ('hold_command', 'hold_last_estimates', 'zero_feedforward')
_LAW_PARAMS = {'high_gain_L', 'gain_K', 'lyapunov_P', 'epsilon', 'm', 'm_bar'}


class ControllerNode(LifecycleNode):
    """Thin wrapper around :class:`nt_event_control.core.controller.EventTriggeredController`."""

    def __init__(self, **kwargs):
        super().__init__('controller', **kwargs)
        # before declare_core_parameters, whose unknown-override warning would name them
        self.diagnostics_period_s = declare_period(self)
        self.realtime = declare_realtime(self)  # applied by the runner (module realtime)
        state_every = declare_every(self)
        self.record_samples = declare_record(self)
        ref_values = declare_reference_parameters(self)
        autostart = lifecycle.declare_autostart(self, True)
        follow_meas = declare_writer_parameter(self, 'measurement_writer', TOPIC_MEASUREMENT)
        follow_est = declare_writer_parameter(self, 'estimates_writer', TOPIC_ESTIMATES)
        ref_writers = declare_allowed_writers(self, 'reference_writers', 'speed_reference')
        self.params = p = declare_core_parameters(self, CONTROLLER)
        if p['controller_type'] != 'nonrecursive':
            raise StartupError(
                "parameter 'controller_type': the ROS controller runs 'nonrecursive' "
                '(the baseline is offline only)'
            )
        try:
            self.model = build_model(p)
            self.ctrl = build_controller(p, self.model)
            self.ref = Reference(p, self.model)
            self.pm = pmsm_parameters(p)
        except ParameterError as err:
            raise StartupError(str(err)) from None
        self.get_logger().info(f'P ({self.ctrl.law.p_source}): {self.ctrl.law.p_check.report()}')
        self.fs = p['sample_rate_hz']
        self.n_est = len(self.ctrl.steady_state.estimate_symbols)
        self.active = False  # the lifecycle state is active: decide and publish commands
        self.inactive_samples = 0  # samples taken in while not active (nothing decided)
        self.active_from_k = None  # the first sample after the last activation
        # an input fault (a second writer, a contested sample clock): the output of a dead
        # controller, no command and no liveliness, until one consistent stream is back
        self.fault = ''
        self.fault_counts = {'writer': 0, 'clock_contested': 0}
        self.fault_samples = 0  # samples taken in during a fault (nothing decided)
        self.clock_contest = ClockContest()
        self.pub_cmd = create_command_publisher(self, live=lambda: self.active and not self.fault)
        self.pub_decided = self.create_publisher(UInt64MultiArray, TOPIC_DECIDED, QOS_DECIDED)
        self.meas_writer = OneWriter(
            self,
            TOPIC_MEASUREMENT,
            QOS_MEASUREMENT,
            follow_meas,
            on_fault=self._on_writer_fault,
            on_clear=self._update_fault,
        )
        self.est_writer = OneWriter(
            self,
            TOPIC_ESTIMATES,
            QOS_ESTIMATES,
            follow_est,
            on_fault=self._on_writer_fault,
            on_clear=self._update_fault,
        )
        self.sub_meas = self.meas_writer.subscribe(JointState, self._on_measurement)
        self.sub_est = self.est_writer.subscribe(JointState, self._on_estimates)
        self.add_on_set_parameters_callback(self._on_set_parameters)
        self._cmd = command_layout()  # u_q_command: data = [u_q], dim[0].label = u_q_volts
        self._decided = decided_layout()
        if p['estimate_loss_policy'] not in _LOSS_POLICIES:
            raise StartupError(
                f"parameter 'estimate_loss_policy': must be one of {', '.join(_LOSS_POLICIES)}, "
                f"got {p['estimate_loss_policy']!r}"
            )
        if p['estimate_timeout_samples'] < 1:
            raise StartupError(
                f"parameter 'estimate_timeout_samples': must be >= 1, "
                f"got {p['estimate_timeout_samples']}"
            )
        try:
            reset_samples = int(
                round(check_positive('clock_reset_s', p['clock_reset_s']) * self.fs)
            )
            max_gap = check_max_gap(p['max_gap_samples'])
            self.limits = measurement_limits(self.pm, p['input_speed_limit_multiple'])
        except ParameterError as err:
            raise StartupError(str(err)) from None
        self.joint = p['joint_name']
        self.labels = self.ctrl.steady_state.estimate_labels()
        self._layout_meas = measurement_layout(self.joint)
        self._layout_est = estimates_layout(self.labels)
        self.est_limits = estimate_limits(
            self.ctrl.steady_state, self.model.input_gain, self.model.u_limit
        )
        self.clock = SampleClock(reset_samples, max_gap)  # the measurement clock
        self.pairing = Pairing(p['estimate_timeout_samples'], max_gap)
        self.rejects = RejectCounter(self.get_logger())
        self.log_once = ThrottledLog(self.get_logger())
        self._zero_est = [0.0] * self.n_est
        self._last_est = self._zero_est  # the last estimates decided with (hold_last_estimates)
        self.estimates_stale = False
        # (k, u) at trigger instants, bounded by record_samples (nodes/history.py)
        self.decisions = history(self.record_samples)
        self.stale_samples = 0  # samples decided (or skipped) under estimate_loss_policy
        # for the node's life (they survive clock resets; trigger_count is per timeline)
        self.totals = dict.fromkeys(
            ('samples', 'triggers', 'commands', 'stale_episodes', 'saturated'), 0
        )
        self._saturated_before = 0  # saturation counts of timelines before this one
        self.received = {TOPIC_MEASUREMENT: 0, TOPIC_ESTIMATES: 0}  # messages, accepted or not
        self.no_command_subscriber = 0  # measurements dropped: nobody matched on u_q_command
        self.reoffers = 0  # exact repeats of the last accepted measurement
        self.decided_again = 0  # re-offers of the decided sample, answered with its decided again
        self._last_in = None  # (k, speed, i_q, u_q) of the last accepted measurement
        self.schedule = ScheduleClock(self.fs)  # run time of the reference schedule
        # the run-time speed reference (PMSM): topic speed_reference, README "Run-time speed
        # reference"; the schedule is in force until the first reference from the topic applies
        self.speed_ref = None
        if p['model'] == 'pmsm':
            try:
                self.speed_ref = SpeedReferenceInput(
                    self,
                    ref_values,
                    self.joint,
                    self.fs,
                    self.pm.rated_speed_rpm,
                    p['input_speed_limit_multiple'],
                    ref_writers,
                )
            except ParameterError as err:
                raise StartupError(str(err)) from None
        self.w_ref = None  # the speed reference decided with on the last sample [rad/s]
        self.state = ControllerState(self, state_every) if state_every else None
        self.diagnostics = controller_diagnostics(self)
        lifecycle.guard_transitions(self)
        if autostart:
            lifecycle.start(self)

    # ---- lifecycle ----------------------------------------------------------------------
    def on_activate(self, state) -> lifecycle.TransitionCallbackReturn:
        """Decide and publish again; the next sample fires."""
        self.ctrl.trigger.rearm()
        self.active = True
        self.active_from_k = self.last_k + 1
        if self.last_k >= 0:
            self.get_logger().info(
                f'active: deciding again from sample {self.active_from_k} (it fires)'
            )
        return lifecycle.SUCCESS

    def on_deactivate(self, state) -> lifecycle.TransitionCallbackReturn:
        """Stop deciding and publishing commands; liveliness no longer asserted."""
        self.active = False
        self.get_logger().info(
            'inactive: no commands, u_q_command liveliness not asserted (a plant or bridge in '
            'another process disables the drive after its lease)'
        )
        return lifecycle.SUCCESS

    def on_shutdown(self, state) -> lifecycle.TransitionCallbackReturn:
        """Stop deciding; the runner ends the process."""
        self.active = False
        self.finished = True
        return lifecycle.SUCCESS

    def on_error(self, state) -> lifecycle.TransitionCallbackReturn:
        """Stop deciding; back to unconfigured."""
        self.active = False
        return lifecycle.SUCCESS

    @property
    def first_k(self):
        """Return the first sample of this timeline (None: none yet)."""
        return self.pairing.first_k

    @property
    def last_k(self) -> int:
        """Return the last decided sample of this timeline (-1: none yet)."""
        return self.pairing.last_k

    # ---- inputs -------------------------------------------------------------------------
    def _on_measurement(self, raw: bytes) -> None:
        self.received[TOPIC_MEASUREMENT] += 1
        if not self.meas_writer.admit():
            return
        try:
            _, _, k, speed, i_q, u_q = read_measurement(
                raw, self._layout_meas, self.joint, self.limits, self.fs
            )
            if (k, speed, i_q, u_q) == self._last_in:
                self._on_reoffer(k)
                return
            if self.pub_cmd.get_subscription_count() < 1:
                self._no_command_subscriber(k)
                return
            verdict, _ = self.clock.admit(k)
        except Reject as err:
            self.rejects(err, TOPIC_MEASUREMENT)
            if self.clock_contest.rejected(err.cause):
                self.fault_counts['clock_contested'] += 1
                self._update_fault()
            return
        self._last_in = (k, speed, i_q, u_q)
        if self.clock_contest.accepted():
            self._update_fault()
        if verdict == START and self.clock.starts > 1:
            self._clock_reset(k)
        elif verdict == RESYNC:  # the timeline goes on from k: what waits for others is void
            self.pairing.resync()
            self.log_once('warning', 'resync', f'sample clock resynced at sample {k}')
        action, est = self.pairing.measurement(k, (speed, i_q))
        if action == FRESH:
            self._decide(k, speed, i_q, est)
        elif action == STALE:
            self._decide_without_estimates(k, speed, i_q)

    def _on_reoffer(self, k: int) -> None:
        """Sample k offered again: say again that it is decided (once decided, never twice)."""
        self.reoffers += 1
        if k == self.last_k:
            self.decided_again += 1
            self._publish_decided(k)
        elif self.sub_est.get_publisher_count() < 1:
            # offered again and still waiting: say why, it is no transient (doc/ros_interface.md)
            self.log_once(
                'warning',
                'no_estimates_publisher',
                f'sample {k} waits for its {TOPIC_ESTIMATES}, but no publisher of it is matched: '
                f'is the observer running, in this namespace and domain, and discovered? (with '
                f'ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST Fast DDS discovers at most 32 '
                f'participants per host and domain)',
            )

    def _no_command_subscriber(self, k: int) -> None:
        self.no_command_subscriber += 1
        self.log_once(
            'info',
            'no_command_subscriber',
            f'sample {k} not taken: no subscriber matched on {TOPIC_COMMAND} yet (a command '
            f'now would be lost); waiting for the plant or bridge',
        )

    def _on_estimates(self, raw: bytes) -> None:
        self.received[TOPIC_ESTIMATES] += 1
        if not self.est_writer.admit():
            return
        try:
            k, est = read_estimates(raw, self._layout_est, self.labels, self.est_limits, self.fs)
            m = self.pairing.estimates(k, est)
        except Reject as err:
            self.rejects(err, TOPIC_ESTIMATES)
            return
        if m is not None:
            self._decide(k, m[0], m[1], est)

    # ---- input faults -------------------------------------------------------------------
    def _on_writer_fault(self, text: str) -> None:
        self.fault_counts['writer'] += 1
        self._update_fault()

    def _update_fault(self) -> None:
        """Enter or leave the safe output: what is wrong with the inputs now ('' nothing)."""
        parts = [f'{r.topic}: {r.fault}' for r in (self.meas_writer, self.est_writer) if r.fault]
        if self.clock_contest.contested:
            parts.append(
                f'{TOPIC_MEASUREMENT}: sample clock contested (stamps of more than one stream)'
            )
        fault = '; '.join(parts)
        if fault == self.fault:
            return
        was, self.fault = self.fault, fault
        log = self.get_logger()
        if fault and not was:
            log.error(
                f'input fault: {fault}; safe output: no command, {TOPIC_COMMAND} liveliness '
                f'not asserted (a plant or bridge disables the drive as for a dead controller) '
                f'until one consistent stream is back'
            )
        elif not fault:
            self.ctrl.trigger.rearm()  # the held command is no longer what the drive applies
            log.warning(f'input fault over ({was}): deciding again, the next sample fires')
        if getattr(self, 'diagnostics', None) is not None:
            self.diagnostics.force_update()

    def _clock_reset(self, k: int) -> None:
        """Start over like a fresh node: the sample clock restarted (a restarted simulation)."""
        self._saturated_before += self.ctrl.saturation_count
        self.pairing.clear()
        self.ctrl.reset()
        self.schedule.reset()
        if self.speed_ref is not None:
            self.speed_ref.reset()
        self._last_est = self._zero_est
        self.estimates_stale = False
        self.log_once(
            'warning',
            'clock_reset',
            f'sample clock restarted at sample {k} (confirmed by '
            f'{self.clock.confirm} messages): controller state reset, this sample fires',
        )

    def _decide_without_estimates(self, k: int, speed: float, i_q: float) -> None:
        """Estimates are stale: apply estimate_loss_policy for sample k."""
        if not self.active or self.fault:
            self._decide(k, speed, i_q, None)  # not decided
            return
        self.stale_samples += 1
        policy = self.params['estimate_loss_policy']
        if not self.estimates_stale:
            self.estimates_stale = True
            self.totals['stale_episodes'] += 1
            self.log_once(
                'error',
                'stale',
                f'disturbance estimates stale (none within '
                f"{self.params['estimate_timeout_samples']} samples) at sample {k}: policy "
                f"{policy} (episode {self.totals['stale_episodes']})",
            )
        if policy == 'zero_feedforward':
            self._decide(k, speed, i_q, self._zero_est, fresh=False)
        elif policy == 'hold_last_estimates':
            self._decide(k, speed, i_q, self._last_est, fresh=False)
        else:  # hold_command: no decision, the last command stays in force
            self.pairing.decided(k)
            self.totals['samples'] += 1
            self._publish_decided(k)
            self._publish_state(k, speed)

    # ---- one sample ---------------------------------------------------------------------
    def _decide(self, k: int, speed: float, i_q: float, est, fresh: bool = True) -> None:
        if not self.active or self.fault:  # taken in and acknowledged, not decided
            self.pairing.decided(k)
            self._publish_decided(k)
            if self.fault:
                self.fault_samples += 1
                self._publish_state(k, speed)  # says the safe output holds
            else:
                self.inactive_samples += 1
            return
        if fresh:
            self._last_est = est
            if self.estimates_stale:
                self.estimates_stale = False
                self.log_once('info', 'stale_end', f'disturbance estimates back at sample {k}')
        self.pairing.decided(k)  # drops pairs that can no longer complete
        t = self.schedule.time(k)
        exo = self.ref.exo(t)
        if self.speed_ref is not None:
            exo = (self.speed_ref.value(k, exo[0]),)
        self.w_ref = exo[0]
        x = self.pm.state(speed, i_q, exo[0])
        dec = self.ctrl.step(t, x, self.ref.derivatives(t), est, exo)
        self.totals['samples'] += 1
        if dec.saturated:
            self.get_logger().warning(
                'command saturated at the voltage limit', throttle_duration_sec=1.0
            )
        if dec.fired:
            self.totals['triggers'] += 1
            self.pub_cmd.publish(self._cmd.pack(dec.u))
            self.totals['commands'] += 1
            self.decisions.append((k, dec.u))
        self._publish_decided(k)
        self._publish_state(k, speed, dec, t)

    def _publish_state(self, k: int, speed: float, dec=None, t=None) -> None:
        """Publish ~/controller_state on the samples of its grid (``dec`` None: not decided)."""
        if self.state is not None and k % self.state.every == 0:
            self.state.publish(k, self.schedule.time(k) if t is None else t, speed, dec)

    def _publish_decided(self, k: int) -> None:
        self.pub_decided.publish(self._decided.pack(k, self.ctrl.trigger_count))

    @property
    def trigger_count(self) -> int:
        return self.ctrl.trigger_count

    # ---- live tuning --------------------------------------------------------------------
    def _on_set_parameters(self, params):
        changes = parameter_values(params)
        if not set(changes) <= _LAW_PARAMS:
            return set_parameters_result(
                False, 'only ' + ', '.join(sorted(_LAW_PARAMS)) + ' can change at run time'
            )
        new = dict(self.params)
        new.update(changes)
        try:
            law = build_law(new, self.model)  # checks m, m_bar, epsilon, L, K, P together
        except ParameterError as err:
            return set_parameters_result(False, str(err))
        self.ctrl.law = law
        self.ctrl.trigger.m = float(new['m'])
        self.params = new
        self.get_logger().info('applied ' + ', '.join(f'{k}={v}' for k, v in changes.items()))
        return set_parameters_result(True)

    def counters(self) -> dict:
        """
        Return the node's counters as a plain dict.

        ``triggers`` and ``saturated`` are those of the current timeline (``trigger_count``, what
        ``lockstep/decided`` reports); the ``*_total`` counts and the rest are for the node's life.
        ``samples_total`` is a count (the samples decided while active); ``last_sample`` is an
        index (k of the last sample taken in, on the sample clock: from a board, its time).
        """
        out = {
            'samples_total': self.totals['samples'],
            'last_sample': self.last_k,
            'triggers': self.trigger_count,
            'triggers_total': self.totals['triggers'],
            'commands_total': self.totals['commands'],
            'saturated': self.ctrl.saturation_count,
            'saturated_total': self._saturated_before + self.ctrl.saturation_count,
            'non_finite_candidates': self.ctrl.non_finite_count,
            'timeline_restarts': max(0, self.clock.starts - 1),
            'resyncs': self.clock.resyncs,
            'stale_estimate_samples': self.stale_samples,
            'stale_episodes': self.totals['stale_episodes'],
            'estimates_stale': self.estimates_stale,
            'received_joint_states': self.received[TOPIC_MEASUREMENT],
            'received_estimates': self.received[TOPIC_ESTIMATES],
            'no_command_subscriber': self.no_command_subscriber,
            'reoffers': self.reoffers,
            'decided_again': self.decided_again,
            'repeated_estimates': self.pairing.repeats,
            'input_faults_writer': self.fault_counts['writer'],
            'input_faults_clock_contested': self.fault_counts['clock_contested'],
            'input_fault_samples': self.fault_samples,
            'input_fault': bool(self.fault),
        }
        out.update(self.meas_writer.counters('joint_states'))
        out.update(self.est_writer.counters('estimates'))
        out.update(self.rejects.as_dict())
        if self.speed_ref is not None:
            out.update(self.speed_ref.counters())
        return out

    def on_exit(self) -> int:
        d = self.counters()
        refs = '' if self.speed_ref is None else self.speed_ref.text() + ', '
        self.get_logger().info(
            f"controller summary: samples_total={d['samples_total']}, "
            f'triggers={self.trigger_count} '
            f"(this timeline), triggers_total={d['triggers_total']}, "
            f"commands_total={d['commands_total']}, last_sample={d['last_sample']}, "
            f"timeline_restarts={d['timeline_restarts']}, resyncs={d['resyncs']}, "
            f"saturated={d['saturated']}, saturated_total={d['saturated_total']}, "
            f"non_finite_candidates={d['non_finite_candidates']}, "
            f"stale_estimate_samples={self.stale_samples}, stale_episodes={d['stale_episodes']}, "
            f'{refs}rejected: {self.rejects.text()}'
        )
        return 0


def main(args=None) -> int:
    return run_node(ControllerNode, args)


if __name__ == '__main__':
    raise SystemExit(main())
