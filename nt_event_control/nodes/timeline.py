# SPDX-FileCopyrightText: 2026 nt_event_control maintainers
# SPDX-License-Identifier: Apache-2.0

"""
Sample stamps on the sample grid, the bridge's timeline on ROS time, the schedule's origin.

The **sample grid** of ``sample_rate_hz`` = fs: sample k is at t_k = k / fs, in integer
nanoseconds rounded exactly (:func:`grid_ns`; ``contract.sample_ns`` gives the same value for the
simulated plant's k).  Every stamp on ``joint_states`` is a point of this grid, so
``contract.sample_index(stamp)`` is an integer k.

Two clocks put stamps on it (doc/ros_interface.md, "Topic contract", Stamps):

* the **simulated plant**: simulated time, t_k = k / fs from 0 (also on ``/clock``);
* the **bridge**: ROS time of the bridge node's clock (system time).  Sample j of a connection
  is stamped t_enable + j / fs, where t_enable is the grid point at or after the node's clock
  when the connection's first monitoring line arrived (the motor was enabled just before), and
  at least one sample after the previous connection's last stamp, so the stamps only ever go
  forward, across reconnects too (:class:`BridgeTimeline`).  A reconnect is a forward gap in the
  stamps, never a jump back: it cannot look like a restarted simulation.

**Schedule origin** (:class:`ScheduleClock`).  The controller's reference schedule
(``reference_times_s``) is on *run time*: for stamps on the simulated clock (before
``ROS_TIME_FROM_S``, 1e9 s = 2001-09-09; a simulation would need 31 years of simulated time to
get there) run time is the stamp itself, so a controller that joins or restarts mid-run is on
the plant's schedule; for stamps on ROS time it is the time since the first sample of the
controller's timeline (its start or its last clock reset), as the bridge's stamps restarting at 0
with each connection used to give.
"""

from __future__ import annotations

from fractions import Fraction
import time

from .contract import sample_index


ROS_TIME_FROM_S = 1e9  # stamps from here on are ROS (system) time, not a simulated sample clock
ROS_TIME_FROM_NS = int(ROS_TIME_FROM_S * 1e9)


class SampleGrid:
    """Exact integer-nanosecond stamps of a sample rate (k / fs, rounded half up)."""

    def __init__(self, fs: float):
        num, den = Fraction(float(fs)).as_integer_ratio()
        self.fs = float(fs)
        self._a = 2 * 10**9 * den  # ns(k) = round(k * 1e9 * den / num)
        self._b = 2 * num

    def ns(self, k: int) -> int:
        """Return the stamp of sample k [ns] (exact for any k; floats lose it beyond ~2**53 ns)."""
        return (int(k) * self._a + self._b // 2) // self._b

    def index_at_or_after(self, ns: int) -> int:
        """Return the first k whose stamp is at or after ``ns``."""
        k = sample_index(ns, self.fs)
        while self.ns(k) < ns:
            k += 1
        while k > 0 and self.ns(k - 1) >= ns:
            k -= 1
        return k


def grid_ns(k: int, fs: float) -> int:
    """Return the stamp of sample k at fs [ns], exactly (see :class:`SampleGrid`)."""
    return SampleGrid(fs).ns(k)


class BridgeTimeline:
    """
    The bridge's stamps: sample j of connection c at t_enable(c) + j / fs on the node's clock.

    :meth:`stamp_ns` takes the link's per-connection sample index j (which restarts at 0 when the
    board is enabled again), the line's arrival time (``time.monotonic_ns()``) and the node's
    clock.  A new connection is seen as j not increasing (the link's index restarted); only then
    is the node's clock read, and the arrival mapped onto it.  It also keeps the stamp lag:
    arrival on the node's clock minus stamp, the last one and the largest since
    :meth:`take_lag_ms`.  Holds a few integers.
    """

    def __init__(self, fs: float):
        self.grid = SampleGrid(fs)
        self.connection = 0  # timelines started (connections of the link)
        self.k0 = None  # grid index of sample 0 of the current connection
        self.last_j = None
        self.last_k = None  # grid index of the last stamp
        self.lag_ns = None  # arrival (node's clock) - stamp of the last sample
        self._max_lag_ns = None
        self._offset_ns = 0  # node's clock - time.monotonic_ns(), taken at the connection's start

    def stamp_ns(self, j: int, arrival_ns: int, clock_now_ns) -> int:
        """Return the stamp [ns] of sample j that arrived at ``arrival_ns`` (monotonic)."""
        if self.k0 is None or j <= self.last_j:
            self._start(j, arrival_ns, clock_now_ns)
        self.last_j = j
        self.last_k = k = self.k0 + j
        stamp = self.grid.ns(k)
        lag = arrival_ns + self._offset_ns - stamp
        self.lag_ns = lag
        if self._max_lag_ns is None or lag > self._max_lag_ns:
            self._max_lag_ns = lag
        return stamp

    def _start(self, j: int, arrival_ns: int, clock_now_ns) -> None:
        """Start a connection: sample j arrived at ``arrival_ns``, sample 0 j samples before."""
        self._offset_ns = int(clock_now_ns()) - time.monotonic_ns()
        k0 = self.grid.index_at_or_after(arrival_ns + self._offset_ns) - j
        if self.last_k is not None and k0 + j <= self.last_k:
            k0 = self.last_k + 1 - j  # never at or before the previous connection's last stamp
        self.k0 = k0
        self.connection += 1

    @property
    def enable_ns(self):
        """Return the stamp of sample 0 of the current connection [ns], or None."""
        return None if self.k0 is None else self.grid.ns(self.k0)

    def take_lag_ms(self) -> tuple:
        """Return (last stamp lag, largest since the previous call) [ms]; None if no sample."""
        last, largest = self.lag_ns, self._max_lag_ns
        self._max_lag_ns = None
        return (
            None if last is None else last / 1e6,
            None if largest is None else largest / 1e6,
        )


class ScheduleClock:
    """
    Run time of a sample for the reference schedule (see the module docstring).

    :meth:`time` takes the sample index k (``contract.sample_index`` of the stamp) and returns
    seconds.  :meth:`reset` starts a new timeline (a clock reset): on ROS time the next sample is
    run time 0 again.
    """

    def __init__(self, fs: float):
        self.fs = float(fs)
        self._ros_from_k = sample_index(ROS_TIME_FROM_NS, self.fs)
        self.origin_k = None  # None: not known yet; 0 on the simulated clock

    def reset(self) -> None:
        self.origin_k = None

    def time(self, k: int) -> float:
        origin = self.origin_k
        if origin is None:
            origin = self.origin_k = k if k >= self._ros_from_k else 0
        return (k - origin) / self.fs

    @property
    def on_ros_time(self) -> bool:
        """Return whether the stamps are on ROS time (known after the first sample)."""
        return bool(self.origin_k)
