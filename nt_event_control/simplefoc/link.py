# SPDX-FileCopyrightText: 2026 nt_event_control maintainers
# SPDX-License-Identifier: Apache-2.0

"""
A SimpleFOC board over a serial port: connect, configure, stream, fail safe, reconnect.

No ROS here: :class:`CommanderLink` is driven by one reader thread (:meth:`run`) and
takes targets from any thread (:meth:`send_target`).  The bridge node is a thin shell
around it.

Life of a connection (``state``):

``disconnected``
    Nothing is written.  The port is (re)opened after a back-off that doubles from
    ``backoff_initial_s`` to ``backoff_max_s``; a target that arrives now is dropped
    and counted (``targets_dropped``): no command is ever sent blind.
``configuring``
    Port open.  ``@3`` (machine-readable replies) is repeated until the board answers
    (it may be booting: ``boot_timeout_s``), then every line of
    :meth:`CommanderConfig.setup_sequence` is sent with the motor disabled and its
    reply checked (``reply_timeout_s``).  The monitoring line rate is then measured for
    ``rate_check_s`` and must be within ``rate_tolerance`` of ``sample_rate_hz`` (the
    rate the observer and controller were discretised at).  Any failure closes the
    port and backs off.  Then, motor still disabled, it waits until ``ready()`` says
    the loop is wired (the node: observer and controller listen, a controller
    publishes), so the timeline starts with them.  Targets are dropped and counted.
``running``
    ``ME1`` sent and acknowledged.  Monitoring lines become samples; every target is
    written at once, and the board's echo of it is counted (``target_acks``).  A target
    not echoed within ``reply_timeout_s`` means the board reset (back to its power-up
    settings, which would make the monitoring columns mean something else) or left
    machine-readable mode: it is a fault like a serial error, and the board is
    configured again.

Faults: a read or write error (port gone, cable pulled) -> best-effort zero target and
disable, close, back off, reconnect.  :meth:`safe_stop` (a lost controller) writes a
zero target and disables the motor; the next target re-enables it first.
:meth:`shutdown` does the same and closes the port.

Sample clock: every complete monitoring line (also one that is dropped) is one sample,
so the k-th line after the motor was enabled is sample k, at t_k = k / sample_rate_hz
on a timeline that starts at 0 with each connection.  The arrival time of each line
is compared with t_k (``arrival lag``) to show how far the stamps are from arrival;
raw arrival times come in bursts (USB frames, thread scheduling) and would not sit on
the sample grid the nodes discretise on.
"""

from __future__ import annotations

from collections import Counter
import math
import re
import threading
import time

from .protocol import CommanderConfig
from .protocol import DroppedLine
from .protocol import MALFORMED
from .protocol import OUT_OF_RANGE
from .protocol import PARTIAL
from ..core.errors import ParameterError


DISCONNECTED, CONFIGURING, RUNNING = 'disconnected', 'configuring', 'running'
MAX_LINE_BYTES = 256  # longer without an end of line: garbage, dropped as malformed


class LinkError(RuntimeError):
    """The board did not answer as expected; the message says what and what to check."""


class CommanderLink:
    """One SimpleFOC motor behind a serial port (pyserial)."""

    def __init__(
        self,
        cfg: CommanderConfig,
        port: str,
        baud_rate: int,
        sample_rate_hz: float,
        *,
        on_sample=None,
        on_event=None,
        reply_timeout_s: float = 0.5,
        boot_timeout_s: float = 3.0,
        backoff_initial_s: float = 0.1,
        backoff_max_s: float = 2.0,
        rate_check_s: float = 0.5,
        rate_tolerance: float = 0.1,
        serial_factory=None,
        ready=None,
    ):
        for name, value in (
            ('reply_timeout_s', reply_timeout_s),
            ('boot_timeout_s', boot_timeout_s),
            ('reconnect_backoff_initial_s', backoff_initial_s),
            ('reconnect_backoff_max_s', backoff_max_s),
            ('rate_check_s', rate_check_s),
            ('sample_rate_hz', sample_rate_hz),
        ):
            if (
                isinstance(value, bool)
                or not isinstance(value, (int, float))
                or not (math.isfinite(value) and value > 0)
            ):
                raise ParameterError(name, f'must be a finite number > 0, got {value!r}')
        if backoff_max_s < backoff_initial_s:
            raise ParameterError(
                'reconnect_backoff_max_s',
                f'must be >= reconnect_backoff_initial_s '
                f'({backoff_initial_s}), got {backoff_max_s}',
            )
        if not (isinstance(rate_tolerance, (int, float)) and 0 < rate_tolerance < 1):
            raise ParameterError('rate_tolerance', f'must be in (0, 1), got {rate_tolerance!r}')
        if isinstance(baud_rate, bool) or not isinstance(baud_rate, int) or baud_rate <= 0:
            raise ParameterError(
                'baud_rate', f'must be a positive integer [bit/s], got {baud_rate!r}'
            )
        if not isinstance(port, str) or not port:
            raise ParameterError(
                'port', f'must be a device path such as /dev/ttyACM0, got {port!r}'
            )
        self.cfg, self.port, self.baud_rate, self.fs = cfg, port, baud_rate, float(sample_rate_hz)
        self.reply_timeout_s, self.boot_timeout_s = reply_timeout_s, boot_timeout_s
        self.backoff_initial_s, self.backoff_max_s = backoff_initial_s, backoff_max_s
        self.rate_check_s, self.rate_tolerance = rate_check_s, rate_tolerance
        self.on_sample = on_sample or (lambda k, sample, arrival_ns: None)
        self.on_event = on_event or (lambda level, text: None)
        self.ready = ready or (lambda: True)  # enable only once this says the loop is wired
        self.max_lag_ms = max(
            10.0, 20e3 / self.fs
        )  # |arrival - stamp| beyond this is warned about
        if serial_factory is None:
            import serial  # pyserial

            serial_factory = serial.Serial
        self._serial_factory = serial_factory
        self._ser = None
        self._lock = threading.Lock()  # state, writes, counters shared with send_target
        self._buf = b''
        self.state = DISCONNECTED
        self.motor_enabled = False  # as far as the bridge knows (acknowledged ME1, no ME0 since)
        self.last_sent_u = 0.0  # the value the firmware holds (rounded as sent)
        # counters
        self.bytes_sent = self.bytes_received = 0
        self.commands_sent = 0  # every line written
        self.targets_sent = 0  # target lines written while running (the actuation messages)
        self.target_acks = 0  # the board's echoes of target lines
        self.targets_dropped = 0  # targets that arrived while not running: never written
        self.samples = 0  # monitoring lines accepted (all connections)
        self.dropped = Counter()  # input lines not published, by cause
        self.other_lines = 0  # replies, debug text: neither samples nor target echoes
        self.device_errors = 0  # "err" replies while running
        self.connections = 0  # successful configurations
        self.connect_failures = 0
        self.serial_errors = 0
        self.safe_stops = 0
        self.measured_rate_hz = None
        self.lag_ms = []  # arrival - t_k per sample, this connection (bounded)
        self._k = -1
        self._t0_ns = None
        self._echoes_pending = 0  # target lines written whose echo has not come back yet
        self._echo_wait_since = None
        self.echo_timeouts = 0  # the board stopped echoing targets (reset, or lost machine mode)
        self.lag_warnings = 0  # stamps drifted from arrival times (firmware loop rate not steady)
        self._backoff = backoff_initial_s
        self._next_attempt = 0.0
        self._last_fail_text = None

    # ---- writes (any thread) ------------------------------------------------------------
    def send_target(self, u_q_volts: float) -> bool:
        """
        Write the target at once if running (re-enabling after a safe stop).

        Else drop and count.
        """
        with self._lock:
            if self.state != RUNNING:
                self.targets_dropped += 1
                return False
            if not self.motor_enabled:
                if not self._write_locked(self.cfg.enable(True), targets=0):
                    self.targets_dropped += 1
                    return False
                self.motor_enabled = True
                self.on_event('info', 'motor enabled again for a new command')
            if not self._write_locked(self.cfg.target(u_q_volts)):
                self.targets_dropped += 1
                return False
            self.targets_sent += 1
            self.last_sent_u = self.cfg.sent_value(u_q_volts)
            return True

    def safe_stop(self, reason: str) -> None:
        """Zero target and disable the motor (if connected); the next target re-enables it."""
        with self._lock:
            self.safe_stops += 1
            if self.state == RUNNING:
                self._write_locked(self.cfg.target(0.0) + self.cfg.enable(False))
            self.motor_enabled = False
            self.last_sent_u = 0.0
        self.on_event('error', f'{reason}: zero target and motor disabled')

    def _write_locked(self, data: bytes, targets: int = 1) -> bool:
        """Write ``data`` holding ``targets`` target lines (each will be echoed)."""
        ser = self._ser
        if ser is None:
            return False
        try:
            ser.write(data)
        except Exception as err:  # SerialException, OSError, SerialTimeoutException
            self._fault_locked(f'write failed: {err}')
            return False
        self.bytes_sent += len(data)
        self.commands_sent += data.count(self.cfg.eol.encode())
        if targets and self.state == RUNNING:
            if self._echoes_pending == 0:
                self._echo_wait_since = time.monotonic()
            self._echoes_pending += targets
        return True

    def _fault_locked(self, text: str) -> None:
        """Handle a serial error: best-effort zero target + disable, then disconnected."""
        if self.state == DISCONNECTED:
            return
        self.serial_errors += 1
        ser = self._detach_locked()
        if ser is not None:
            try:
                ser.write(self.cfg.target(0.0) + self.cfg.enable(False))
            except Exception:
                pass
        _close_quietly(ser)
        self._next_attempt = time.monotonic() + self._backoff
        self.on_event(
            'error',
            f'serial error on {self.port} ({text}): zero target and disable sent as far as '
            f'possible; reconnecting with back-off, no command is sent until then',
        )

    def _detach_locked(self):
        """Disconnected from now on; returns the port object (or None) for the caller to close."""
        ser, self._ser = self._ser, None
        self.state = DISCONNECTED
        self.motor_enabled = False
        return ser

    # ---- the reader thread --------------------------------------------------------------
    def run(self, stop: threading.Event) -> None:
        """Connect, stream and reconnect until ``stop`` is set."""
        while not stop.is_set():
            if self.state == DISCONNECTED:
                delay = self._next_attempt - time.monotonic()
                if delay > 0:
                    stop.wait(min(delay, 0.05))
                    continue
                self._connect(stop)
                continue
            self._read_running()

    def _connect(self, stop: threading.Event) -> None:
        try:
            ser = self._serial_factory(
                self.port, self.baud_rate, timeout=0.02, write_timeout=0.5, exclusive=True
            )
        except Exception as err:
            self._connect_failed(f'cannot open {self.port}: {err}')
            return
        with self._lock:
            self._ser, self.state, self._buf = ser, CONFIGURING, b''
        try:
            self._configure(stop)
        except (
            Exception
        ) as err:  # LinkError, or pyserial's SerialException (an OSError) mid-configuration
            with self._lock:
                ser = self._detach_locked()
            _close_quietly(ser)
            self._connect_failed(str(err))
            return
        self._backoff = self.backoff_initial_s
        self._last_fail_text = None
        self.connections += 1
        self.on_event(
            'info',
            f'connected to {self.port} at {self.baud_rate} baud; monitoring at '
            f'{self.measured_rate_hz:.1f} lines/s (sample_rate_hz {self.fs:g}); motor enabled '
            f'(connection {self.connections})',
        )

    def _connect_failed(self, text: str) -> None:
        self.connect_failures += 1
        self._next_attempt = time.monotonic() + self._backoff
        level = 'warning' if text != self._last_fail_text else 'debug'
        self.on_event(level, f'{text}; retrying in {self._backoff:.2f} s')
        self._last_fail_text = text
        self._backoff = min(2.0 * self._backoff, self.backoff_max_s)

    def _configure(self, stop: threading.Event) -> None:
        cfg = self.cfg
        seq = cfg.setup_sequence()
        ser = self._ser
        ser.reset_input_buffer()
        first_line, first_reply = seq[0]
        deadline = time.monotonic() + self.boot_timeout_s
        while True:  # the board may be booting (many reset on open): repeat @3 until it answers
            self._write_config(first_line)
            if (
                self._await_reply(first_reply, min(0.25, self.reply_timeout_s), stop, first_line)
                is not None
            ):
                break
            if time.monotonic() > deadline or stop.is_set():
                raise LinkError(
                    f'no answer to {first_line!r} from {self.port} within boot_timeout_s = '
                    f'{self.boot_timeout_s} s: is a SimpleFOC Commander listening at '
                    f'{self.baud_rate} baud with eol {cfg.eol!r}?'
                )
        for line, reply in seq[1:]:
            self._write_config(line)
            if self._await_reply(reply, self.reply_timeout_s, stop, line, strict=True) is None:
                raise LinkError(
                    f'no reply matching {reply!r} to {line!r} within reply_timeout_s = '
                    f'{self.reply_timeout_s} s (motor letter {cfg.motor_letter!r}?)'
                )
        self.measured_rate_hz = rate = self._measure_rate(stop)
        if abs(rate / self.fs - 1.0) > self.rate_tolerance:
            raise LinkError(
                f'monitoring arrives at {rate:.1f} lines/s but sample_rate_hz is {self.fs:g} Hz '
                f'(tolerance {self.rate_tolerance:.0%}): '
                f"set sample_rate_hz to the firmware's loop rate / "
                f'monitor_downsample (motor not enabled)'
            )
        self._await_ready(stop)
        self._write_config(cfg.enable(True))
        if (
            self._await_reply(
                re.escape(cfg.motor_letter) + 'E1',
                self.reply_timeout_s,
                stop,
                'enable',
                strict=True,
            )
            is None
        ):
            raise LinkError(f'no acknowledgement of {cfg.enable(True)!r}')
        with self._lock:
            self.state = RUNNING
            self.motor_enabled = True
            self.last_sent_u = 0.0
            self._k = -1
            self._t0_ns = None
            self.lag_ms = []
            self._echoes_pending = 0
            self._echo_wait_since = None

    def _await_ready(self, stop) -> None:
        """
        Wait, motor disabled and monitoring drained, until ``ready()``.

        ``ready()`` means observer and controller listening.
        """
        if self.ready():
            return
        self.on_event(
            'info', 'board configured, motor disabled: waiting for the observer and controller'
        )
        while not stop.is_set() and not self.ready():
            self._lines()  # keep the input drained; these lines are before the timeline starts
        if stop.is_set():
            raise LinkError('stopped while waiting for the observer and controller')

    def _write_config(self, data: bytes) -> None:
        with self._lock:
            self._ser.write(data)
            self.bytes_sent += len(data)
            self.commands_sent += 1

    def _lines(self) -> list:
        """
        Return the complete lines read so far (bytes, without the end of line).

        Raises on a serial error.
        """
        ser = self._ser
        chunk = ser.read(max(1, ser.in_waiting))
        if chunk:
            self.bytes_received += len(chunk)
            self._buf += chunk
        if b'\n' not in self._buf:
            if len(self._buf) > MAX_LINE_BYTES:
                self.dropped[MALFORMED] += 1
                self._buf = b''
            return []
        *lines, self._buf = self._buf.split(b'\n')
        return [ln[:-1] if ln.endswith(b'\r') else ln for ln in lines]

    def _await_reply(self, pattern: str, timeout_s: float, stop, what, strict: bool = False):
        """
        Wait for a reply line matching ``pattern`` in full; other lines are skipped.

        With ``strict`` an ``err`` reply fails at once.
        """
        deadline = time.monotonic() + timeout_s
        rx = re.compile(pattern)
        while time.monotonic() < deadline and not stop.is_set():
            for raw in self._lines():
                text = raw.decode('ascii', 'replace').strip()
                if rx.fullmatch(text):
                    return text
                if strict and text.endswith('err'):  # "err", or "MQFerr" in machine-readable mode
                    raise LinkError(
                        f"the board answered 'err' to {what!r}: firmware without this command?"
                    )
        return None

    def _measure_rate(self, stop) -> float:
        """
        Return the monitoring lines per second over rate_check_s.

        Counted after the first line, to skip a partial one.
        """
        t_first = None
        count = 0
        deadline = time.monotonic() + self.rate_check_s + 0.5
        while time.monotonic() < deadline and not stop.is_set():
            lines = self._lines()
            now = time.monotonic()
            for raw in lines:
                if _looks_numeric(raw):
                    if t_first is None:
                        t_first = now
                        continue
                    count += 1
            if t_first is not None and now - t_first >= self.rate_check_s:
                return count / (now - t_first)
        if t_first is None:
            raise LinkError(
                f'no monitoring lines within {self.rate_check_s + 0.5:.1f} s after '
                f'{self.cfg.monitor_flags!r}: is motor.monitor() called in loop()?'
            )
        return count / max(time.monotonic() - t_first, 1e-9)

    def _read_running(self) -> None:
        try:
            lines = self._lines()
        except Exception as err:
            with self._lock:
                self._fault_locked(f'read failed: {err}')
            return
        since = self._echo_wait_since
        if since is not None and time.monotonic() - since > self.reply_timeout_s:
            with self._lock:
                self.echo_timeouts += 1
                self._fault_locked(
                    f'{self._echoes_pending} target(s) not echoed within reply_timeout_s = '
                    f'{self.reply_timeout_s} s: the board reset or left machine-readable mode; '
                    f'it is configured again'
                )
            return
        if not lines:
            return
        arrival_ns = time.monotonic_ns()
        cfg = self.cfg
        for raw in lines:
            try:
                text = raw.decode('ascii')
            except UnicodeDecodeError:
                self.dropped[MALFORMED] += 1
                self._k += 1  # a damaged line was still a sample of the board
                continue
            text = text.strip(' ')
            if not text:
                continue
            if _looks_numeric(raw):
                self._k += 1
                k = self._k
                if self._t0_ns is None:
                    self._t0_ns = arrival_ns
                try:
                    sample = cfg.parse_monitor(text)
                except DroppedLine as err:
                    self.dropped[err.cause] += 1
                    self.on_event(
                        'warning', f'dropped monitoring line {text[:60]!r}: {err} ({err.cause})'
                    )
                    continue
                lag_ms = (arrival_ns - self._t0_ns) / 1e6 - 1e3 * k / self.fs
                if len(self.lag_ms) < 200_000:
                    self.lag_ms.append(lag_ms)
                if abs(lag_ms) > self.max_lag_ms:
                    self.lag_warnings += 1
                    self.on_event(
                        'warning',
                        f"sample {k} arrived {lag_ms:+.1f} ms from its stamp: the board's "
                        f'line rate is not sample_rate_hz = {self.fs:g} Hz (a loop without a '
                        f'fixed rate?) or the host falls behind',
                    )
                self.samples += 1
                self.on_sample(k, sample, arrival_ns)
            elif cfg.is_target_reply(text):
                self.target_acks += 1
                with self._lock:
                    self._echoes_pending = max(0, self._echoes_pending - 1)
                    self._echo_wait_since = time.monotonic() if self._echoes_pending else None
            elif text.endswith('err'):
                self.device_errors += 1
                self.on_event('warning', "the board answered 'err' to a command")
            else:
                self.other_lines += 1

    # ---- end ------------------------------------------------------------------------------
    def shutdown(self) -> bool:
        """Zero target and disable the motor, then close.  True if the board acknowledged ME0."""
        acked = False
        with self._lock:
            running = self.state == RUNNING
            if running:
                self._write_locked(self.cfg.target(0.0) + self.cfg.enable(False))
        if running and self._ser is not None:
            try:
                acked = (
                    self._await_reply(
                        re.escape(self.cfg.motor_letter) + 'E0',
                        self.reply_timeout_s,
                        threading.Event(),
                        'disable',
                    )
                    is not None
                )
            except Exception:
                acked = False
        with self._lock:
            ser = self._detach_locked()
        _close_quietly(ser)
        return acked

    def counters(self) -> dict:
        lags = sorted(self.lag_ms)
        out = {
            'state': self.state,
            'connections': self.connections,
            'connect_failures': self.connect_failures,
            'serial_errors': self.serial_errors,
            'samples': self.samples,
            'targets_sent': self.targets_sent,
            'target_acks': self.target_acks,
            'targets_dropped': self.targets_dropped,
            'commands_sent': self.commands_sent,
            'bytes_sent': self.bytes_sent,
            'bytes_received': self.bytes_received,
            'dropped_partial': self.dropped[PARTIAL],
            'dropped_malformed': self.dropped[MALFORMED],
            'dropped_out_of_range': self.dropped[OUT_OF_RANGE],
            'other_lines': self.other_lines,
            'device_errors': self.device_errors,
            'safe_stops': self.safe_stops,
            'echo_timeouts': self.echo_timeouts,
            'lag_warnings': self.lag_warnings,
        }
        if lags:
            out['arrival_lag_ms_median'] = round(lags[len(lags) // 2], 3)
            out['arrival_lag_ms_max'] = round(lags[-1], 3)
            out['arrival_lag_ms_min'] = round(lags[0], 3)
        return out


def _close_quietly(ser) -> None:
    if ser is not None:
        try:
            ser.close()
        except Exception:  # closing a port that is already gone
            pass


def _looks_numeric(raw: bytes) -> bool:
    """
    Return whether ``raw`` looks like a monitoring line.

    A monitoring line starts with a digit, a sign or a point; every reply starts with a letter
    or '@'.
    """
    return bool(raw) and raw[:1] in b'0123456789+-.'
