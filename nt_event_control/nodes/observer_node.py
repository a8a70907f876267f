# SPDX-FileCopyrightText: 2026 nt_event_control maintainers
# SPDX-License-Identifier: Apache-2.0

"""
Disturbance observer node: eq. (4) per disturbed channel, on every measurement.

On the measurement of sample k (which carries the u_q applied over
[t_{k-1}, t_k)) it advances :class:`nt_event_control.core.observer.ObserverBank`
from k-1 to k and publishes the estimates stamped t_k.  For the PMSM it runs in
the reference-free frame (omega_ref = 0, see ``core/pmsm.py``), so it needs no
reference and no jump handling.
"""

from __future__ import annotations

from rclpy.node import Node
from sensor_msgs.msg import JointState

from .contract import QOS_ESTIMATES
from .contract import QOS_MEASUREMENT
from .contract import sample_index
from .contract import stamp_to_ns
from .contract import TOPIC_ESTIMATES
from .contract import TOPIC_MEASUREMENT
from .diagnostics import declare_period
from .health import observer_diagnostics
from .inputs import CLOCK_RESET
from .inputs import parse_measurement
from .inputs import Reject
from .inputs import RejectCounter
from .inputs import SampleOrder
from .parameters import declare_core_parameters
from .parameters import parameter_values
from .parameters import set_parameters_result
from .parameters import StartupError
from .runner import run_node
from ..core.build import build_observer
from ..core.build import observer_exo
from ..core.build import pmsm_parameters
from ..core.errors import ParameterError
from ..core.params import OBSERVER
from ..core.validation import check_positive


class ObserverNode(Node):
    """Thin wrapper: JointState in, one ObserverBank step, JointState of estimates out."""

    def __init__(self, **kwargs):
        super().__init__('observer', **kwargs)
        # before declare_core_parameters, whose unknown-override warning would name it
        self.diagnostics_period_s = declare_period(self)
        self.params = p = declare_core_parameters(self, OBSERVER)
        try:
            self.bank = build_observer(p)
            self.pm = pmsm_parameters(p)
        except ParameterError as err:
            raise StartupError(str(err)) from None
        self.fs = p['sample_rate_hz']
        self.exo = observer_exo(p)
        self.b = self.bank.model.input_gain
        self.joint = p['joint_name']
        self.pub = self.create_publisher(JointState, TOPIC_ESTIMATES, QOS_ESTIMATES)
        self.create_subscription(
            JointState, TOPIC_MEASUREMENT, self._on_measurement, QOS_MEASUREMENT
        )
        self.add_on_set_parameters_callback(self._on_set_parameters)
        self._out = JointState()
        self._out.name = self.bank.labels()
        try:
            self.order = SampleOrder(
                int(round(check_positive('clock_reset_s', p['clock_reset_s']) * self.fs))
            )
        except ParameterError as err:
            raise StartupError(str(err)) from None
        self.rejects = RejectCounter(self.get_logger())
        self.prev_k = None
        self.prev_x0 = None
        self.samples = 0
        self.missed_samples = 0
        self.diagnostics = observer_diagnostics(self)

    def _on_measurement(self, msg: JointState) -> None:
        k = sample_index(stamp_to_ns(msg.header.stamp), self.fs)
        try:
            speed, i_q, u_applied = parse_measurement(msg, self.joint, with_voltage=True)
            self.order.check(k)
        except Reject as err:
            if err.cause == CLOCK_RESET:
                self.prev_k = None  # start again from the next good sample
            self.rejects(err, TOPIC_MEASUREMENT)
            return
        self.order.accept(k)
        x0 = self.pm.state(speed, i_q, 0.0)
        if self.prev_k is None:
            self.bank.reset(x0)
        else:
            gap = k - self.prev_k
            self.missed_samples += gap - 1
            for _ in range(gap):  # a missed sample: hold its inputs (counted in missed_samples)
                self.bank.step(self.prev_x0, self.b * u_applied, self.exo)
        self.prev_k, self.prev_x0 = k, x0
        self.samples += 1
        out = self._out
        out.header.stamp = msg.header.stamp
        out.position = self.bank.estimates
        self.pub.publish(out)

    def _on_set_parameters(self, params):
        """Observer gains and bandwidths can change live; rebuilt and checked before they apply."""
        new = dict(self.params)
        new.update(parameter_values(params))
        try:
            bank = build_observer(new)
        except ParameterError as err:
            return set_parameters_result(False, str(err))
        for nb, ob in zip(bank.observers, self.bank.observers):
            nb.z = list(ob.z)  # keep the estimates; the new gains apply from the next sample
        bank.started = self.bank.started
        self.bank = bank
        self.params = new
        return set_parameters_result(True)

    def on_exit(self) -> int:
        rejected = ', '.join(f'{c}={n}' for c, n in sorted(self.rejects.counts.items())) or 'none'
        self.get_logger().info(
            f'observer summary: samples={self.samples}, missed_samples={self.missed_samples}, '
            f'rejected: {rejected}'
        )
        return 0


def main(args=None) -> int:
    return run_node(ObserverNode, args)


if __name__ == '__main__':
    raise SystemExit(main())
