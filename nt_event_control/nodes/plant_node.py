"""Simulated PMSM plant node: the time source of a simulated run.

Publishes one ``joint_states`` message per sample and ``/clock``; applies each
``u_q_command`` from the sample after it arrives.  Two time modes:

* ``lockstep``: advance sample k -> k+1 only after ``lockstep/decided`` says the
  controller has decided on sample k *and* all the commands it counted have
  arrived, so a run is deterministic and equals the offline simulator;
* ``paced``: advance at ``real_time_factor`` simulated seconds per wall second
  whatever the controller does; the controller's lag (samples between the
  plant's clock and the controller's latest decision) is measured and reported.

The physics is :class:`nt_event_control.core.pmsm.PMSMPlant`, the same object
the offline simulator integrates.
"""
from __future__ import annotations

import math
import time

from rclpy.node import Node
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray, UInt64MultiArray

from ..core.build import build_plant
from ..core.errors import ParameterError
from ..core.params import PLANT
from .common import (QOS_COMMAND, QOS_DECIDED, QOS_MEASUREMENT, TOPIC_COMMAND, TOPIC_DECIDED, TOPIC_ESTIMATES,
                     TOPIC_MEASUREMENT,
                     StartupError, declare_core_parameters, ns_to_stamp, run_node, sample_ns)


class PlantNode(Node):
    """The simulated motor behind the topic contract."""

    def __init__(self, **kwargs):
        super().__init__("plant", **kwargs)
        self.params = p = declare_core_parameters(self, PLANT)
        if p["time_mode"] not in ("lockstep", "paced"):
            raise StartupError(f"parameter 'time_mode': must be 'lockstep' or 'paced', got {p['time_mode']!r}")
        try:
            self.plant = build_plant(p)
        except ParameterError as err:
            raise StartupError(str(err)) from None
        if not p["real_time_factor"] > 0 or not math.isfinite(p["real_time_factor"]):
            raise StartupError(f"parameter 'real_time_factor': must be > 0, got {p['real_time_factor']}")
        if p["clock_every_samples"] < 1:
            raise StartupError(f"parameter 'clock_every_samples': must be >= 1, got {p['clock_every_samples']}")
        if not p["duration_s"] > 0:
            raise StartupError(f"parameter 'duration_s': must be > 0, got {p['duration_s']}")
        self.fs = p["sample_rate_hz"]
        self.n_samples = int(round(p["duration_s"] * self.fs)) + 1
        self.lockstep = p["time_mode"] == "lockstep"

        self.pub_meas = self.create_publisher(JointState, TOPIC_MEASUREMENT, QOS_MEASUREMENT)
        self.pub_clock = self.create_publisher(Clock, "/clock", 10)
        self.sub_cmd = self.create_subscription(Float64MultiArray, TOPIC_COMMAND, self._on_command, QOS_COMMAND)
        self.sub_decided = self.create_subscription(UInt64MultiArray, TOPIC_DECIDED, self._on_decided, QOS_DECIDED)

        joint = p["joint_name"]
        self._msg = JointState()
        self._msg.name = [joint, joint + "_u_q"]
        self._clock_msg = Clock()
        self.k = 0                      # the sample whose measurement was published last
        self.u_q = 0.0                  # command in force (V) before the first one arrives
        self.u_applied = 0.0            # what was applied over [t_{k-1}, t_k)
        self.commands_received = 0
        self.decided_k = -1
        self.decided_triggers = 0
        self.finished = False
        self.record = {"speed": [], "i_q": [], "u_applied": [], "load": []}
        self.lag_samples = []           # paced: plant sample - controller's last decided sample
        self.command_log = []           # (sample at which it is applied, u_q)
        self._started = False
        self._t0 = None
        # Start only when the loop is wired: a volatile first measurement sent before the
        # observer and controller subscribe would be lost and lockstep would never start.
        self._start_timer = self.create_timer(0.01, self._try_start)

    def _loop_ready(self) -> bool:
        # our own endpoints must be matched, not just present in the graph: a volatile first
        # decision or command sent before the match would be lost and lockstep would stall
        return (self.pub_meas.get_subscription_count() >= self.params["lockstep_peers"]
                and self.sub_decided.get_publisher_count() >= 1
                and self.sub_cmd.get_publisher_count() >= 1
                and self.count_publishers(TOPIC_ESTIMATES) >= 1
                and self.count_subscribers(TOPIC_ESTIMATES) >= 1)

    def _try_start(self) -> None:
        if self._started or not self._loop_ready():
            return
        self._started = True
        self._start_timer.cancel()
        if self.lockstep:
            self._publish_measurement()
        else:
            self.create_timer(0.001, self._on_paced_tick)

    # ---- inputs -------------------------------------------------------------------------
    def _on_command(self, msg: Float64MultiArray) -> None:
        self.commands_received += 1
        if len(msg.data) != 1 or not math.isfinite(msg.data[0]):
            self.get_logger().warning(f"ignoring malformed u_q_command {list(msg.data)!r}", throttle_duration_sec=1.0)
            return
        self.u_q = float(msg.data[0])
        self.command_log.append((self.k + 1, self.u_q))
        if self.lockstep:
            self._try_advance()

    def _on_decided(self, msg: UInt64MultiArray) -> None:
        if len(msg.data) != 2:
            return
        self.decided_k, self.decided_triggers = int(msg.data[0]), int(msg.data[1])
        if self.lockstep:
            self._try_advance()

    # ---- time ---------------------------------------------------------------------------
    def _try_advance(self) -> None:
        while (not self.finished and self.decided_k == self.k
               and self.commands_received >= self.decided_triggers):
            self._advance()

    def _advance(self) -> None:
        """Integrate [t_k, t_{k+1}) with the command in force and publish sample k+1."""
        t = self.k / self.fs
        rec = self.record
        rec["speed"].append(self.plant.speed)
        rec["i_q"].append(self.plant.i_q)
        if self.k + 1 >= self.n_samples:
            rec["load"].append(self.plant.load_schedule(t))
            rec["u_applied"].append(self.u_q)
            self.finished = True
            return
        self.u_applied, tl = self.plant.advance(self.u_q, t)
        rec["load"].append(tl)
        rec["u_applied"].append(self.u_applied)
        self.k += 1
        self._publish_measurement()

    def _publish_measurement(self) -> None:
        speed, i_q = self.plant.measure()
        msg = self._msg
        ns = sample_ns(self.k, self.fs)
        ns_to_stamp(ns, msg.header.stamp)
        msg.position = [self.plant.theta, math.nan]
        msg.velocity = [speed, math.nan]
        msg.effort = [i_q, self.u_applied]
        if self.k % self.params["clock_every_samples"] == 0:
            ns_to_stamp(ns, self._clock_msg.clock)
            self.pub_clock.publish(self._clock_msg)
        self.pub_meas.publish(msg)

    def _on_paced_tick(self) -> None:
        now = time.perf_counter()
        if self._t0 is None:
            self._t0 = now
            self._publish_measurement()
            return
        target = int((now - self._t0) * self.params["real_time_factor"] * self.fs)
        while self.k < target and not self.finished:
            self._advance()
        self.lag_samples.append(self.k - self.decided_k)

    # ---- end ----------------------------------------------------------------------------
    def summary(self) -> dict:
        out = {"samples": self.k + 1, "commands_received": self.commands_received,
               "controller_triggers": self.decided_triggers, "voltage_clipped_samples": self.plant.voltage_clipped,
               "time_mode": self.params["time_mode"]}
        if self.lag_samples:
            lags = sorted(self.lag_samples)
            out["controller_lag_samples_median"] = lags[len(lags) // 2]
            out["controller_lag_samples_max"] = lags[-1]
        return out

    def on_exit(self) -> int:
        s = self.summary()
        self.get_logger().info("plant summary: " + ", ".join(f"{k}={v}" for k, v in s.items()))
        if self.lockstep and s["commands_received"] != s["controller_triggers"]:
            self.get_logger().error("commands received != controller's trigger count")
            return 1
        return 0


def main(args=None) -> int:
    return run_node(PlantNode, args)


if __name__ == "__main__":
    raise SystemExit(main())
