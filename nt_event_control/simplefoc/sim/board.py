# SPDX-FileCopyrightText: 2026 nt_event_control maintainers
# SPDX-License-Identifier: Apache-2.0

"""
The board's motor loop: ``loopFOC(); move(); monitor(); command.run();`` around a PMSM plant.

The plant is :class:`~nt_event_control.core.pmsm.PMSMPlant` (the params file's ``/**`` and
``/**/plant`` sections), stepped once per loop period at ``loop_rate_hz``.  The board's side of
the firmware (the driver, BLDCDriver / BLDCMotor::setPhaseVoltage) turns the firmware's voltage.q
into the volts the plant gets:

* enabled: voltage.q clipped to the modulation's linear range (space vector: the driver's
  voltage limit / sqrt(3); sine: half of it -- beyond it the real phase clipping distorts, here it
  clips), times bus voltage / ``voltage_power_supply`` (the duty is computed on the supply the
  sketch declares, the bridge's volts land on the real bus); the plant clips at V_dc / sqrt(3);
* disabled (``ME0``), or the driver's outputs shut down (:meth:`Board.driver_fault`): with an
  enable pin the phases float and the motor coasts -- the plant's own off state
  (:class:`~nt_event_control.core.pmsm.PMSMPlant`, ``enabled = False``: i_q decays to 0 through
  the diodes and stays there while the back-EMF is within the DC link, diode braking above
  it); without one the windings are shorted (0 V);
* the plant's own over-current trip (core) latches that same off state whatever the board asks.

Pacing (the sketch's ``pacing``): ``paced`` runs one loop iteration per loop period (a
``micros()`` deadline); ``free`` lets an iteration that printed a monitoring line or ran a command
take two periods, so the line rate falls below loop_rate_hz / monitor_downsample and the sample
instants are uneven.

Test gate (not a firmware behaviour; off unless :meth:`Board.set_gate` is called): the board
may print monitoring line j of the current timeline (lines since the last ``ME1``) only once the
controller has decided on sample j - ``GATE_BUDGET`` and its targets have arrived; otherwise its
clock stops until they do.  It bounds the actuation delay on the sample timeline whatever the
host's load, so a closed-loop test judges the control, not the machine.

The loop runs on its own clock: ``loop_rate_hz`` plant steps per wall-clock second
(time.monotonic), in batches at each wake-up (about every millisecond, or at once when input
arrives); a backlog over 0.05 s is skipped and counted (``skipped_steps``).  The load schedule of
the plant section runs on ``t_load``, the loop time since the first ``E`` command with a non-zero
value (0 before that).  A reset (:meth:`Board.reset`) runs the boot of :mod:`.boot` first.

The sketch's command watchdog (``watchdog_timeout_ms``; doc/board_watchdog.md): every line the
Commander dispatches to a sketch command feeds it (:meth:`Board.sketch_command`); on the board's
own clock, once the motor is enabled and no feed came for more than the timeout, the loop sets
the target to 0, disables the motor and prints ``WD:expired``; ``ME1`` clears the tripped flag
that ``WS`` reports.  ``setup()`` ends with a feed (the boot's end).  Without a watchdog (the
firmware's defaults) the loop keeps running with the last target applied while unplugged.
"""

from __future__ import annotations

import math
import select
import time

from .boot import boot_timeline
from .boot import DRIVER_ENABLED
from .motor import lpf_alpha
from .motor import MON_CURR_D
from .motor import MON_CURR_Q
from .motor import SPACE_VECTOR_PWM


BACKLOG_CAP_S = 0.05
WAKE_PERIOD_S = 0.001
GATE_BUDGET = 4  # samples a decision may lag its line with the test gate on
COAST = None  # drive state: phases floating


class Board:
    """The motor loop of one board: the plant, the driver, the firmware's motor object, a clock."""

    def __init__(self, plant, motor, loop_rate_hz: float, sketch):
        self.plant = plant
        self.motor = motor
        self.sketch = sketch
        self.loop_rate_hz = float(loop_rate_hz)
        self.dt = 1.0 / self.loop_rate_hz
        p = plant.params
        self.bus_voltage_v = p.bus_voltage_v
        self.supply_v = (
            p.bus_voltage_v
            if sketch.voltage_power_supply_v is None
            else float(sketch.voltage_power_supply_v)
        )
        self.steps = 0
        self.load_start = None  # step of the first enable command
        self.u_applied = 0.0  # what the plant got over the last step [V]
        self._i_meas = plant.i_q
        self._measured_at = -1  # step of the last measure()
        self.busy = 0  # free pacing: loop periods still taken by the last iteration
        self.fault = False  # the driver's outputs are off (driver_fault)
        self._boot = []  # pending boot events [(step, what)]; empty: loop() runs
        self.hold_zero = False  # booting after "Enable driver.": 0 V
        self.boot_lines = []  # messages printed by the boot, not yet emitted
        self.resets = 0
        # the test gate
        self.gate_on = False
        self.epoch = 0  # ME1 commands received
        self.lines_since_enable = 0
        self.targets_since_enable = 0
        self.gate_k, self.gate_triggers = -1, 0
        self.gate_holds = 0  # wake-ups at which the gate stopped the clock
        self.gate_held_s = 0.0
        self.skipped_steps = 0
        self.monitor_lines_sent = 0
        self.cpu_s = 0.0
        # the sketch's command watchdog
        self.wd_timeout_ms = sketch.watchdog_timeout_ms
        self.wd_fed_step = 0  # the last feed on the board's clock (steps run + skipped)
        self.wd_tripped = False  # the watchdog disabled the motor since the last ME1 (WS1)
        self.wd_trips = 0
        self.wd_trip_step = None  # the last trip, on the board's clock [steps]
        self.wd_trip_monotonic = None  # when the loop ran it (time.monotonic, within a wake-up)
        self.wd_trip_clock = None  # the trip step's time on the board's clock (time.monotonic)
        self._clock = None  # (time.monotonic, steps, skipped_steps) at the start of run()
        self.wd_max_feed_gap_steps = 0  # longest wait between feeds while enabled
        motor.power_up(sketch, self.bus_voltage_v)
        motor.enabled = 1  # switched on long ago: booted, init() enabled it
        self.vel_y = plant.speed
        motor.lpf_velocity.y_prev = plant.speed

        motor.add_enable_listener(self._on_enable)  # the load clock starts at the first ME1

    def _on_enable(self) -> None:
        self.wd_tripped = False
        if self.load_start is None:
            self.load_start = self.steps
        self.epoch += 1
        self.lines_since_enable = self.targets_since_enable = 0
        self.gate_k, self.gate_triggers = -1, 0

    def on_target(self) -> None:
        self.targets_since_enable += 1

    def set_gate(self, epoch: int, k: int, triggers: int) -> None:
        """Note that the controller decided on sample k of timeline ``epoch`` (triggers so far)."""
        self.gate_on = True
        if epoch == self.epoch:
            self.gate_k = max(self.gate_k, k)
            self.gate_triggers = max(self.gate_triggers, triggers)

    def _gate_open(self) -> bool:
        return (
            self.lines_since_enable <= self.gate_k + GATE_BUDGET
            and self.targets_since_enable >= self.gate_triggers
        )

    @property
    def load_time_s(self):
        return None if self.load_start is None else (self.steps - self.load_start) * self.dt

    @property
    def now_us(self) -> int:
        return int(self.steps * self.dt * 1e6)

    @property
    def booting(self) -> bool:
        return bool(self._boot)

    # ---- reset and boot ---------------------------------------------------------------------
    def reset(self) -> None:
        """Reset the MCU (watchdog, brown-out, DTR): firmware state from scratch, then the boot."""
        self.motor.power_up(self.sketch, self.bus_voltage_v)
        self.busy = 0
        self.fault = False
        self.hold_zero = False
        self.wd_tripped = False
        self.resets += 1
        self._boot = [
            (self.steps + int(round(t / self.dt)), what) for t, what in boot_timeline(self.sketch)
        ]

    def _boot_event(self, what) -> None:
        if what == DRIVER_ENABLED:
            self.motor.enabled = 1  # BLDCMotor::init -> enable(): 0 V from now on
            self.hold_zero = True
        elif what == 'ready':
            self.hold_zero = False
            self.motor.lpf_velocity.timestamp_prev_us = self.now_us
            self.wd_fed_step = self._ticks  # setup() ends: the watchdog starts from now
        else:
            self.boot_lines.append(what)

    # ---- the driver -----------------------------------------------------------------------
    def driver_fault(self) -> None:
        """Shut the driver's outputs down (over-current, under-voltage): latched until reset."""
        self.fault = True

    def _drive(self):
        """Return the q voltage the driver puts on the plant, or COAST."""
        motor = self.motor
        if self.fault:
            return COAST
        if self._boot:
            return 0.0 if self.hold_zero else COAST
        if not motor.enabled:
            return COAST if self.sketch.driver_enable_pin else 0.0
        lim = motor.driver_voltage_limit / (
            math.sqrt(3.0) if motor.foc_modulation == SPACE_VECTOR_PWM else 2.0
        )
        v = motor.voltage_q
        v = lim if v > lim else -lim if v < -lim else v
        return v * self.bus_voltage_v / self.supply_v

    # ---- the wall-clock loop ------------------------------------------------------------
    def run(self, stop, lock, read_input, port, emit) -> None:
        """Step in real time until ``stop`` is set; ``read_input()`` runs the received lines."""
        rate = self.loop_rate_hz
        chunk = max(1, int(rate * WAKE_PERIOD_S))
        cap = max(1, int(rate * BACKLOG_CAP_S))
        cpu0 = time.thread_time()
        t_base = time.monotonic()
        self._clock = (t_base, self.steps, self.skipped_steps)
        done = 0  # steps run or skipped since t_base
        held_since = None
        while not stop.is_set():
            with lock:
                now = time.monotonic()
                due = int((now - t_base) * rate) - done
                if due > cap and held_since is None:
                    self.skipped_steps += due - cap
                    done += due - cap
                    due = cap
                read_input()
                held = False
                while due > 0:
                    n = min(due, chunk)
                    ran = self.step(n, emit)
                    done += ran
                    due -= ran
                    if ran < n:  # the test gate: the clock stops, no burst to catch up later
                        held = True
                        break
                    if due:
                        read_input()
                if held:
                    self.gate_holds += 1
                    held_since = now if held_since is None else held_since
                    done = int((now - t_base) * rate)
                elif held_since is not None:
                    self.gate_held_s += now - held_since
                    held_since = None
                    done = int((now - t_base) * rate) - due
                fd = port.fd
                self.cpu_s = time.thread_time() - cpu0
            if fd is None:
                stop.wait(WAKE_PERIOD_S)
            else:
                try:
                    select.select([fd], [], [], WAKE_PERIOD_S)
                except (OSError, ValueError):  # unplugged meanwhile
                    pass

    # ---- loop periods -------------------------------------------------------------------------
    def step(self, n: int, emit) -> int:
        """Run N loop periods (fewer if the test gate holds); return how many ran."""
        ran = 0
        while ran < n:
            if self._boot:
                ran += self._boot_steps(n - ran, emit)
            else:
                m = self._watchdog(n - ran, emit)
                r = self._loop_steps(m, emit)
                ran += r
                if r < m:  # the test gate holds
                    break
        return ran

    # ---- the sketch's command watchdog --------------------------------------------------
    def sketch_command(self) -> None:
        """Feed the watchdog: the Commander dispatched a line to a sketch command."""
        if self.motor.enabled:
            self.wd_max_feed_gap_steps = max(
                self.wd_max_feed_gap_steps, self._ticks - self.wd_fed_step
            )
        self.wd_fed_step = self._ticks

    @property
    def _ticks(self) -> int:
        """Return the board's clock in loop periods: run, and skipped by a starved simulation."""
        return self.steps + self.skipped_steps

    def _watchdog(self, n: int, emit) -> int:
        """Trip the watchdog if it is due now; return how many of N periods run before it is."""
        if self.wd_timeout_ms is None or not self.motor.enabled:
            return n
        # loop(): if (enabled && micros() - fed > timeout) -- the first period past the timeout
        due = self.wd_fed_step + int(self.wd_timeout_ms * self.loop_rate_hz / 1000.0 + 1e-9) + 1
        now = self._ticks
        if now < due:
            return min(n, due - now)
        self.motor.target = 0.0
        self.motor.set_enabled(False)
        self.wd_tripped = True
        self.wd_trips += 1
        self.wd_trip_step, self.wd_trip_monotonic = self.steps, time.monotonic()
        if self._clock is not None:  # the period it fell due on the board's own clock (a starved
            # simulation may have skipped past it: an MCU's loop would have run then)
            t0, steps0, skipped0 = self._clock
            self.wd_trip_clock = t0 + (due - steps0 - skipped0) / self.loop_rate_hz
        emit(b'WD:expired\r\n')
        return n

    def watchdog_command(self, rest: str) -> str:
        """
        Run the sketch's ``W`` callback; return what it prints after the Commander's ``W``.

        ``WT``: the timeout in ms; ``WS``: 1 if the watchdog disabled the motor since the last
        ``ME1``; anything else (a bare ``W``: the keep-alive) ends the line.
        """
        sub = rest[0]
        if sub == 'T':
            return f'T{self.wd_timeout_ms}\r\n'
        if sub == 'S':
            return f'S{int(self.wd_tripped)}\r\n'
        return '\r\n'

    def _boot_steps(self, n: int, emit) -> int:
        """Run up to N periods of the boot (to its next event); return how many ran."""
        m = max(0, min(n, self._boot[0][0] - self.steps))
        if m:
            self._physics_only(m)
        while self._boot and self._boot[0][0] <= self.steps:
            self._boot_event(self._boot.pop(0)[1])
        for text in self.boot_lines:
            emit((text + '\r\n').encode('ascii'))
        self.boot_lines.clear()
        return m

    def _physics_only(self, n: int) -> None:
        advance = self.plant.advance
        start, dt, step = self.load_start, self.dt, self.steps
        u_cmd = self._coast_or(self._drive())
        for _ in range(n):
            t_load = 0.0 if start is None else (step - start) * dt
            u = advance(u_cmd, t_load)[0]
            step += 1
        if n:
            self.steps, self.u_applied = step, u

    def _coast_or(self, u_cmd) -> float:
        """Disable the plant's drive for COAST (it coasts), else enable it; the volts to pass."""
        self.plant.enabled = u_cmd is not COAST
        return 0.0 if u_cmd is COAST else u_cmd

    def _loop_steps(self, n: int, emit) -> int:
        """Run N loop periods of loop(): plant step, velocity filter, monitor count; the count."""
        plant = self.plant
        motor = self.motor
        advance, measure = plant.advance, plant.measure
        dt = self.dt
        motor.loop_foc()
        u_cmd = self._coast_or(self._drive())
        step = self.steps
        start = self.load_start
        tf = motor.vel_tf
        extra = self.sketch.extra_velocity_read
        lazy = tf == 0.0 and not extra  # y = x: measure only when printed
        a = lpf_alpha(tf, dt)
        b = 1.0 - a
        a2 = lpf_alpha(tf, 0.0)  # a second call in the same microsecond
        b2 = 1.0 - a2
        y = self.vel_y
        ds = motor.monitor_downsample
        top = motor.monitor_top()
        cnt = motor.monitor_cnt
        free = self.sketch.pacing == 'free'
        busy = self.busy
        u = self.u_applied
        gated = self.gate_on and motor.enabled
        ran = 0
        for _ in range(n):
            if gated and ds and cnt >= top and not busy and not self._gate_open():
                break  # this iteration would print a line the controller is not ready for
            ran += 1
            t_load = 0.0 if start is None else (step - start) * dt
            u = advance(u_cmd, t_load)[0]
            step += 1
            if busy:  # this period belongs to the last iteration (free pacing)
                busy -= 1
                continue
            if not lazy:
                w, self._i_meas = measure()
                y = a * y + b * w
                if extra:
                    y = a2 * y + b2 * w
                self._measured_at = step
            if ds:
                if cnt < top:
                    cnt += 1
                else:
                    cnt = 0
                    self.steps, self.u_applied, self.vel_y = step, u, y
                    self.monitor(emit)
                    self.lines_since_enable += 1
                    y = self.vel_y
                    if free:
                        busy += 1
        self.steps, self.u_applied, self.vel_y = step, u, y
        motor.monitor_cnt, self.busy = cnt, busy
        motor.lpf_velocity.y_prev, motor.lpf_velocity.timestamp_prev_us = y, self.now_us
        return ran

    def command_ran(self) -> None:
        """Commander ran a line: with free pacing that iteration takes one more period."""
        if self.sketch.pacing == 'free' and not self._boot:
            self.busy += 1

    def _measure_now(self) -> None:
        """With Tf = 0 the velocity is only needed when it is printed: measure then."""
        if self._measured_at != self.steps:
            w, self._i_meas = self.plant.measure()
            self._measured_at = self.steps
            if self.motor.vel_tf == 0.0 and self.vel_y == self.vel_y:  # a NaN stays (LPF)
                self.vel_y = w

    def _current(self) -> float:
        """LPF_current_q of the current sense's reading; exactly 0 without a current sense."""
        if not self.motor.current_sense:
            return 0.0
        return self.motor.lpf_current_q(self._i_meas, self.now_us)

    def monitor(self, emit) -> None:
        """Print one line of the selected variables, as FOCMotor::monitor does."""
        motor = self.motor
        mv = motor.monitor_variables
        if not mv & 0x7F:
            return
        self._measure_now()
        current = self._current() if mv & (MON_CURR_Q | MON_CURR_D) else 0.0
        values = (motor.target, motor.voltage_q, 0.0, current, 0.0, self.vel_y, self.plant.theta)
        if emit(motor.monitor_line(values)):
            self.monitor_lines_sent += 1

    def measure_all(self) -> list:
        """
        Return the seven variables ``MMG`` prints: target, voltage.q, voltage.d, current.q,...

        current.q/d are the motor's ``current``, which voltage mode never updates (0).
        """
        self._measure_now()
        m = self.motor
        return [m.target, m.voltage_q, 0.0, 0.0, 0.0, self.vel_y, self.plant.theta]
