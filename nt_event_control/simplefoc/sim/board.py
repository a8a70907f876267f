# SPDX-FileCopyrightText: 2026 nt_event_control maintainers
# SPDX-License-Identifier: Apache-2.0

"""
The board's motor loop: ``loopFOC(); move(); monitor(); command.run();`` around a PMSM plant.

The plant is :class:`~nt_event_control.core.pmsm.PMSMPlant` (the params file's ``/**`` and
``/**/plant`` sections), stepped once per loop iteration at ``loop_rate_hz``.  Physics only in
torque control with voltage torque control (``MC0``, ``MT0``): u_q = target, clipped to the
plant's V_dc / sqrt(3).  In every other mode, and while disabled, the board applies 0 V (the motor
brakes through its shorted windings); a real board would run its velocity/angle loops, and a
disabled real driver floats its phases so the motor coasts.  voltage_q is the applied u_q (0 V
while disabled, in other modes or after the plant's over-current trip); voltage_d and current_d
are 0.  ``MMG3`` gives the filtered measured current [A].

The velocity low-pass runs every loop step, the current low-pass only when a current is monitored
(as the firmware does in voltage mode), both ``y = a y + (1-a) x`` with ``a = Tf / (Tf + dt)``
(``dt`` > 0.3 s resets the filter; a negative Tf filters as 0).

The loop runs on its own clock: ``loop_rate_hz`` plant steps per wall-clock second
(time.monotonic), in batches at each wake-up (about every millisecond, or at once when input
arrives); a backlog over 0.05 s is skipped and counted (``skipped_steps``).  The load schedule of
the plant section runs on ``t_load``, the loop time since the first ``E`` command with a non-zero
value (0 before that).  No command watchdog: while unplugged the loop keeps running with the last
target applied.
"""

from __future__ import annotations

import select
import time

from .motor import LPF_RESET_S
from .motor import MON_CURR_D
from .motor import MON_CURR_Q


BACKLOG_CAP_S = 0.05
WAKE_PERIOD_S = 0.001


class Board:
    """The motor loop of one board: the plant, the firmware's motor object, the loop clock."""

    def __init__(self, plant, motor, loop_rate_hz: float):
        self.plant = plant
        self.motor = motor
        self.loop_rate_hz = float(loop_rate_hz)
        self.dt = 1.0 / self.loop_rate_hz
        self.steps = 0
        self.load_start = None  # step of the first enable command
        self.u_applied = 0.0
        self.vel_y = plant.speed
        self._cur_y = plant.i_q
        self._i_meas = plant.i_q
        self._measured_at = -1  # step of the last measure()
        self._cur_lpf_step = None
        self.skipped_steps = 0
        self.monitor_lines_sent = 0
        self.cpu_s = 0.0
        motor.add_enable_listener(self._on_enable)

    def _on_enable(self) -> None:
        if self.load_start is None:
            self.load_start = self.steps

    @property
    def load_time_s(self):
        return None if self.load_start is None else (self.steps - self.load_start) * self.dt

    # ---- the wall-clock loop ------------------------------------------------------------
    def run(self, stop, lock, read_input, port, emit) -> None:
        """Step in real time until ``stop`` is set; ``read_input()`` runs the received lines."""
        rate = self.loop_rate_hz
        chunk = max(1, int(rate * WAKE_PERIOD_S))
        cap = max(1, int(rate * BACKLOG_CAP_S))
        cpu0 = time.thread_time()
        t_base = time.monotonic()
        done = 0  # steps run or skipped since t_base
        while not stop.is_set():
            with lock:
                due = int((time.monotonic() - t_base) * rate) - done
                if due > cap:
                    self.skipped_steps += due - cap
                    done += due - cap
                    due = cap
                read_input()
                while due > 0:
                    n = min(due, chunk)
                    self.step(n, emit)
                    done += n
                    due -= n
                    if due:
                        read_input()
                fd = port.fd
                self.cpu_s = time.thread_time() - cpu0
            if fd is None:
                stop.wait(WAKE_PERIOD_S)
            else:
                try:
                    select.select([fd], [], [], WAKE_PERIOD_S)
                except (OSError, ValueError):  # unplugged meanwhile
                    pass

    # ---- loop iterations ------------------------------------------------------------------
    def step(self, n: int, emit) -> None:
        """
        Run N loop iterations: loopFOC/move, then monitor().

        loopFOC/move is the plant step and the velocity filter.
        """
        plant = self.plant
        motor = self.motor
        advance, measure = plant.advance, plant.measure
        dt = self.dt
        u_cmd = motor.target if motor.applies_target_volts() else 0.0
        step = self.steps
        start = self.load_start
        vel_tf = motor.vel_tf if motor.vel_tf > 0 else 0.0
        a = vel_tf / (vel_tf + dt)
        b = 1.0 - a
        y = self.vel_y
        ds = motor.monitor_downsample
        cnt = motor.monitor_cnt
        u = self.u_applied
        for _ in range(n):
            u = advance(u_cmd, 0.0 if start is None else (step - start) * dt)[0]
            step += 1
            if vel_tf:
                w, self._i_meas = measure()
                y = a * y + b * w
                self._measured_at = step
            if ds:
                if cnt < ds - 1:
                    cnt += 1
                else:
                    cnt = 0
                    self.steps, self.u_applied, self.vel_y = step, u, y
                    self.monitor(emit)
                    y = self.vel_y
        self.steps, self.u_applied, self.vel_y, motor.monitor_cnt = step, u, y, cnt

    def _measure_now(self) -> None:
        """With Tf = 0 the velocity is only needed when it is printed: measure then."""
        if self._measured_at != self.steps:
            w, self._i_meas = self.plant.measure()
            self._measured_at = self.steps
            if not self.motor.vel_tf > 0:
                self.vel_y = w

    def _current(self) -> float:
        """LPF_current_q at this call (the firmware filters the current only when it is read)."""
        x = self._i_meas
        cur_tf = self.motor.cur_tf
        tf = cur_tf if cur_tf > 0 else 0.0
        if self._cur_lpf_step is None or (self.steps - self._cur_lpf_step) * self.dt > LPF_RESET_S:
            y = x
        else:
            gap = (self.steps - self._cur_lpf_step) * self.dt
            a = tf / (tf + gap) if tf + gap > 0 else 0.0
            y = a * self._cur_y + (1.0 - a) * x
        self._cur_y, self._cur_lpf_step = y, self.steps
        return y

    def monitor(self, emit) -> None:
        """Print one line of the selected variables, as FOCMotor::monitor does."""
        motor = self.motor
        mv = motor.monitor_variables
        if not mv & 0x7F:
            return
        self._measure_now()
        current = self._current() if mv & (MON_CURR_Q | MON_CURR_D) else 0.0
        values = (motor.target, self.u_applied, 0.0, current, 0.0, self.vel_y, self.plant.theta)
        if emit(motor.monitor_line(values)):
            self.monitor_lines_sent += 1

    def measure_all(self) -> list:
        """Return the seven monitoring variables now (MMG), currents in A."""
        self._measure_now()
        return [
            self.motor.target,
            self.u_applied,
            0.0,
            self._current(),
            0.0,
            self.vel_y,
            self.plant.theta,
        ]
