# SPDX-FileCopyrightText: 2026 nt_event_control maintainers
# SPDX-License-Identifier: Apache-2.0

"""
The identification experiments: safe voltage pulses, steps and a coast-down on a drive.

One sequence (:func:`run_experiments`) runs on either drive:

* :class:`LinkDrive` -- a SimpleFOC board over its serial port (:class:`~.link.CommanderLink`,
  the bridge's link: configuration, machine-readable replies, zero target and ``ME0`` on close);
* :class:`PlantDrive` -- the simulated plant (:class:`~..core.pmsm.PMSMPlant`) at the sample
  rate, with the monitor's quantization, no serial link.

The sequence starts from rest (0 V until the speed settles; a rotor still turning then stops
it); every sample is checked against the current limit (default: the rated current) and the
speed limit, and the motor stopped (zero target, disabled) on any limit, fault or stop signal:

1. **probe**: pulses of u_q from standstill, each 10 ms on and 30 ms at 0 V, doubled from
   0.5 % of the voltage limit until the peak current reaches 15 % of the current limit.  From
   rest the response is linear, so the peak current per volt g sizes every later step:
   |delta u_q| <= 0.6 I_limit / g keeps each step's peak at 60 % of the limit.  No current at
   half the voltage limit: no current sense (or open phases).
2. **steps**: a staircase of at most 8 steps of u_q, each at most the step above, up to the
   level that spins the motor at 70 % of the speed limit (k_t estimated on the first step),
   down by half the levels and up again; each level held until the speed settles.  A rotor
   that does not turn on the first step (locked) stops it.
3. **pulse train**: at the top level, u_q alternates by one step every 10 ms, 40 times, up to
   10 x more when the current noise at rest exceeds 1 % of the current limit (the electrical
   transients, for R_s and L_s);
4. **coast-down**: from the top the drive is disabled and the speed recorded until it has
   fallen to 40 % (at most 1.5 s): B / J.

While the motor is enabled a target line goes out at least every ``keepalive_s`` (any line to
the motor letter feeds the board's watchdog).
"""

from __future__ import annotations

import contextlib
import math
import threading
import time

import numpy as np

from ..core.identification import Record


PROBE_ON_S, PROBE_OFF_S = 0.010, 0.030
PROBE_START = 0.005  # of the voltage limit
PROBE_TARGET = 0.15  # of the current limit
STEP_PEAK = 0.6  # of the current limit, per step
SPEED_TOP = 0.7  # of the speed limit
COAST_END, COAST_MAX_S = 0.4, 1.5
SETTLE_CHUNK_S, SETTLE_MIN_S, SETTLE_MAX_S = 0.010, 0.030, 0.6
LOCKED_SPEED = 0.02  # of the speed limit
REST_NOISE_S = 0.2  # the noise at rest measured over this long
PULSES, PULSES_MAX_FACTOR, PULSE_S = 40, 10.0, 0.010


class ExperimentAborted(RuntimeError):
    """The experiment stopped (limit, fault, stop signal); the motor is disabled."""


class LimitReached(ExperimentAborted):
    """A measured value passed the current or the speed limit."""


class NoCurrentSense(ExperimentAborted):
    """The board reports no current (no current sense linked, or the phases are open)."""


class LockedRotor(ExperimentAborted):
    """Current flows but the rotor does not turn."""


class Limits:
    """The limits every sample is checked against (checked on creation)."""

    def __init__(self, current_a: float, speed_rad_s: float, voltage_v: float):
        for name, v in (
            ('current_limit_a', current_a),
            ('speed_limit_rpm', speed_rad_s),
            ('voltage_limit_v', voltage_v),
        ):
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
                raise ValueError(f'{name} must be a finite number > 0, got {v!r}')
        self.current_a, self.speed_rad_s, self.voltage_v = current_a, speed_rad_s, voltage_v

    def check(self, i_q: float, speed: float) -> str | None:
        if abs(i_q) > self.current_a:
            return f'current limit reached: |i_q| = {abs(i_q):.3g} A > {self.current_a:.3g} A'
        if abs(speed) > self.speed_rad_s:
            return (
                f'speed limit reached: {abs(speed) * 30 / math.pi:.0f} rpm > '
                f'{self.speed_rad_s * 30 / math.pi:.0f} rpm'
            )
        return None


class _Samples:
    """Growing arrays of (u_q, i_q, speed, enabled) for one experiment (bounded by it)."""

    def __init__(self):
        self.u, self.i, self.w, self.en = [], [], [], []

    def add(self, u, i, w, en):
        self.u.append(u)
        self.i.append(i)
        self.w.append(w)
        self.en.append(en)

    def __len__(self):
        return len(self.u)

    def record(self, fs, quantization, rest_noise=None) -> Record:
        n = len(self.u)  # the lists grow in u, i, w, en order: the first n of each
        return Record(fs, self.u[:n], self.i[:n], self.w[:n], self.en[:n], quantization,
                      rest_noise)  # fmt: skip


class PlantDrive:
    """
    The simulated plant at the sample rate: u_q held per sample, measurements rounded as monitored.

    ``plant``: a :class:`~..core.pmsm.PMSMPlant` built at dt = 1 / sample_rate_hz (with its sensor
    noise); ``decimals``: the monitor's (speed rad/s, current mA).
    """

    def __init__(
        self,
        plant,
        sample_rate_hz: float,
        limits: Limits,
        decimals: int = 3,
        stop_event: threading.Event | None = None,
    ):
        self.plant = plant
        self.fs = float(sample_rate_hz)
        self.limits = limits
        self.decimals = decimals
        self.quantization = (10.0**-decimals, 10.0**-decimals * 1e-3)
        self.data = _Samples()
        self.stop_event = stop_event or threading.Event()
        self.enabled = False
        self.stopped_reason = None
        self._u = 0.0
        self._k = 0  # samples advanced: the time of the plant's load schedule

    def start(self) -> None:
        self.plant.enabled = True
        self.enabled = True

    def _sample(self):
        w, i = self.plant.measure()
        d = self.decimals
        return round(w, d), round(i * 1e3, d) * 1e-3

    def run(self, u_q: float | None, n: int) -> None:
        """Hold u_q (None: drive off) for n samples, each checked; raises on a limit."""
        if u_q is None:
            self.plant.enabled = False
            self.enabled = False
        elif not self.enabled:
            self.start()
        for _ in range(n):
            if self.stop_event.is_set():
                self.stop('stop signal')
                raise ExperimentAborted('stopped by a signal: motor disabled, nothing written')
            w, i = self._sample()
            applied = self._u if self.enabled else 0.0
            self.data.add(applied, i, w, self.enabled)
            why = self.limits.check(i, w)
            if why:
                self.stop(why)
                raise LimitReached(why + ': zero target, motor disabled')
            self._u = 0.0 if u_q is None else float(u_q)
            self.plant.advance(self._u if self.enabled else 0.0, self._k / self.fs)  # its T_L(t)
            self._k += 1

    def stop(self, reason: str = 'done') -> None:
        self._u = 0.0
        self.plant.enabled = False
        self.enabled = False
        self.stopped_reason = reason

    def close(self) -> None:
        self.stop('closed')


class LinkDrive:
    """
    A board over a :class:`~.link.CommanderLink`: the link's reader thread delivers the samples.

    A hold of n samples counts from the first sample whose reported u_q shows the command (or,
    for the drive off, whose enable state does): in the board's time, whatever the host's
    delays.

    ``link``: built with :func:`~.config.make_link` (its ``on_sample`` / ``on_event`` are taken
    over); ``connect_timeout_s``: give up when the board is not running by then.
    """

    def __init__(
        self,
        link,
        limits: Limits,
        keepalive_s: float = 0.01,
        connect_timeout_s: float = 20.0,
        stop_event: threading.Event | None = None,
        log=print,
    ):
        self.link = link
        self.fs = link.fs
        self.limits = limits
        self.keepalive = max(1, int(round(keepalive_s * self.fs)))
        self.connect_timeout_s = connect_timeout_s
        d = link.cfg.monitor_decimals
        self.quantization = (10.0**-d, 10.0**-d * 1e-3)
        self.data = _Samples()
        self.stop_event = stop_event or threading.Event()
        self.log = log
        self.enabled = False
        self.stopped_reason = None
        self._cond = threading.Condition()
        self.lock = self._cond  # held while the samples are read as a record
        self._abort = None
        self._u = 0.0
        self._want_enabled = False
        self._since_sent = 0
        self._stop_reader = threading.Event()
        self._thread = None
        self._applied_at = None  # index of the first sample showing the last command
        self._expect = None  # the u_q it must show (None: the drive off)
        self._tol = 0.6 * 10.0**-link.cfg.monitor_decimals
        self._own_stops = set()  # safe-stop reasons of the sequence itself (not faults)
        self._late = 0
        link.on_sample = self._on_sample
        link.on_event = self._on_event

    def _on_event(self, level, text):
        if any(text.startswith(r) for r in self._own_stops):
            self.log(f'[link] {text}')
        elif 'from its stamp' in text:  # lines late on a busy host: said once, then counted
            self._late += 1
            if self._late == 1:
                self.log(f'[link {level}] {text} (further late lines counted, not shown)')
        elif level in ('warning', 'error', 'info'):
            self.log(f'[link {level}] {text}')

    def _on_sample(self, k, sample, arrival_ns, u_q):
        link = self.link
        with self._cond:
            if not self._want_enabled and not self.enabled and len(self.data) == 0:
                return  # before the experiment
            i, w = sample.current_q_a, sample.velocity_rad_s
            en = bool(link.board_enabled)
            self.data.add(u_q, i, w, en)
            if self._applied_at is None and (
                (not en) if self._expect is None else (en and abs(u_q - self._expect) <= self._tol)
            ):
                self._applied_at = len(self.data) - 1  # the first sample that shows the command
            why = self.limits.check(i, w)
            if why and self._abort is None:
                link.safe_stop(why)
                self._want_enabled = False
                self._abort = LimitReached(why + ': zero target, motor disabled')
            elif self._want_enabled:
                self._since_sent += 1
                if self._since_sent >= self.keepalive:  # feeds the board's watchdog too
                    link.send_target(self._u)
                    self._since_sent = 0
            self._cond.notify_all()

    def start(self) -> None:
        """Connect and configure (the link enables the motor at 0 V once running)."""
        link = self.link
        self._thread = threading.Thread(target=link.run, args=(self._stop_reader,), daemon=True)
        self._thread.start()
        deadline = time.monotonic() + self.connect_timeout_s
        while link.state != 'running':
            if self.stop_event.is_set():
                raise ExperimentAborted('stopped by a signal before the board was running')
            fail = link.last_failure or ''
            why_none = 'no failure reported'
            if 'no current sense' in fail:
                raise NoCurrentSense(fail)
            if link.state == 'fault':
                raise ExperimentAborted(f'the drive faulted: {link.fault_reason}')
            if time.monotonic() > deadline:
                raise ExperimentAborted(
                    f'the board is not running after {self.connect_timeout_s:g} s '
                    f'(state {link.state}): {fail or why_none}'
                )
            time.sleep(0.02)
        with self._cond:
            self.enabled = self._want_enabled = True
            self._u = 0.0
        link.send_target(0.0)

    def run(self, u_q: float | None, n: int) -> None:
        """Hold u_q (None: drive off, coasting) for n more samples; raises on a limit or fault."""
        link = self.link
        with self._cond:
            self._applied_at = None
            if u_q is None:
                self._expect = None
                if self._want_enabled:
                    self._own_stops.add('coast-down')
                    link.safe_stop('coast-down')
                self._want_enabled = self.enabled = False
                self._u = 0.0
            else:
                self._u = float(u_q)
                self._expect = link.cfg.sent_value(self._u)
                self._want_enabled = self.enabled = True
                self._since_sent = 0
                link.send_target(self._u)
            deadline = time.monotonic() + 2.0 + 2.0 * n / self.fs
            # n samples counted from the first that shows the command applied: lines the board
            # printed before it got the command (queued on a busy host) do not count
            while self._applied_at is None or len(self.data) < self._applied_at + n:
                if self._abort is not None:
                    raise self._abort
                if self.stop_event.is_set():
                    self._stop_locked('stop signal')
                    raise ExperimentAborted('stopped by a signal: motor disabled, nothing written')
                if link.state not in ('running',):
                    self._stop_locked(f'link {link.state}')
                    raise ExperimentAborted(
                        f'the link left running (state {link.state}'
                        + (f': {link.fault_reason}' if link.fault_reason else '')
                        + '): motor disabled'
                    )
                if time.monotonic() > deadline:
                    self._stop_locked('no samples')
                    raise ExperimentAborted('the board stopped sending samples: motor disabled')
                self._cond.wait(0.05)
            if self._abort is not None:
                raise self._abort

    def _stop_locked(self, reason):
        self._want_enabled = self.enabled = False
        self._u = 0.0
        self.stopped_reason = reason
        if self.link.state == 'running':
            self._own_stops.add(reason)
            self.link.safe_stop(reason)

    def stop(self, reason: str = 'done') -> None:
        with self._cond:
            self._stop_locked(reason)

    def close(self) -> None:
        """Zero target, ``ME0``, port closed (the link's own safe close)."""
        with self._cond:
            self._want_enabled = self.enabled = False
        self._stop_reader.set()
        self.link.shutdown()
        if self._thread is not None:
            self._thread.join(timeout=5.0)


def _detrended_std(x) -> float:
    """Return the standard deviation about the least-squares line (a drift is not noise)."""
    x = np.asarray(x, dtype=float)
    t = np.arange(x.size, dtype=float)
    return float(np.std(x - np.polyval(np.polyfit(t, x, 1), t)))


def _settle(drive, u_q: float, limits: Limits) -> int:
    """Hold u_q until the speed settles; return the samples held."""
    fs = drive.fs
    chunk = max(2, int(round(SETTLE_CHUNK_S * fs)))
    held = 0
    last = None
    while True:
        drive.run(u_q, chunk)
        held += chunk
        w = float(np.mean(drive.data.w[-chunk:]))
        if held >= SETTLE_MIN_S * fs and last is not None:
            if abs(w - last) <= max(0.005 * abs(w), 1e-3 * limits.speed_rad_s):
                return held
        if held >= SETTLE_MAX_S * fs:
            return held
        last = w


def run_experiments(drive, limits: Limits, log=print) -> Record:
    """
    Run probe, steps and coast-down (module docstring) on a started drive; return the record.

    Raises :class:`ExperimentAborted` (the motor already stopped) when anything goes wrong.
    """
    fs = drive.fs
    data = drive.data
    on, off = max(2, int(PROBE_ON_S * fs)), max(2, int(PROBE_OFF_S * fs))
    # 0 V until the speed settles: the link's current-sense pulse at configuration may leave a
    # light rotor turning slowly (a gimbal motor: about 100 rpm), and at 0 V it brakes through R_s
    # (i_q = -k_t w / R_s, every sample checked against the current limit); a rotor still turning
    # then is driven from outside, or too fast to brake within the limit
    drive.run(0.0, off)
    _settle(drive, 0.0, limits)
    rest = np.asarray(data.w[-off:])
    w_start = abs(float(np.mean(rest)))  # the mean: the sensor noise averages out
    if w_start > max(LOCKED_SPEED * limits.speed_rad_s, 3.0 * float(np.std(rest)) / off**0.5):
        drive.stop('turning at start')
        raise ExperimentAborted(
            f'the rotor turns at {w_start * 30 / math.pi:.0f} rpm after '
            f'{len(data) / fs:.2g} s at 0 V: the experiments start from rest -- let it stop; '
            f'motor disabled'
        )
    n_rest = max(off, int(REST_NOISE_S * fs))  # 400 samples at 2 kHz: the std within 4 %
    drive.run(0.0, n_rest)
    rest_noise = (_detrended_std(data.w[-n_rest:]), _detrended_std(data.i[-n_rest:]))
    noise_a = rest_noise[1]
    # 1. probe
    u = PROBE_START * limits.voltage_v
    gain = None
    while True:
        k0 = len(data)
        drive.run(u, on)
        drive.run(0.0, off)
        peak = float(np.max(np.abs(data.i[k0:])))  # the pulse's response and its decay
        if np.all(np.asarray(data.i[k0:]) == 0.0) and u >= 0.05 * limits.voltage_v:
            drive.stop('no current')
            raise NoCurrentSense(
                f'i_q reads exactly 0 A at {u:.3g} V pulses: no current sense linked '
                f'(motor.linkCurrentSense) -- motor disabled'
            )
        if peak >= PROBE_TARGET * limits.current_a:
            gain = peak / u
            break
        if u >= 0.5 * limits.voltage_v:
            drive.stop('no current')
            raise NoCurrentSense(
                f'{u:.3g} V pulses drive only {peak:.3g} A peak: no current sense reading, or '
                f'the phases are open -- motor disabled'
            )
        u = min(2.0 * u, 0.5 * limits.voltage_v)
    du_max = STEP_PEAK * limits.current_a / gain
    log(
        f'probe: {gain:.4g} A/V peak from rest ({1.0 / gain:.4g} ohm apparent); '
        f'steps up to {du_max:.3g} V'
    )
    # 2. steps: the first level gives k_t
    u1 = min(du_max, 0.3 * limits.voltage_v)
    k0 = len(data)
    _settle(drive, u1, limits)
    n_end = max(4, int(0.2 * (len(data) - k0)))
    w_end = float(np.mean(data.w[-n_end:]))
    i_end = float(np.mean(data.i[-n_end:]))
    i_peak = float(np.max(np.abs(data.i[k0:])))
    if abs(w_end) < LOCKED_SPEED * limits.speed_rad_s and abs(i_end) > 0.5 * i_peak:
        drive.stop('locked rotor')
        raise LockedRotor(
            f'{abs(i_end):.3g} A flow at {u1:.3g} V but the rotor turns at '
            f'{abs(w_end) * 30 / math.pi:.3g} rpm: locked or braked rotor -- motor disabled'
        )
    kt = (u1 - i_end / gain) / w_end if w_end else math.inf
    u_top = min(SPEED_TOP * limits.speed_rad_s * kt, 0.8 * limits.voltage_v, 8 * du_max)
    n_levels = min(8, max(3, math.ceil(u_top / du_max)))  # each step <= du_max
    levels = [u_top * j / n_levels for j in range(1, n_levels + 1)]
    half = n_levels // 2  # up, down by half the levels, up again
    sequence = levels + levels[-2::-1][:half] + levels[slice(n_levels - half, None)]
    log(
        f'steps: k_t ~ {kt:.4g} N m/A on the first step; {len(sequence)} levels up to '
        f'{u_top:.3g} V'
    )
    for lv in sequence:
        _settle(drive, lv, limits)
    # 3. pulse train at the top: current transients for R and L, as many as the noise needs
    du = min(du_max, u_top)
    pulses = int(
        PULSES * min(PULSES_MAX_FACTOR, max(1.0, (noise_a / (0.01 * limits.current_a)) ** 2))
    )
    n_on = max(4, int(PULSE_S * fs))
    for _ in range(pulses):
        drive.run(u_top - du, n_on)
        drive.run(u_top, n_on)
    log(
        f'pulse train: {pulses} pulses of {du:.3g} V, {n_on} samples each '
        f'(current noise {1e3 * noise_a:.3g} mA at rest)'
    )
    # 4. coast-down
    w0 = abs(float(np.mean(data.w[-4:])))
    chunk = max(2, int(0.02 * fs))
    coasted = 0
    while coasted < COAST_MAX_S * fs:
        drive.run(None, chunk)
        coasted += chunk
        if abs(float(np.mean(data.w[-4:]))) < COAST_END * w0:
            break
    drive.stop('done')
    log(f'coast-down: {coasted / fs:.3g} s from {w0 * 30 / math.pi:.0f} rpm')
    with getattr(drive, 'lock', contextlib.nullcontext()):  # the link's reader appends
        return data.record(fs, drive.quantization, rest_noise)
