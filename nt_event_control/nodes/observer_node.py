# SPDX-FileCopyrightText: 2026 nt_event_control maintainers
# SPDX-License-Identifier: Apache-2.0

"""
Disturbance observer node: eq. (4) per disturbed channel, on every measurement.

On the measurement of sample k (which carries the u_q applied over
[t_{k-1}, t_k)) it advances :class:`nt_event_control.core.observer.ObserverBank`
from k-1 to k and publishes the estimates stamped t_k.  For the PMSM it runs in
the reference-free frame (omega_ref = 0, see ``core/pmsm.py``), so it needs no
reference and no jump handling.

A measurement that repeats the last accepted one exactly (same stamp, same values: a lockstep
plant offering an undecided sample again, doc/ros_interface.md) is a **re-offer**: the
estimates of that sample are published again, unchanged, and the bank is not stepped.

Both topics are handled as bytes (:mod:`.wire`: a raw subscription, ``publish(bytes)``), the
same messages on the wire at a fraction of rclpy's per-message cost.
"""

from __future__ import annotations

from rclpy.node import Node
from sensor_msgs.msg import JointState

from .contract import QOS_ESTIMATES
from .contract import QOS_MEASUREMENT
from .contract import TOPIC_ESTIMATES
from .contract import TOPIC_MEASUREMENT
from .diagnostics import declare_period
from .health import observer_diagnostics
from .inputs import check_max_gap
from .inputs import NEXT
from .inputs import read_measurement
from .inputs import Reject
from .inputs import RejectCounter
from .inputs import RESYNC
from .inputs import SampleClock
from .inputs import ThrottledLog
from .parameters import declare_core_parameters
from .parameters import parameter_values
from .parameters import set_parameters_result
from .parameters import StartupError
from .realtime import declare_realtime
from .runner import run_node
from .wire import estimates_layout
from .wire import measurement_layout
from .writers import declare_writer_parameter
from .writers import OneWriter
from ..core.build import build_observer
from ..core.build import observer_exo
from ..core.build import pmsm_parameters
from ..core.errors import ParameterError
from ..core.params import OBSERVER
from ..core.plausibility import measurement_limits
from ..core.validation import check_positive


class ObserverNode(Node):
    """Thin wrapper: JointState in, one ObserverBank step, JointState of estimates out."""

    def __init__(self, **kwargs):
        super().__init__('observer', **kwargs)
        # before declare_core_parameters, whose unknown-override warning would name it
        self.diagnostics_period_s = declare_period(self)
        self.realtime = declare_realtime(self)  # applied by the runner (module realtime)
        follow = declare_writer_parameter(self, 'measurement_writer', TOPIC_MEASUREMENT)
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
        # one writer per input (nodes/writers.py): the plant's or the bridge's
        self.meas_writer = OneWriter(self, TOPIC_MEASUREMENT, QOS_MEASUREMENT, follow)
        self.meas_writer.subscribe(JointState, self._on_measurement)
        self.add_on_set_parameters_callback(self._on_set_parameters)
        self._layout_in = measurement_layout(self.joint)
        self._layout_out = estimates_layout(self.bank.labels())
        self._out = None  # the bytes of the last estimates published (a re-offer sends them again)
        try:
            self.clock = SampleClock(
                int(round(check_positive('clock_reset_s', p['clock_reset_s']) * self.fs)),
                check_max_gap(p['max_gap_samples']),
            )
            self.limits = measurement_limits(self.pm, p['input_speed_limit_multiple'])
        except ParameterError as err:
            raise StartupError(str(err)) from None
        self.rejects = RejectCounter(self.get_logger())
        self.log_once = ThrottledLog(self.get_logger())
        self.prev_x0 = None
        self.samples = 0  # estimates published (for the node's life)
        self.missed_samples = 0  # samples stepped over with held inputs (gaps <= max_gap)
        self.steps = 0  # observer steps (bounded per message: <= max_gap_samples)
        self.max_steps_per_message = 0
        self.received = 0  # joint_states messages, accepted or not
        self.reoffers = 0  # exact repeats of the last accepted measurement: estimates sent again
        self._last_in = None  # (k, speed, i_q, u_applied) of the last accepted measurement
        self.diagnostics = observer_diagnostics(self)

    def _on_measurement(self, raw: bytes) -> None:
        self.received += 1
        if not self.meas_writer.admit():
            return
        try:
            sec, nanosec, k, speed, i_q, u_applied = read_measurement(
                raw, self._layout_in, self.joint, self.limits, self.fs
            )
            if (k, speed, i_q, u_applied) == self._last_in:  # a re-offer: estimates again
                self.reoffers += 1
                self.pub.publish(self._out)
                return
            verdict, gap = self.clock.admit(k)
        except Reject as err:
            self.rejects(err, TOPIC_MEASUREMENT)
            return
        self._last_in = (k, speed, i_q, u_applied)
        x0 = self.pm.state(speed, i_q, 0.0)
        if verdict == NEXT:
            self.missed_samples += gap - 1
            for _ in range(gap):  # a missed sample: hold its inputs (counted in missed_samples)
                self.bank.step(self.prev_x0, self.b * u_applied, self.exo)
            self.steps += gap
            self.max_steps_per_message = max(self.max_steps_per_message, gap)
        elif verdict == RESYNC:  # a confirmed break: O(1), re-anchored, estimates kept
            self.bank.resync(x0)
            self.log_once(
                'warning', 'resync', f'sample clock resynced at sample {k} ({gap:+d} samples)'
            )
        else:  # START: the first sample, or a confirmed restart of the clock
            self.bank.reset(x0)
            if self.clock.starts > 1:
                self.log_once('warning', 'restart', f'sample clock restarted at sample {k}')
        self.prev_x0 = x0
        self.samples += 1
        self._out = self._layout_out.pack(sec, nanosec, *self.bank.estimates)
        self.pub.publish(self._out)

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

    def counters(self) -> dict:
        """Return the node's counts as a plain dict (for its life: they survive clock resets)."""
        out = {
            'samples': self.samples,
            'missed_samples': self.missed_samples,
            'received_joint_states': self.received,
            'observer_steps': self.steps,
            'observer_steps_max_per_message': self.max_steps_per_message,
            'timeline_restarts': max(0, self.clock.starts - 1),
            'resyncs': self.clock.resyncs,
            'reoffers': self.reoffers,
            'last_sample': -1 if self.clock.last is None else self.clock.last,
        }
        out.update(self.rejects.as_dict())
        out.update(self.meas_writer.counters('joint_states'))
        return out

    def on_exit(self) -> int:
        d = self.counters()
        self.get_logger().info(
            f'observer summary: samples={self.samples}, missed_samples={self.missed_samples}, '
            f"timeline_restarts={d['timeline_restarts']}, resyncs={d['resyncs']}, "
            f'rejected: {self.rejects.text()}'
        )
        return 0


def main(args=None) -> int:
    return run_node(ObserverNode, args)


if __name__ == '__main__':
    raise SystemExit(main())
