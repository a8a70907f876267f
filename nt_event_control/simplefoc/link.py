# SPDX-FileCopyrightText: 2026 nt_event_control maintainers
# SPDX-License-Identifier: Apache-2.0

"""
A SimpleFOC board over a serial port: connect, configure, stream, fail safe, reconnect.

No ROS here: :class:`CommanderLink` is driven by one reader thread (:meth:`run`) and
takes targets from any thread (:meth:`send_target`).  The bridge node is a thin shell
around it.

Life of a connection (``state``):

``disconnected``
    No port.  It is (re)opened after a back-off that doubles from ``backoff_initial_s`` to
    ``backoff_max_s``, with DTR and RTS as ``dtr``/``rts`` say; a target that arrives now is
    dropped and counted (``targets_dropped``): no command is ever sent blind.
``configuring``
    Port open.  :meth:`CommanderConfig.flush_preamble` (a bare end of line, ``ME0``, ``M0``)
    ends any partial line in the board's buffer and disables the motor; ``@3``
    (machine-readable replies) is then repeated until the board answers (it may be booting:
    ``boot_timeout_s``), and every line of :meth:`CommanderConfig.setup_sequence` is sent with
    its reply checked (``reply_timeout_s``): torque/voltage mode, space-vector modulation, the
    voltage limit read back, the filters read back, the monitoring.  The monitoring line rate
    is then measured for ``rate_check_s`` on the sample timeline and must be within
    ``rate_tolerance`` of ``sample_rate_hz``, with at most 10 % of its lines invalid; then a
    test pulse of ``current_test_v`` (R_s x ``current_test_a``) for 10 lines, motor at rest,
    must draw at least half of ``current_test_a`` (exactly 0, or the boot message
    ``No current sense``: no current sense; without the pulse, a current column that is exactly
    0 in every line).  ``WT`` reads the sketch's
    watchdog timeout: a board that does not answer has no watchdog and is refused
    (``require_watchdog``) or run with a warning; ``keepalive_s`` must be at most a quarter of
    the timeout.  ``WS`` says whether the watchdog disabled the motor since the last ``ME1``: after
    this link had enabled the motor (and the board did not reset meanwhile) that is the board
    stopping by itself, a latched fault.  A failure backs off and
    tries again **with the port left open** (closing and reopening resets boards with an
    auto-reset circuit).
``configured``
    The board is configured and verified, the motor disabled.  It stays so until ``ready()``
    says the loop may start (the bridge is active, observer and controller listen), so the
    timeline starts with them (after a reconfiguration within one activation -- a reset, a silent
    board, a lost port -- without ``ME1``: the motor stays disabled until the controller's next
    command enables it, so it never sits enabled while the loop has not resumed); meanwhile the
    monitoring is drained (not published), ``ME`` is polled every ``status_poll_s`` and must
    answer ``ME0`` within ``reply_timeout_s``, and a boot message, a user-friendly reply or
    ``sample_timeout_s`` without a line sends it back to
    ``configuring``.  Then ``ME1`` is sent; a missing acknowledgement is a failed connection.
    :meth:`disarm` (the bridge deactivated) comes back here from ``running``.
``running``
    ``ME1`` sent and acknowledged.  Monitoring lines become samples; every target is written at
    once, and the board's echo of it is counted (``target_acks``); ``ME`` is polled every
    ``status_poll_s``; the keep-alive ``W`` is written whenever nothing else was for
    ``keepalive_s`` (this thread, the one that owns the port, writes it: when it stands still,
    the board's watchdog stops the motor).  The board reset or left machine-readable mode
    when: a target or a poll is not answered within ``reply_timeout_s``, no monitoring line
    comes for
    ``sample_timeout_s``, a boot message (``MOT: ...``) or a user-friendly reply
    (``Status: 1``) arrives.  Then zero target and ``ME0`` are written and the board is
    configured again, on the open port.
``fault``
    The drive stopped following (:mod:`.drive_check`: tripped, shut down, volts that are not
    volts) or the board disabled or enabled the motor by itself (status poll; its watchdog:
    ``WD:expired``, or ``WS1`` once this thread runs again after standing still longer than
    the board's timeout, or at the reconfiguration after a pulled cable).  Zero target and
    ``ME0`` are written, the fault is reported and **latched**: monitoring goes on (u_q
    published as 0), targets are dropped and counted, the motor is never enabled again until
    the bridge is restarted.
``closed``
    :meth:`shutdown` ran: zero target, ``ME0``, port closed; nothing is written any more, until
    :meth:`reopen` makes the link ``disconnected`` again for another :meth:`run` (the bridge
    cleaned up and configured again; that also clears a latched drive fault).

A read or write error (port gone, cable pulled) -> best-effort zero target and disable, close,
back off, reconnect.  :meth:`safe_stop` (a lost controller) writes a zero target and disables
the motor; the next target re-enables it first.

The u_q published with a sample is what the drive applies: the reported voltage.q while the
board is enabled, 0 from the board's ``ME0`` echo on (the firmware keeps printing the last
voltage.q after ``disable()``).  The enable state follows the board's ``E`` replies in the
order they arrive among the monitoring lines, so the lines printed before the board ran ``ME0``
keep their voltage.

Sample clock: every complete monitoring line (also one that is dropped) is one sample,
so the k-th line after the motor was enabled is sample k, at t_k = k / sample_rate_hz
on a timeline that starts at 0 with each connection.  The arrival time of each line
is compared with t_k (``arrival lag``) to show how far the stamps are from arrival;
raw arrival times come in bursts (USB frames, thread scheduling) and would not sit on
the sample grid the nodes discretise on.
"""

from __future__ import annotations

from collections import Counter
from collections import deque
import math
import re
import threading
import time

from .protocol import BANNER
from .protocol import classify_text
from .protocol import CommanderConfig
from .protocol import DroppedLine
from .protocol import ERROR_REPLY
from .protocol import MALFORMED
from .protocol import OUT_OF_RANGE
from .protocol import PARTIAL
from .protocol import USER_FRIENDLY
from .protocol import WATCHDOG_EXPIRED
from .protocol import WATCHDOG_ID
from ..core.errors import ParameterError
from ..histogram import SignedLogHistogram


DISCONNECTED, CONFIGURING, CONFIGURED, RUNNING, FAULT, CLOSED = (
    'disconnected',
    'configuring',
    'configured',
    'running',
    'fault',
    'closed',
)
MAX_LINE_BYTES = 256  # longer without an end of line: garbage, dropped as malformed
BOOT_TEXT_KEPT = 50  # boot messages kept from one configuration (for the log)
NO_CURRENT_SENSE = 'No current sense'  # FOCMotor::initFOC's boot message
CURRENT_TEST_LINES = 10  # monitoring lines of the current-sense test pulse (5 ms at 2 kHz)
# the rate check's last lines whose mean speed says "at rest" before the pulse: one line's
# speed noise (3 rpm) alone is a back-EMF of 25 % of the pulse on a motor of 0.05 ohm
REST_SPEED_LINES = 50
KEEPALIVES_PER_TIMEOUT = 4  # keepalive_s <= the board's timeout / 4: three may be late or lost


class LinkError(RuntimeError):
    """The board did not answer as expected; the message says what and what to check."""


def open_serial(port, baud_rate, *, timeout, write_timeout, exclusive, dtr, rts):
    """Open a pyserial port with DTR and RTS set before the open (pyserial applies them then)."""
    import serial  # pyserial

    ser = serial.Serial(None, baud_rate, timeout=timeout, write_timeout=write_timeout)
    ser.exclusive = exclusive
    ser.dtr, ser.rts = dtr, rts
    ser.port = port
    ser.open()
    return ser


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
        boot_timeout_s: float = 10.0,
        backoff_initial_s: float = 0.1,
        backoff_max_s: float = 2.0,
        rate_check_s: float = 0.5,
        rate_tolerance: float = 0.02,
        sample_timeout_s: float = 0.1,
        status_poll_s: float = 0.1,
        dtr: bool = True,
        rts: bool = True,
        drive_check=None,
        serial_factory=None,
        ready=None,
        require_watchdog: bool = True,
        keepalive_s: float = 0.025,
        invalid_samples_limit: int = 10,
        current_test_a: float = 0.0,
        current_test_v: float = 0.0,
        current_test_kt: float = 0.0,
    ):
        for name, value in (
            ('watchdog_keepalive_s', keepalive_s),
            ('reply_timeout_s', reply_timeout_s),
            ('boot_timeout_s', boot_timeout_s),
            ('reconnect_backoff_initial_s', backoff_initial_s),
            ('reconnect_backoff_max_s', backoff_max_s),
            ('rate_check_s', rate_check_s),
            ('sample_rate_hz', sample_rate_hz),
            ('sample_timeout_s', sample_timeout_s),
            ('status_poll_s', status_poll_s),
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
        if sample_timeout_s * sample_rate_hz < 5:
            raise ParameterError(
                'sample_timeout_s',
                f'must be at least 5 sample periods ({5 / sample_rate_hz:g} s at '
                f'sample_rate_hz {sample_rate_hz:g}), got {sample_timeout_s!r}',
            )
        if (
            isinstance(invalid_samples_limit, bool)
            or not isinstance(invalid_samples_limit, int)
            or invalid_samples_limit < 1
        ):
            raise ParameterError(
                'malformed_stream_samples',
                f'must be an integer >= 1 (monitoring lines), got {invalid_samples_limit!r}',
            )
        for name, value in (
            ('serial_dtr', dtr),
            ('serial_rts', rts),
            ('require_board_watchdog', require_watchdog),
        ):
            if not isinstance(value, bool):
                raise ParameterError(name, f'must be true or false, got {value!r}')
        self.cfg, self.port, self.baud_rate, self.fs = cfg, port, baud_rate, float(sample_rate_hz)
        self.reply_timeout_s, self.boot_timeout_s = reply_timeout_s, boot_timeout_s
        self.backoff_initial_s, self.backoff_max_s = backoff_initial_s, backoff_max_s
        self.rate_check_s, self.rate_tolerance = rate_check_s, rate_tolerance
        self.sample_timeout_s, self.status_poll_s = sample_timeout_s, status_poll_s
        self.dtr, self.rts = dtr, rts
        self.require_watchdog, self.keepalive_s = require_watchdog, keepalive_s
        self.invalid_samples_limit = invalid_samples_limit
        for name, value in (
            ('current_sense_test_a', current_test_a),
            ('current_test_v', current_test_v),
        ):
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value >= 0):
                raise ParameterError(name, f'must be a finite number >= 0, got {value!r}')
        self.current_test_a, self.current_test_v = float(current_test_a), float(current_test_v)
        self.current_test_kt = float(current_test_kt)  # n_p psi_f: the back-EMF per rad/s
        self.current_test_peak_a = None  # the largest |i_q| of the last test pulse
        self._speed_before_pulse = None  # rad/s: mean of the rate check's last lines
        self._invalid_run = 0  # monitoring lines in a row that were no valid sample
        self.invalid_stream_faults = 0
        self.drive_check = drive_check
        self.on_sample = on_sample or (lambda k, sample, arrival_ns, u_q: None)
        self.on_event = on_event or (lambda level, text: None)
        self.ready = ready or (lambda: True)  # enable only once this says the loop is wired
        self.max_lag_ms = max(
            10.0, 20e3 / self.fs
        )  # |arrival - stamp| beyond this is warned about
        self._serial_factory = serial_factory or open_serial
        self._ser = None
        self._lock = threading.RLock()  # state, writes, counters shared with send_target
        self._buf = b''
        self._pending_lines = deque()  # lines read past a reply that was waited for
        self.state = DISCONNECTED
        self.motor_enabled = False  # as far as the bridge asked (acknowledged ME1, no ME0 since)
        self.board_enabled = False  # as the board's E replies say, in stream order
        self.last_sent_u = 0.0  # the value the firmware holds (rounded as sent)
        self.fault_reason = None  # latched drive fault
        # the board's command watchdog
        self.board_watchdog_ms = None  # its timeout, read with WT at configure (None: none)
        self.watchdog_checked = False  # WT was asked at the last configuration
        self.keepalives_sent = 0
        self.keepalive_acks = 0
        self.watchdog_polls = 0  # WS written while running
        self.watchdog_trips = 0  # the board's watchdog disabled a motor this link had enabled
        self._enabled_since_reopen = False  # ME1 acknowledged since the last reopen()
        # configured again after a reset, a silent board or a lost port: the motor stays
        # disabled until the controller's next command (send_target enables it first)
        self._reconfigured = False
        self._last_write_t = 0.0
        self.write_gap_max_s = 0.0  # longest time without a line to the board while running
        self._last_read_t = None  # the last _read_running (a longer gap: this thread stood still)
        # counters
        self.bytes_sent = self.bytes_received = 0
        self.bytes_received_running = 0  # board -> host while the timeline runs (not configuring)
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
        self.open_failures = 0  # of them: the port could not be opened
        self.serial_errors = 0
        self.safe_stops = 0
        self.reconfigurations = 0  # the board reset or left machine mode while running
        self.sample_timeouts = 0
        self.status_timeouts = 0
        self.status_polls = 0
        self.drive_faults = 0
        self.measured_rate_hz = None
        self.lag = SignedLogHistogram()  # arrival - t_k [s], this connection (fixed memory)
        self._k = -1
        self._t0_ns = None
        self._echoes_pending = 0  # target lines written whose echo has not come back yet
        self._echo_wait_since = None
        self._echoed_u = 0.0  # the last target echoed, in stream order
        self._enable_expected = deque()  # E replies expected, in order: (value, is a poll)
        self._poll_sent_at = None
        self._next_poll = 0.0
        self._last_line_t = None
        self.echo_timeouts = 0  # the board stopped echoing targets (reset, or lost machine mode)
        self.lag_warnings = 0  # stamps drifted from arrival times (firmware loop rate not steady)
        self._backoff = backoff_initial_s
        self._next_attempt = 0.0
        self._last_fail_text = None
        self.last_failure = None  # why the last connection attempt failed (None after a success)
        self._wait_noted = False  # the wait in ``configured`` was logged
        self._disable_echo_pending = False  # in ``configured``: E replies before our ME0's echo
        self._closed = threading.Event()
        self._close_started = False
        self._close_acked = False
        self._reader = None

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
                if not self._write_locked(self.cfg.enable(True), targets=0, enable=1):
                    self.targets_dropped += 1
                    return False
                self.motor_enabled = True
                self._reconfigured = False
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
                self._write_stop_locked()
            self.motor_enabled = False
            self.last_sent_u = 0.0
        self.on_event('error', f'{reason}: zero target and motor disabled')

    def disarm(self) -> bool:
        """
        Zero target and ``ME0``; from ``running`` back to ``configured`` (no timeline, no samples).

        The motor is enabled again only once ``ready()`` says so.  Also in ``configured`` an
        ``ME0`` is written (an ``ME1`` may have just gone out).  True if something was written.
        """
        with self._lock:
            if self.state == RUNNING:
                ok = self._write_stop_locked()
                self._enter_configured_locked()
                # replies to what was sent while running (a status poll: ME1) may still come;
                # the enable state is judged again from the echo of this ME0 on, which is awaited
                # like a status poll's reply
                self._disable_echo_pending = True
                self._poll_sent_at = time.monotonic()
                return ok
            if self.state == CONFIGURED:
                return self._write_locked(self.cfg.enable(False), targets=0)
            self.motor_enabled = False
            return False

    def reopen(self) -> None:
        """
        Make a ``closed`` link ``disconnected`` again, for another :meth:`run`.

        The counters go on; a latched drive fault is cleared (the bridge was cleaned up).
        """
        with self._lock:
            if self._reader is not None and self._reader.is_alive():
                raise RuntimeError('the link is still running')
            if self.state != CLOSED:
                return
            self._ser, self.state = None, DISCONNECTED
            self.motor_enabled = self.board_enabled = False
            self.fault_reason = None
            self._enabled_since_reopen = self._reconfigured = False
            self._buf = b''
            self._pending_lines.clear()
            self._backoff, self._next_attempt = self.backoff_initial_s, 0.0
            self._last_fail_text = self.last_failure = None
            self._close_started = self._close_acked = False
            self._closed.clear()
            self._reader = None

    def _write_stop_locked(self) -> bool:
        """Write zero target + ME0 (one write; the echo of the zero is expected too)."""
        ok = self._write_locked(self.cfg.target(0.0) + self.cfg.enable(False), enable=0)
        self.motor_enabled = False
        return ok

    def _write_locked(self, data: bytes, targets: int = 1, enable=False) -> bool:
        """
        Write ``data`` holding ``targets`` target lines (each will be echoed).

        ``enable``: the data ends in an E command whose reply is expected: the value it sets,
        or None for a status query (which must then say what the bridge last asked for).
        """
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
        now = time.monotonic()
        if self.state == RUNNING:  # how close this host came to the board's watchdog
            self.write_gap_max_s = max(self.write_gap_max_s, now - self._last_write_t)
        self._last_write_t = now
        if self.state in (RUNNING, FAULT):
            if targets:
                if self._echoes_pending == 0:
                    self._echo_wait_since = time.monotonic()
                self._echoes_pending += targets
            if enable is None:
                self._enable_expected.append((int(self.motor_enabled), True))
            elif enable is not False:
                self._enable_expected.append((enable, False))
        return True

    def _fault_locked(self, text: str) -> None:
        """Handle a serial error: best-effort zero target + disable, then disconnected."""
        if self.state in (DISCONNECTED, CLOSED):
            return
        self.serial_errors += 1
        self._reconfigured = self._reconfigured or self.state in (RUNNING, FAULT)
        ser = self._detach_locked(DISCONNECTED)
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

    def _detach_locked(self, state: str):
        """Drop the port (returned for the caller to close) and enter ``state``."""
        ser, self._ser = self._ser, None
        self.state = state
        self.motor_enabled = self.board_enabled = False
        return ser

    def _reconfigure_locked(self, text: str) -> None:
        """Write zero + ME0, then configure the board again on the open port (it reset)."""
        if self.state not in (RUNNING, FAULT):
            return
        self.reconfigurations += 1
        self._reconfigured = True
        self._write_locked(self.cfg.target(0.0) + self.cfg.enable(False), targets=0)
        if self.state not in (RUNNING, FAULT):
            return  # the write failed: disconnected
        self.state = CONFIGURING
        self.motor_enabled = self.board_enabled = False
        self.on_event(
            'error',
            f'{text}: zero target and ME0 sent; the board is configured again (no command is '
            f'sent until then)',
        )

    def _drive_fault_locked(self, text: str) -> None:
        """Latch a drive fault: zero target + ME0, no enable until the bridge is restarted."""
        if self.state != RUNNING:
            return
        self.drive_faults += 1
        self.fault_reason = text
        self._write_stop_locked()
        self.state = FAULT
        self.on_event(
            'error',
            f'drive fault: {text}. Zero target and ME0 sent; the fault is latched (monitoring '
            f'goes on, commands are dropped): check the drive, then restart the bridge',
        )

    # ---- the reader thread --------------------------------------------------------------
    def run(self, stop: threading.Event) -> None:
        """Connect, stream and reconnect until ``stop`` is set; then the safe stop, once."""
        self._reader = threading.current_thread()
        try:
            while not stop.is_set() and self.state != CLOSED:
                if self._ser is None:
                    delay = self._next_attempt - time.monotonic()
                    if delay > 0:
                        stop.wait(min(delay, 0.05))
                        continue
                    self._open()
                elif self.state == CONFIGURING:
                    delay = self._next_attempt - time.monotonic()
                    if delay > 0:
                        stop.wait(min(delay, 0.05))
                        continue
                    self._connect(stop)
                elif self.state == CONFIGURED:
                    self._hold_configured(stop)
                else:
                    self._read_running()
        finally:
            self._close_safely()

    def _open(self) -> None:
        try:
            ser = self._serial_factory(
                self.port,
                self.baud_rate,
                timeout=0.02,
                write_timeout=0.5,
                exclusive=True,
                dtr=self.dtr,
                rts=self.rts,
            )
        except Exception as err:
            self.open_failures += 1
            self._connect_failed(f'cannot open {self.port}: {err}')
            return
        with self._lock:
            if self.state == CLOSED:
                _close_quietly(ser)
                return
            self._ser, self.state, self._buf = ser, CONFIGURING, b''
            self._next_attempt = 0.0

    def _connect(self, stop: threading.Event) -> None:
        """Configure the board on the open port; a failure backs off with the port kept."""
        try:
            self._configure(stop)
        except LinkError as err:
            self._connect_failed(str(err))
            return
        except Exception as err:  # pyserial's SerialException (an OSError) mid-configuration
            with self._lock:
                self._fault_locked(f'during configuration: {err}')
            return
        self._backoff = self.backoff_initial_s
        self._last_fail_text = self.last_failure = None

    def _connect_failed(self, text: str) -> None:
        self.last_failure = text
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
        self._buf = b''
        self._pending_lines.clear()
        self._write_config(cfg.flush_preamble())
        first_line, first_reply = seq[0]
        boot_text = []
        deadline = time.monotonic() + self.boot_timeout_s
        while True:  # the board may be booting (many reset on open): repeat @3 until it answers
            self._write_config(first_line)
            if (
                self._await_reply(
                    first_reply, min(0.25, self.reply_timeout_s), stop, first_line, boot_text
                )
                is not None
            ):
                break
            if time.monotonic() > deadline or stop.is_set():
                raise LinkError(
                    f'no answer to {first_line!r} from {self.port} within boot_timeout_s = '
                    f'{self.boot_timeout_s} s: is a SimpleFOC Commander listening at '
                    f'{self.baud_rate} baud with eol {cfg.eol!r}?'
                )
        if boot_text:
            self.on_event('info', 'board text before @3 was answered: ' + ' | '.join(boot_text))
        if any(NO_CURRENT_SENSE in t for t in boot_text):
            raise LinkError(_no_current_sense('the board said so at boot'))
        for line, reply in seq[1:]:
            self._write_config(line)
            text = self._await_reply(reply, self.reply_timeout_s, stop, line, strict=True)
            if text is None:
                raise LinkError(
                    f'no reply matching {reply!r} to {line!r} within reply_timeout_s = '
                    f'{self.reply_timeout_s} s (motor letter {cfg.motor_letter!r}?)'
                )
            problem = cfg.check_reply(line, text)
            if problem:
                raise LinkError(problem)
        self._check_watchdog(stop, boot_text)
        self.measured_rate_hz = rate = self._measure_rate(stop)
        if abs(rate / self.fs - 1.0) > self.rate_tolerance:
            raise LinkError(
                f'monitoring arrives at {rate:.1f} lines/s but sample_rate_hz is {self.fs:g} Hz '
                f'(off by {rate / self.fs - 1.0:+.1%}, tolerance {self.rate_tolerance:.0%}): '
                f"the firmware's loop must be paced (README sketch) at sample_rate_hz x "
                f'monitor_downsample, and Arduino-FOC must be >= 2.3.3 (older releases print '
                f'every monitor_downsample + 1 calls); motor not enabled'
            )
        # The current-sense pulse comes after every other check: it turns the motor a little, and
        # a configure that failed after it left a coasting motor that refused the next attempt's
        # pulse for seconds (J/B).  It belongs to the configure: within one activation (a replug,
        # a reset) the current sense was shown on this configure, the motor is not enabled again
        # before the controller's next command, and a coasting motor would refuse the pulse
        verified = self._reconfigured and self.current_test_peak_a is not None
        if self.current_test_a > 0 and self.fault_reason is None and not verified:
            self._current_pulse(stop)
        if self.fault_reason is not None:  # latched: configured, never enabled again
            self._start_timeline(FAULT)
            return
        with self._lock:
            self._enter_configured_locked()

    def _check_watchdog(self, stop, boot_text) -> None:
        """
        Read the board's watchdog timeout (``WT``) and state (``WS``); refuse what must be.

        ``WS1`` after this link had enabled the motor, on a board that did not reset (no boot
        message, no power-up reply in ``boot_text``), is the board stopping by itself: latched.
        """
        cfg = self.cfg
        self.watchdog_checked = True
        self._write_config(cfg.watchdog_timeout_query())
        text = self._await_reply(rf'{WATCHDOG_ID}T\d+', self.reply_timeout_s, stop, 'WT')
        if text is None:
            self.board_watchdog_ms = None
            if self.require_watchdog:
                raise LinkError(
                    f"the board has no command watchdog: no reply to 'WT' within "
                    f'reply_timeout_s = {self.reply_timeout_s} s (the shipped sketch registers '
                    f"commander.add('W', onWatchdog)); without one the motor keeps its last "
                    f'target whenever this host stops (frozen, killed, cable pulled): flash the '
                    f'shipped sketch, or set require_board_watchdog: false to run without; motor '
                    f'not enabled'
                )
            self.on_event(
                'warning',
                "the board has no command watchdog (no reply to 'WT'): it keeps its last target "
                'whenever this host stops; running without one (require_board_watchdog: false)',
            )
            return
        ms = int(text[2:])
        if self.keepalive_s * KEEPALIVES_PER_TIMEOUT > ms / 1000.0:
            raise LinkError(
                f'watchdog_keepalive_s = {self.keepalive_s} s is too long for the board\'s '
                f'watchdog timeout of {ms} ms (WT): it must be at most '
                f'1/{KEEPALIVES_PER_TIMEOUT} of it ({ms / 1000.0 / KEEPALIVES_PER_TIMEOUT:g} s), '
                f'so that three keep-alives in a row may be late; motor not enabled'
            )
        self.board_watchdog_ms = ms
        self._write_config(cfg.watchdog_state_query())
        state = self._await_reply(rf'{WATCHDOG_ID}S[01]', self.reply_timeout_s, stop, 'WS')
        if state is None:
            raise LinkError(f"no reply to 'WS' within reply_timeout_s = {self.reply_timeout_s} s")
        if state[-1] != '1':
            return
        kinds = {classify_text(t, cfg.motor_letter) for t in boot_text}
        reset = bool(kinds & {BANNER, USER_FRIENDLY})  # a power-up state: its boot tripped it
        if self._enabled_since_reopen and not reset and self.fault_reason is None:
            self.watchdog_trips += 1
            self.drive_faults += 1
            self.fault_reason = (
                f"the board's watchdog disabled the motor while this host was away (WS1 at the "
                f'reconfiguration; no line from the host for more than {ms} ms)'
            )
            self.on_event(
                'error',
                f'board stopped by itself: {self.fault_reason}. The fault is latched (monitoring '
                f'goes on, commands are dropped): deactivate, cleanup and configure to enable '
                f'again',
            )
        else:
            self.on_event(
                'info',
                "the board's watchdog had disabled the motor before this configuration (WS1)",
            )

    def _current_pulse(self, stop) -> None:
        """
        Check the current sense on a response the board must show: a small test pulse.

        ``current_test_v`` (R_s x ``current_test_a``) is applied for ``CURRENT_TEST_LINES``
        monitoring lines; the motor at rest draws up to ``current_test_a`` through R_s (its
        back-EMF only lowers it), so a linked current sense must report at least half of it,
        noiseless or not.  Without one current_q stays exactly 0: refused.
        """
        cfg = self.cfg
        # at rest before the pulse, on the mean speed of the rate check's last lines (motor
        # disabled): a pulse into a turning motor, repeated at each retry, kept a light shaft
        # turning for good
        omega = self._speed_before_pulse or 0.0
        if self.current_test_kt * abs(omega) > 0.25 * self.current_test_v:
            raise LinkError(
                f'the motor turns ({omega:.1f} rad/s, back-EMF '
                f'{self.current_test_kt * abs(omega):.2f} V): the current-sense test pulse needs '
                f'it at rest; motor not enabled'
            )
        self._write_config(cfg.target(self.current_test_v) + cfg.enable(True))
        peak, lines, omega0 = 0.0, 0, None
        try:
            if (
                self._await_reply(
                    rf'{re.escape(cfg.motor_letter)}E1', self.reply_timeout_s, stop, 'ME1'
                )
                is None
            ):
                raise LinkError('no acknowledgement of the current-sense test pulse (ME1)')
            deadline = time.monotonic() + self.reply_timeout_s
            while lines < CURRENT_TEST_LINES and time.monotonic() < deadline and not stop.is_set():
                for raw in self._lines():
                    if not _looks_numeric(raw):
                        continue
                    try:
                        sample = cfg.parse_monitor(raw.decode('ascii', 'replace').strip())
                    except DroppedLine:
                        continue
                    lines += 1
                    peak = max(peak, abs(sample.current_q_a))
                    if omega0 is None:
                        omega0 = sample.velocity_rad_s
        finally:
            self._write_config(cfg.target(0.0) + cfg.enable(False))
        if (
            self._await_reply(
                rf'{re.escape(cfg.motor_letter)}E0', self.reply_timeout_s, stop, 'ME0'
            )
            is None
        ):
            raise LinkError('no acknowledgement of ME0 after the current-sense test pulse')
        self.current_test_peak_a = peak
        if lines < CURRENT_TEST_LINES:
            raise LinkError(
                f'{lines} monitoring lines during the current-sense test pulse within '
                f'reply_timeout_s = {self.reply_timeout_s} s'
            )
        emf = self.current_test_kt * abs(omega0 or 0.0)
        if peak == 0.0:
            raise LinkError(
                _no_current_sense(
                    f'a {self.current_test_v:.3f} V test pulse (up to {self.current_test_a:g} A '
                    f'at rest) read exactly 0 A over {lines} lines'
                )
            )
        # a low reading is explained by a turning motor's back-EMF (its first line, noisy: only
        # to name the cause; a pulse that drew its current showed the current sense anyway)
        if peak < 0.5 * self.current_test_a and emf > 0.25 * self.current_test_v:
            raise LinkError(
                f'the motor turns ({omega0:.1f} rad/s, back-EMF {emf:.2f} V): the current-sense '
                f'test pulse needs it at rest; motor not enabled'
            )
        if peak < 0.5 * self.current_test_a:
            raise LinkError(
                f'a {self.current_test_v:.3f} V test pulse drew at most {peak:.3f} A of the '
                f'{self.current_test_a:g} A the motor data give at rest: the current sense reads '
                f'low, or the drive applies a fraction of the volts (driver.voltage_power_supply '
                f'above the bus voltage: the duty is computed on it); motor not enabled'
            )

    def _enter_configured_locked(self) -> None:
        now = time.monotonic()
        self.state = CONFIGURED
        self.motor_enabled = self.board_enabled = False
        self._enable_expected.clear()
        self._echoes_pending = 0
        self._echo_wait_since = None
        self._poll_sent_at = None
        self._next_poll = now + self.status_poll_s
        self._last_line_t = now
        self._disable_echo_pending = False

    def _hold_configured(self, stop: threading.Event) -> None:
        """In ``configured``: enable once ``ready()``, else watch the board one read long."""
        try:
            if self.ready():
                self._enable(stop)
            else:
                self._watch_configured()
        except LinkError as err:
            with self._lock:
                if self.state == CONFIGURED:
                    self.state = CONFIGURING
            self._connect_failed(str(err))
        except Exception as err:  # SerialException (an OSError): the port went away
            with self._lock:
                self._fault_locked(f'while configured: {err}')

    def _enable(self, stop: threading.Event) -> None:
        """Send ``ME1``; on its acknowledgement the timeline starts, if still ``ready()``."""
        cfg = self.cfg
        with self._lock:
            if self.state != CONFIGURED or not self.ready():
                return
            if self._reconfigured:  # the controller's loop must resume first: no ME1 now
                self._start_timeline(RUNNING)
                self.motor_enabled = self.board_enabled = False
                self.connections += 1
                self._wait_noted = False
                self.on_event(
                    'warning',
                    f'configured again on {self.port} (connection {self.connections}): the motor '
                    f'stays disabled until the controller sends its next command, which enables '
                    f'it '
                    f'first (its estimates may be stale after the gap)',
                )
                return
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
            if self.state != CONFIGURED or not self.ready():  # disarmed meanwhile
                self._write_config(cfg.target(0.0) + cfg.enable(False))
                return
            self._start_timeline(RUNNING)
            self.connections += 1
            self._enabled_since_reopen = True
            self._wait_noted = False
        self.on_event(
            'info',
            f'connected to {self.port} at {self.baud_rate} baud; monitoring at '
            f'{self.measured_rate_hz:.1f} lines/s (sample_rate_hz {self.fs:g}); motor '
            f'enabled (connection {self.connections}); board watchdog '
            + (
                f'{self.board_watchdog_ms} ms, keep-alive every {self.keepalive_s:g} s'
                if self.board_watchdog_ms is not None
                else 'NONE: the motor keeps its last target if this host stops'
            ),
        )

    def _watch_configured(self) -> None:
        """
        Drain the monitoring, poll ``ME`` (must be ``ME0``), notice a reset.

        Motor disabled; one read (at most the port's 20 ms timeout).
        """
        cfg = self.cfg
        if not self._wait_noted:
            self._wait_noted = True
            self.on_event(
                'info', 'board configured, motor disabled: waiting for the observer and controller'
            )
        lines = self._lines()
        drained = not self._pending_lines and self._ser.in_waiting == 0
        now = time.monotonic()
        if lines:
            self._last_line_t = now
        for raw in lines:
            if _looks_numeric(raw):
                continue
            text = raw.decode('ascii', 'replace').strip()
            enabled = cfg.enable_reply(text)
            if enabled is not None and self._disable_echo_pending:
                if enabled == 0:  # our ME0's echo (replies sent before it are older)
                    self._disable_echo_pending = False
                    self._poll_sent_at = None
                continue
            if enabled is not None:
                self._poll_sent_at = None
                if enabled:
                    self._back_to_configuring(
                        'the board enabled the motor by itself while the bridge holds it disabled'
                    )
                    return
                continue
            if classify_text(text, cfg.motor_letter) in (BANNER, USER_FRIENDLY):
                self._back_to_configuring(f'the board printed {text[:60]!r}: it reset')
                return
        sent = self._poll_sent_at
        if drained and sent is not None and now - sent > self.reply_timeout_s:
            self.status_timeouts += 1
            self._back_to_configuring(
                f'status poll {cfg.status_query()!r} not answered within reply_timeout_s = '
                f'{self.reply_timeout_s} s'
            )
        elif now - self._last_line_t > self.sample_timeout_s:
            self.sample_timeouts += 1
            self._back_to_configuring(
                f'no monitoring line for {now - self._last_line_t:.3f} s (sample_timeout_s = '
                f'{self.sample_timeout_s} s)'
            )
        elif sent is None and now >= self._next_poll and not self._disable_echo_pending:
            self._next_poll = now + self.status_poll_s
            self._write_config(cfg.status_query())
            self._poll_sent_at = now
            self.status_polls += 1

    def _back_to_configuring(self, text: str) -> None:
        """From ``configured``: ``ME0`` and configure the board again."""
        with self._lock:
            self.reconfigurations += 1
            self._write_config(self.cfg.target(0.0) + self.cfg.enable(False))
            self.state = CONFIGURING
        self.on_event('error', f'{text}: zero target and ME0 sent; the board is configured again')

    def _start_timeline(self, state: str) -> None:
        with self._lock:
            self.state = state
            self.motor_enabled = self.board_enabled = state == RUNNING
            self.last_sent_u = self._echoed_u = 0.0
            self._k = -1
            self._t0_ns = None
            self.lag.reset()
            self._echoes_pending = 0
            self._echo_wait_since = None
            self._enable_expected.clear()
            self._poll_sent_at = None
            self._next_poll = time.monotonic() + self.status_poll_s
            self._last_line_t = time.monotonic()
            self._last_read_t = None
            self._invalid_run = 0
            if self.drive_check is not None:
                self.drive_check.reset()

    def _write_config(self, data: bytes) -> None:
        with self._lock:
            if self._ser is None or self.state == CLOSED:
                raise LinkError('the link is closing')
            self._ser.write(data)
            self.bytes_sent += len(data)
            self.commands_sent += data.count(self.cfg.eol.encode())
            self._last_write_t = time.monotonic()

    def _lines(self) -> list:
        """
        Return the complete lines read so far (bytes, without the end of line).

        Raises on a serial error.
        """
        if self._pending_lines:
            out = list(self._pending_lines)
            self._pending_lines.clear()
            return out
        ser = self._ser
        chunk = ser.read(max(1, ser.in_waiting))
        if chunk:
            self.bytes_received += len(chunk)
            if self.state in (RUNNING, FAULT):
                self.bytes_received_running += len(chunk)
            self._buf += chunk
        if b'\n' not in self._buf:
            if len(self._buf) > MAX_LINE_BYTES:
                self.dropped[MALFORMED] += 1
                self._buf = b''
            return []
        *lines, self._buf = self._buf.split(b'\n')
        return [ln[:-1] if ln.endswith(b'\r') else ln for ln in lines]

    def _await_reply(
        self, pattern: str, timeout_s: float, stop, what, text_seen=None, strict: bool = False
    ):
        """
        Wait for a reply line matching ``pattern`` in full; other lines are skipped.

        With ``strict`` an ``err`` reply fails at once.  Text lines skipped go to ``text_seen``
        (bounded); the lines after the reply stay for the next read.
        """
        deadline = time.monotonic() + timeout_s
        rx = re.compile(pattern)
        while time.monotonic() < deadline and not stop.is_set():
            lines = self._lines()
            for i, raw in enumerate(lines):
                text = raw.decode('ascii', 'replace').strip()
                if rx.fullmatch(text):
                    after = i + 1
                    self._pending_lines.extend(lines[after:])
                    return text
                if strict and text.endswith('err'):  # "err", or "MQFerr" in machine-readable mode
                    raise LinkError(
                        f"the board answered 'err' to {what!r}: firmware without this command?"
                    )
                if (
                    text_seen is not None
                    and text
                    and not _looks_numeric(raw)
                    and len(text_seen) < BOOT_TEXT_KEPT
                ):
                    text_seen.append(text)
        return None

    def _measure_rate(self, stop) -> float:
        """
        Return the monitoring line rate [lines/s] over rate_check_s, judged on the sample timeline.

        Line k of the board is printed at t0 + k/f; it arrives later by a delay that is never
        negative (serial line, USB frames, this thread's scheduling).  In each of the first and
        the last third of the lines, the line with the least ``arrival - k / sample_rate_hz``
        is the one that waited least; the rate is measured between those two, so a late batch
        (the host busy) does not bend it.  Also refuses a current column that is exactly 0 in
        every line: no current sense.
        """
        arrivals = []  # (k, arrival)
        self._speed_before_pulse = None
        speeds = deque(maxlen=REST_SPEED_LINES)
        zero_current = 0
        parsed = 0
        first_bad = None
        t_first = None
        deadline = time.monotonic() + self.rate_check_s + 0.5
        while time.monotonic() < deadline and not stop.is_set():
            lines = self._lines()
            now = time.monotonic()
            for raw in lines:
                if not _looks_numeric(raw):
                    continue
                if t_first is None:  # skip the first line, it may be partial
                    t_first = now
                    continue
                arrivals.append((len(arrivals), now))
                try:
                    sample = self.cfg.parse_monitor(raw.decode('ascii', 'replace').strip())
                except DroppedLine as err:
                    if first_bad is None:
                        first_bad = f'{raw[:60]!r}: {err} ({err.cause})'
                    continue
                parsed += 1
                zero_current += sample.current_q_a == 0.0
                speeds.append(sample.velocity_rad_s)
            if t_first is not None and now - t_first >= self.rate_check_s:
                break
        if speeds:
            self._speed_before_pulse = math.fsum(speeds) / len(speeds)
        if len(arrivals) < 6:
            raise LinkError(
                f'{len(arrivals)} monitoring lines within {self.rate_check_s + 0.5:.1f} s after '
                f'{self.cfg.monitor_flags!r}: is motor.monitor() called in loop()?'
            )
        if parsed < 10 or len(arrivals) - parsed > len(arrivals) // 10:
            raise LinkError(
                f'only {parsed} of {len(arrivals)} monitoring lines were valid samples (first '
                f'bad one {first_bad}): the motor is never enabled without a stream of valid '
                f'samples (a velocity printed as nan: the firmware low-pass filter holds a NaN '
                f'for good once Tf = 0 met two calls in one microsecond; lowpass_filter.cpp)'
            )
        if zero_current == parsed and self.current_test_a == 0:  # no pulse: the stream only
            raise LinkError(_no_current_sense(f'current_q was exactly 0 in all {parsed} lines'))
        third = len(arrivals) // 3
        period = 1.0 / self.fs

        def earliest(part):
            return min(part, key=lambda ka: ka[1] - ka[0] * period)

        k1, a1 = earliest(arrivals[:third])
        k2, a2 = earliest(arrivals[-third:])
        return (k2 - k1) / max(a2 - a1, 1e-9)

    def _read_running(self) -> None:
        try:
            lines = self._lines()
            # caught up with all the board sent: only then can a reply be overdue
            drained = not self._pending_lines and self._ser.in_waiting == 0
        except Exception as err:
            with self._lock:
                self._fault_locked(f'read failed: {err}')
            return
        if lines:
            arrival_ns = time.monotonic_ns()
            for raw in lines:
                if self.state not in (RUNNING, FAULT):
                    return  # reconfiguring: the rest is from a board being configured again
                self._line_running(raw, arrival_ns)
        if self.state in (RUNNING, FAULT):
            self._supervise(time.monotonic(), bool(lines), drained)

    def _supervise(self, now: float, got_lines: bool, drained: bool) -> bool:
        """
        Echo and poll timeouts, the sample watchdog, the status poll; True if it acted.

        A reply counts as missing only once this thread has read everything the board sent
        (``drained``): a host that falls behind the stream (replies queued behind monitoring
        lines in the OS buffer) is not a board that did not answer.
        """
        with self._lock:
            since = self._echo_wait_since
            if drained and since is not None and now - since > self.reply_timeout_s:
                self.echo_timeouts += 1
                self._echoes_pending = 0
                self._echo_wait_since = None
                self._reconfigure_locked(
                    f'target(s) not echoed within reply_timeout_s = {self.reply_timeout_s} s: '
                    f'the board reset or left machine-readable mode'
                )
                return True
            sent = self._poll_sent_at
            if drained and sent is not None and now - sent > self.reply_timeout_s:
                self.status_timeouts += 1
                self._reconfigure_locked(
                    f'status poll {self.cfg.status_query()!r} not answered within '
                    f'reply_timeout_s = {self.reply_timeout_s} s: the board reset or left '
                    f'machine-readable mode'
                )
                return True
            if not got_lines and now - self._last_line_t > self.sample_timeout_s:
                self.sample_timeouts += 1
                self._reconfigure_locked(
                    f'no monitoring line for {now - self._last_line_t:.3f} s '
                    f'(sample_timeout_s = {self.sample_timeout_s} s): the board reset '
                    f'(monitoring off after a reset) or stopped'
                )
                return True
            if sent is None and now >= self._next_poll:
                self._next_poll = now + self.status_poll_s
                if self._write_locked(self.cfg.status_query(), targets=0, enable=None):
                    self._poll_sent_at = now
                    self.status_polls += 1
            if self.board_watchdog_ms is not None:
                self._feed_watchdog_locked(now)
        return False

    def _feed_watchdog_locked(self, now: float) -> None:
        """
        Write the keep-alive when nothing was written for ``keepalive_s`` (running).

        After this thread stood still longer than the board's timeout, ask ``WS`` first.
        """
        last, self._last_read_t = self._last_read_t, now
        if last is not None and now - last > self.board_watchdog_ms / 1000.0:
            if self._write_locked(self.cfg.watchdog_state_query(), targets=0):
                self.watchdog_polls += 1
        if self.state == RUNNING and now - self._last_write_t >= self.keepalive_s:
            if self._write_locked(self.cfg.watchdog_keepalive(), targets=0):
                self.keepalives_sent += 1

    def _line_running(self, raw: bytes, arrival_ns: int) -> None:
        cfg = self.cfg
        try:
            text = raw.decode('ascii')
        except UnicodeDecodeError:
            self.dropped[MALFORMED] += 1
            self._k += 1  # a damaged line was still a sample of the board
            self._invalid_sample(repr(raw[:40]), 'not ASCII')
            return
        text = text.strip(' ')
        if not text:
            return
        if _looks_numeric(raw):
            self._sample(text, arrival_ns)
            return
        if cfg.is_target_reply(text):
            self.target_acks += 1
            with self._lock:
                self._echoed_u = float(text[1:])
                self._echoes_pending = max(0, self._echoes_pending - 1)
                self._echo_wait_since = time.monotonic() if self._echoes_pending else None
            return
        enabled = cfg.enable_reply(text)
        if enabled is not None:
            self._enable_reply(enabled)
            return
        if text == WATCHDOG_ID:
            self.keepalive_acks += 1
            return
        if text == WATCHDOG_EXPIRED or text == WATCHDOG_ID + 'S1':
            self._board_stopped_itself(text)
            return
        kind = classify_text(text, cfg.motor_letter)
        if kind in (BANNER, USER_FRIENDLY):
            with self._lock:
                self._reconfigure_locked(
                    f'the board printed {text[:60]!r} ('
                    + ('a boot message' if kind == BANNER else 'a power-up, user-friendly reply')
                    + '): it reset'
                )
        elif kind == ERROR_REPLY:
            self.device_errors += 1
            self.on_event('warning', "the board answered 'err' to a command")
        else:
            self.other_lines += 1

    def _board_stopped_itself(self, text: str) -> None:
        """Latch the board's watchdog stop (``WD:expired``, or ``WS1``): u_q 0 from this line."""
        with self._lock:
            self.board_enabled = False  # u_q 0 from this line on, in stream order
            reason = (
                f"the board's watchdog disabled the motor ({text}): no line from the host for "
                f'more than {self.board_watchdog_ms} ms'
            )
            if self.state == RUNNING:
                self.watchdog_trips += 1
                self._drive_fault_locked(reason)
            elif self.state == FAULT and 'watchdog' not in str(self.fault_reason):
                self.watchdog_trips += 1
                self.fault_reason = f'{self.fault_reason}; {reason}'
                self.on_event('error', f'board stopped by itself: {reason} (fault latched)')

    def _enable_reply(self, enabled: int) -> None:
        with self._lock:
            if self._enable_expected:
                expected, poll = self._enable_expected.popleft()
            else:  # not asked for (a reply to a line of the configuration, say)
                expected, poll = enabled, False
            if poll:
                self._poll_sent_at = None
            self.board_enabled = bool(enabled)
            if enabled != expected and self.state == RUNNING:
                self._drive_fault_locked(
                    'the board ' + ('disabled' if expected else 'enabled') + ' the motor by itself'
                )
                if not enabled and self.board_watchdog_ms is not None:  # was it the watchdog?
                    if self._write_locked(self.cfg.watchdog_state_query(), targets=0):
                        self.watchdog_polls += 1
            elif enabled and self.state == FAULT:
                self._write_locked(self.cfg.enable(False), targets=0, enable=0)

    def _sample(self, text: str, arrival_ns: int) -> None:
        self._k += 1
        k = self._k
        self._last_line_t = time.monotonic()
        if self._t0_ns is None:
            self._t0_ns = arrival_ns
        try:
            sample = self.cfg.parse_monitor(text)
        except DroppedLine as err:
            self.dropped[err.cause] += 1
            self.on_event('warning', f'dropped monitoring line {text[:60]!r}: {err} ({err.cause})')
            self._invalid_sample(repr(text[:60]), f'{err} ({err.cause})')
            return
        self._invalid_run = 0
        lag_ms = (arrival_ns - self._t0_ns) / 1e6 - 1e3 * k / self.fs
        self.lag.add(lag_ms / 1e3)
        if abs(lag_ms) > self.max_lag_ms:
            self.lag_warnings += 1
            self.on_event(
                'warning',
                f"sample {k} arrived {lag_ms:+.1f} ms from its stamp: the board's "
                f'line rate is not sample_rate_hz = {self.fs:g} Hz (a loop without a '
                f'fixed rate?) or the host falls behind',
            )
        board_u = sample.voltage_q_v if sample.voltage_q_v is not None else self._echoed_u
        u_q = board_u if self.board_enabled else 0.0
        check = self.drive_check
        if check is not None:
            if self.state == RUNNING and self.board_enabled and self.motor_enabled:
                reason = check.update(board_u, sample.current_q_a, sample.velocity_rad_s)
                if reason:
                    with self._lock:
                        self._drive_fault_locked(reason)
            else:
                check.reset()
        self.samples += 1
        self.on_sample(k, sample, arrival_ns, u_q)

    def _invalid_sample(self, text: str, why: str) -> None:
        """Count a line that is no valid sample; too many in a row while running is a fault."""
        self._invalid_run += 1
        if self._invalid_run >= self.invalid_samples_limit and self.state == RUNNING:
            with self._lock:
                self.invalid_stream_faults += 1
                self._drive_fault_locked(
                    f'{self._invalid_run} monitoring lines in a row were no valid sample (the '
                    f'last {text}: {why}; malformed_stream_samples = '
                    f'{self.invalid_samples_limit}): nothing controls the motor on such a '
                    f'stream (a NaN velocity filter: lowpass_filter.cpp, Tf = 0)'
                )

    # ---- end ------------------------------------------------------------------------------
    def shutdown(self, timeout_s: float | None = None) -> bool:
        """
        Zero target and disable the motor, then close; exactly once, whoever calls it.

        Called while the reader thread runs, it waits for the reader's own safe stop (the end of
        :meth:`run`).  True if the board acknowledged ``ME0``.
        """
        reader = self._reader
        if reader is not None and reader.is_alive() and reader is not threading.current_thread():
            budget = 3.0 * self.reply_timeout_s + 1.0 if timeout_s is None else timeout_s
            if self._closed.wait(budget):
                return self._close_acked
        return self._close_safely()

    def _close_safely(self) -> bool:
        """Write zero target + ME0, await its acknowledgement, close.  Runs once."""
        with self._lock:
            if self._close_started:
                first = False
            else:
                self._close_started = first = True
                ser = self._ser
                wrote = False
                if ser is not None:
                    data = self.cfg.target(0.0) + self.cfg.enable(False)
                    try:
                        # what is unread is monitoring we no longer use: without it the reply is
                        # the next thing to read, not behind seconds of backlog on a busy host
                        ser.reset_input_buffer()
                        self._buf = b''
                        self._pending_lines.clear()
                        ser.write(data)
                        self.bytes_sent += len(data)
                        self.commands_sent += 2
                        wrote = True
                    except Exception:
                        wrote = False
                self.state = CLOSED
                self.motor_enabled = False
        if not first:
            self._closed.wait(3.0 * self.reply_timeout_s + 1.0)
            return self._close_acked
        acked = False
        try:
            if wrote:
                acked = (
                    self._await_reply(
                        rf'{re.escape(self.cfg.motor_letter)}E0|Status: 0',
                        self.reply_timeout_s,
                        threading.Event(),
                        'disable',
                    )
                    is not None
                )
        except Exception:
            acked = False
        finally:
            with self._lock:
                ser = self._detach_locked(CLOSED)
            _close_quietly(ser)
            self._close_acked = acked
            self._closed.set()
        return acked

    def counters(self) -> dict:
        out = {
            'state': self.state,
            'connections': self.connections,
            'connect_failures': self.connect_failures,
            'serial_errors': self.serial_errors,
            'reconfigurations': self.reconfigurations,
            'samples': self.samples,
            'targets_sent': self.targets_sent,
            'target_acks': self.target_acks,
            'targets_dropped': self.targets_dropped,
            'commands_sent': self.commands_sent,
            'bytes_sent': self.bytes_sent,
            'bytes_received': self.bytes_received,
            'bytes_received_running': self.bytes_received_running,
            'dropped_partial': self.dropped[PARTIAL],
            'dropped_malformed': self.dropped[MALFORMED],
            'dropped_out_of_range': self.dropped[OUT_OF_RANGE],
            'other_lines': self.other_lines,
            'device_errors': self.device_errors,
            'safe_stops': self.safe_stops,
            'echo_timeouts': self.echo_timeouts,
            'sample_timeouts': self.sample_timeouts,
            'status_polls': self.status_polls,
            'status_timeouts': self.status_timeouts,
            'drive_faults': self.drive_faults,
            'lag_warnings': self.lag_warnings,
            'board_watchdog_ms': self.board_watchdog_ms,
            'keepalives_sent': self.keepalives_sent,
            'keepalive_acks': self.keepalive_acks,
            'watchdog_polls': self.watchdog_polls,
            'watchdog_trips': self.watchdog_trips,
            'invalid_stream_faults': self.invalid_stream_faults,
            'write_gap_max_ms': round(1e3 * self.write_gap_max_s, 1),
        }
        if self.drive_check is not None:
            out['drive_residual_v_max'] = round(self.drive_check.max_residual_v, 3)
        lag = self.lag
        if lag.count:  # the median within 1.2 %, the extremes exact
            out['arrival_lag_ms_median'] = round(1e3 * lag.quantile(0.5), 3)
            out['arrival_lag_ms_max'] = round(1e3 * lag.max, 3)
            out['arrival_lag_ms_min'] = round(1e3 * lag.min, 3)
        return out


def _no_current_sense(evidence: str) -> str:
    return (
        f'no current sense on the board ({evidence}): in voltage mode FOCMotor::monitor prints '
        f"motor.current, which only a linked current sense updates, so i_q (the paper's x2) "
        f'would be 0 and the observer would run on zeros; link one '
        f'(motor.linkCurrentSense) -- motor not enabled'
    )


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
