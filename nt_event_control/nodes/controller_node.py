# SPDX-FileCopyrightText: 2026 nt_event_control maintainers
# SPDX-License-Identifier: Apache-2.0

"""
Controller node: steady-state estimates (9), control law (11) and the event trigger (12).

For each sample k it pairs the measurement and the observer's estimates with
the same stamp, makes one :meth:`EventTriggeredController.step` call (the
offline simulator's very code) and, **only when the trigger fires**, publishes
``u_q_command``.  After every decision it publishes ``lockstep/decided``
``[k, triggers]`` (the plant's lockstep handshake; never the actuation topic).

m, m_bar, epsilon, L, K and P can be changed live through the parameter
services; a new value is checked by building the new law first, and applies
from the next sample.
"""

from __future__ import annotations

from rclpy.node import Node
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray
from std_msgs.msg import MultiArrayDimension
from std_msgs.msg import UInt64MultiArray

from .contract import create_command_publisher
from .contract import QOS_DECIDED
from .contract import QOS_ESTIMATES
from .contract import QOS_MEASUREMENT
from .contract import sample_index
from .contract import stamp_to_ns
from .contract import TOPIC_DECIDED
from .contract import TOPIC_ESTIMATES
from .contract import TOPIC_MEASUREMENT
from .controller_state import ControllerState
from .controller_state import declare_every
from .diagnostics import declare_period
from .health import controller_diagnostics
from .inputs import CLOCK_RESET
from .inputs import parse_estimates
from .inputs import parse_measurement
from .inputs import Reject
from .inputs import RejectCounter
from .inputs import SampleOrder
from .parameters import declare_core_parameters
from .parameters import parameter_values
from .parameters import set_parameters_result
from .parameters import StartupError
from .runner import run_node
from .timeline import ScheduleClock
from ..core.build import build_controller
from ..core.build import build_law
from ..core.build import build_model
from ..core.build import pmsm_parameters
from ..core.build import Reference
from ..core.errors import ParameterError
from ..core.params import CONTROLLER
from ..core.validation import check_positive


_LOSS_POLICIES = ('zero_feedforward', 'hold_command')
_LAW_PARAMS = {'high_gain_L', 'gain_K', 'lyapunov_P', 'epsilon', 'm', 'm_bar'}


class ControllerNode(Node):
    """Thin wrapper around :class:`nt_event_control.core.controller.EventTriggeredController`."""

    def __init__(self, **kwargs):
        super().__init__('controller', **kwargs)
        # before declare_core_parameters, whose unknown-override warning would name them
        self.diagnostics_period_s = declare_period(self)
        state_every = declare_every(self)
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
        self.pub_cmd = create_command_publisher(self)
        self.pub_decided = self.create_publisher(UInt64MultiArray, TOPIC_DECIDED, QOS_DECIDED)
        self.create_subscription(
            JointState, TOPIC_MEASUREMENT, self._on_measurement, QOS_MEASUREMENT
        )
        self.create_subscription(JointState, TOPIC_ESTIMATES, self._on_estimates, QOS_ESTIMATES)
        self.add_on_set_parameters_callback(self._on_set_parameters)
        self._cmd = Float64MultiArray()
        self._cmd.layout.dim = [MultiArrayDimension(label='u_q_volts', size=1, stride=1)]
        self._decided = UInt64MultiArray()
        if p['estimate_loss_policy'] not in _LOSS_POLICIES:
            raise StartupError(
                f"parameter 'estimate_loss_policy': must be one of {', '.join(_LOSS_POLICIES)}, "
                f'got {p["estimate_loss_policy"]!r}'
            )
        if p['estimate_timeout_samples'] < 1:
            raise StartupError(
                f"parameter 'estimate_timeout_samples': must be >= 1, "
                f'got {p["estimate_timeout_samples"]}'
            )
        try:
            reset_samples = int(
                round(check_positive('clock_reset_s', p['clock_reset_s']) * self.fs)
            )
        except ParameterError as err:
            raise StartupError(str(err)) from None
        self.joint = p['joint_name']
        self.labels = self.ctrl.steady_state.estimate_labels()
        self.meas_order = SampleOrder(reset_samples)
        self.est_order = SampleOrder(reset_samples)
        self.rejects = RejectCounter(self.get_logger())
        self._zero_est = [0.0] * self.n_est
        self.schedule = ScheduleClock(self.fs)  # run time of the reference schedule
        self._reset_timeline()
        self.decisions = []  # (k, u) at trigger instants
        self.stale_samples = 0  # samples decided (or skipped) under estimate_loss_policy
        self.state = ControllerState(self, state_every) if state_every else None
        self.diagnostics = controller_diagnostics(self)

    def _reset_timeline(self) -> None:
        """Forget everything tied to the sample clock (start, or a clock reset)."""
        self._meas = {}  # sample -> (speed, i_q), waiting for its estimates
        self._est = {}  # sample -> estimates, waiting for its measurement
        self.last_k = -1
        self.first_k = None
        self.last_est_k = None
        self.estimates_stale = False

    # ---- inputs -------------------------------------------------------------------------
    def _on_measurement(self, msg: JointState) -> None:
        k = sample_index(stamp_to_ns(msg.header.stamp), self.fs)
        try:
            speed, i_q, _ = parse_measurement(msg, self.joint, with_voltage=False)
            self.meas_order.check(k)
        except Reject as err:
            if err.cause == CLOCK_RESET:
                self._clock_reset()
            self.rejects(err, TOPIC_MEASUREMENT)
            return
        self.meas_order.accept(k)
        if self.first_k is None:
            self.first_k = k
        if k in self._est:
            self._decide(k, speed, i_q, self._est.pop(k))
            return
        newest = self.last_est_k if self.last_est_k is not None else self.first_k
        if k - newest > self.params['estimate_timeout_samples']:
            self._decide_without_estimates(k, speed, i_q)
        else:
            self._meas[k] = (speed, i_q)

    def _on_estimates(self, msg: JointState) -> None:
        k = sample_index(stamp_to_ns(msg.header.stamp), self.fs)
        try:
            est = parse_estimates(msg, self.labels)
            self.est_order.check(k)
        except Reject as err:
            if err.cause == CLOCK_RESET:
                self._clock_reset()
            self.rejects(err, TOPIC_ESTIMATES)
            return
        self.est_order.accept(k)
        self.last_est_k = k
        m = self._meas.pop(k, None)
        if m is not None:
            self._decide(k, m[0], m[1], est)
        elif k > self.last_k:
            self._est[k] = est

    def _clock_reset(self) -> None:
        """Start over like a fresh node: the sample clock jumped back (a restarted simulation)."""
        self._reset_timeline()
        self.meas_order.last = self.est_order.last = None
        self.ctrl.reset()
        self.schedule.reset()
        self.get_logger().warning(
            'sample clock jumped back: controller state reset, next good sample fires'
        )

    def _decide_without_estimates(self, k: int, speed: float, i_q: float) -> None:
        """Estimates are stale: apply estimate_loss_policy for sample k."""
        self.stale_samples += 1
        if not self.estimates_stale:
            self.estimates_stale = True
            self.get_logger().error(
                f'disturbance estimates stale (none within '
                f'{self.params["estimate_timeout_samples"]} samples): '
                f'policy {self.params["estimate_loss_policy"]}'
            )
        if self.params['estimate_loss_policy'] == 'zero_feedforward':
            self._decide(k, speed, i_q, self._zero_est, fresh=False)
        else:  # hold_command: no decision, the last command stays in force
            self.last_k = k
            self._meas = {j: v for j, v in self._meas.items() if j > k}
            self._publish_decided(k)

    # ---- one sample ---------------------------------------------------------------------
    def _decide(self, k: int, speed: float, i_q: float, est, fresh: bool = True) -> None:
        if fresh and self.estimates_stale:
            self.estimates_stale = False
            self.get_logger().info(f'disturbance estimates back at sample {k}')
        # drop pairs that can no longer complete (older than this sample)
        if self._meas:
            self._meas = {j: v for j, v in self._meas.items() if j > k}
        if self._est:
            self._est = {j: v for j, v in self._est.items() if j > k}
        t = self.schedule.time(k)
        exo = self.ref.exo(t)
        x = self.pm.state(speed, i_q, exo[0])
        dec = self.ctrl.step(t, x, self.ref.derivatives(t), est, exo)
        self.last_k = k
        if dec.saturated:
            self.get_logger().warning(
                'command saturated at the voltage limit', throttle_duration_sec=1.0
            )
        if dec.fired:
            self._cmd.data = [dec.u]
            self.pub_cmd.publish(self._cmd)
            self.decisions.append((k, dec.u))
        self._publish_decided(k)
        if self.state is not None and k % self.state.every == 0:
            self.state.publish(k, t, speed, dec)

    def _publish_decided(self, k: int) -> None:
        self._decided.data = [k, self.ctrl.trigger_count]
        self.pub_decided.publish(self._decided)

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

    def on_exit(self) -> int:
        rejected = ', '.join(f'{c}={n}' for c, n in sorted(self.rejects.counts.items())) or 'none'
        self.get_logger().info(
            f'controller summary: samples={self.last_k + 1}, triggers={self.trigger_count}, '
            f'saturated={self.ctrl.saturation_count}, '
            f'stale_estimate_samples={self.stale_samples}, rejected: {rejected}'
        )
        return 0


def main(args=None) -> int:
    return run_node(ControllerNode, args)


if __name__ == '__main__':
    raise SystemExit(main())
