"""Controller node: steady-state estimates (9), control law (11) and the event trigger (12).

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

import math

from rclpy.node import Node
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray, MultiArrayDimension, UInt64MultiArray

from ..core.build import Reference, build_controller, build_law, build_model, pmsm_parameters
from ..core.errors import ParameterError
from ..core.params import CONTROLLER
from .common import (QOS_COMMAND, QOS_DECIDED, QOS_ESTIMATES, QOS_MEASUREMENT, TOPIC_COMMAND, TOPIC_DECIDED,
                     TOPIC_ESTIMATES, TOPIC_MEASUREMENT, StartupError, declare_core_parameters, parameter_values,
                     run_node, sample_index, set_parameters_result, stamp_to_ns)

_LAW_PARAMS = {"high_gain_L", "gain_K", "lyapunov_P", "epsilon", "m", "m_bar"}


class ControllerNode(Node):
    """Thin wrapper around :class:`nt_event_control.core.controller.EventTriggeredController`."""

    def __init__(self, **kwargs):
        super().__init__("controller", **kwargs)
        self.params = p = declare_core_parameters(self, CONTROLLER)
        if p["controller_type"] != "nonrecursive":
            raise StartupError("parameter 'controller_type': the ROS controller runs 'nonrecursive' "
                               "(the baseline is offline only)")
        try:
            self.model = build_model(p)
            self.ctrl = build_controller(p, self.model)
            self.ref = Reference(p, self.model)
            self.pm = pmsm_parameters(p)
        except ParameterError as err:
            raise StartupError(str(err)) from None
        self.get_logger().info(f"P ({self.ctrl.law.p_source}): {self.ctrl.law.p_check.report()}")
        self.fs = p["sample_rate_hz"]
        self.n_est = len(self.ctrl.steady_state.estimate_symbols)
        self.pub_cmd = self.create_publisher(Float64MultiArray, TOPIC_COMMAND, QOS_COMMAND)
        self.pub_decided = self.create_publisher(UInt64MultiArray, TOPIC_DECIDED, QOS_DECIDED)
        self.create_subscription(JointState, TOPIC_MEASUREMENT, self._on_measurement, QOS_MEASUREMENT)
        self.create_subscription(JointState, TOPIC_ESTIMATES, self._on_estimates, QOS_ESTIMATES)
        self.add_on_set_parameters_callback(self._on_set_parameters)
        self._cmd = Float64MultiArray()
        self._cmd.layout.dim = [MultiArrayDimension(label="u_q_volts", size=1, stride=1)]
        self._decided = UInt64MultiArray()
        self._meas = {}     # sample -> (speed, i_q)
        self._est = {}      # sample -> estimates
        self.last_k = -1
        self.decisions = []  # (k, u) at trigger instants
        self.rejected = 0

    # ---- inputs -------------------------------------------------------------------------
    def _on_measurement(self, msg: JointState) -> None:
        try:
            speed, i_q = msg.velocity[0], msg.effort[0]
        except IndexError:
            self.rejected += 1
            return
        if not (math.isfinite(speed) and math.isfinite(i_q)):
            self.rejected += 1
            return
        k = sample_index(stamp_to_ns(msg.header.stamp), self.fs)
        if k in self._est:
            self._decide(k, speed, i_q, self._est.pop(k))
        else:
            self._meas[k] = (speed, i_q)

    def _on_estimates(self, msg: JointState) -> None:
        est = list(msg.position)
        if len(est) != self.n_est or not all(math.isfinite(v) for v in est):
            self.rejected += 1
            return
        k = sample_index(stamp_to_ns(msg.header.stamp), self.fs)
        m = self._meas.pop(k, None)
        if m is None:
            self._est[k] = est
        else:
            self._decide(k, m[0], m[1], est)

    # ---- one sample ---------------------------------------------------------------------
    def _decide(self, k: int, speed: float, i_q: float, est) -> None:
        if k <= self.last_k:
            self.rejected += 1
            return
        # drop pairs that can no longer complete (older than this sample)
        if self._meas:
            self._meas = {j: v for j, v in self._meas.items() if j > k}
        if self._est:
            self._est = {j: v for j, v in self._est.items() if j > k}
        t = k / self.fs
        exo = self.ref.exo(t)
        x = self.pm.state(speed, i_q, exo[0])
        dec = self.ctrl.step(t, x, self.ref.derivatives(t), est, exo)
        self.last_k = k
        if dec.fired:
            self._cmd.data = [dec.u]
            self.pub_cmd.publish(self._cmd)
            self.decisions.append((k, dec.u))
        self._decided.data = [k, self.ctrl.trigger_count]
        self.pub_decided.publish(self._decided)

    @property
    def trigger_count(self) -> int:
        return self.ctrl.trigger_count

    # ---- live tuning --------------------------------------------------------------------
    def _on_set_parameters(self, params):
        changes = parameter_values(params)
        if not set(changes) <= _LAW_PARAMS:
            return set_parameters_result(False, "only " + ", ".join(sorted(_LAW_PARAMS)) + " can change at run time")
        new = dict(self.params)
        new.update(changes)
        try:
            law = build_law(new, self.model)  # checks m, m_bar, epsilon, L, K, P together
        except ParameterError as err:
            return set_parameters_result(False, str(err))
        self.ctrl.law = law
        self.ctrl.trigger.m = float(new["m"])
        self.params = new
        self.get_logger().info("applied " + ", ".join(f"{k}={v}" for k, v in changes.items()))
        return set_parameters_result(True)

    def on_exit(self) -> int:
        self.get_logger().info(f"controller summary: samples={self.last_k + 1}, triggers={self.trigger_count}, "
                               f"saturated={self.ctrl.saturation_count}, rejected={self.rejected}")
        return 0


def main(args=None) -> int:
    return run_node(ControllerNode, args)


if __name__ == "__main__":
    raise SystemExit(main())
