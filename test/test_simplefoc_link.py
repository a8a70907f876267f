# SPDX-FileCopyrightText: 2026 nt_event_control maintainers
# SPDX-License-Identifier: Apache-2.0

"""
The bridge's serial side without ROS.

Commander encoding, monitoring-line parsing, and the connection state machine of CommanderLink
against a scripted fake port (no pty, no timing).
"""

import math
import re
import threading
import time

from bridge_helpers import wait_for
from nt_event_control.core.errors import ParameterError
from nt_event_control.simplefoc.link import CommanderLink
from nt_event_control.simplefoc.link import DISCONNECTED
from nt_event_control.simplefoc.link import RUNNING
from nt_event_control.simplefoc.protocol import bits_per_second
from nt_event_control.simplefoc.protocol import CommanderConfig
from nt_event_control.simplefoc.protocol import DroppedLine
from nt_event_control.simplefoc.protocol import MALFORMED
from nt_event_control.simplefoc.protocol import OUT_OF_RANGE
from nt_event_control.simplefoc.protocol import PARTIAL
import pytest


# ---- protocol ---------------------------------------------------------------------------------
def test_target_lines_are_the_commander_syntax():
    cfg = CommanderConfig()
    assert cfg.target(2.5) == b'M2.500\n'
    assert cfg.target(-11.6404) == b'M-11.640\n'
    assert cfg.target(-0.0002) == b'M0.000\n'  # no negative zero on the wire
    assert CommanderConfig(motor_letter='A', eol='\r', target_decimals=1).target(1.26) == b'A1.3\r'
    assert cfg.enable(True) == b'ME1\n' and cfg.enable(False) == b'ME0\n'
    with pytest.raises(ValueError):
        cfg.target(math.nan)


def test_setup_sequence_disables_first_and_sets_torque_voltage_mode_and_monitoring():
    cfg = CommanderConfig(monitor_variables=('velocity', 'current_q'), monitor_downsample=7)
    assert cfg.flush_preamble() == b'\nME0\nM0.000\n'  # before anything: flush, disable, zero
    lines = [line.decode().strip() for line, _ in cfg.setup_sequence()]
    assert lines[:4] == ['@3', 'ME0', 'MC0', 'MT0']
    assert 'MMS0001010' in lines and 'MMD7' in lines and 'MWT1' in lines
    assert 'MLU' not in lines  # no voltage limit to check unless given
    assert 'MLU' in [
        ln.decode().strip() for ln, _ in CommanderConfig(voltage_limit_v=12.0).setup_sequence()
    ]
    assert cfg.monitor_variables == ('current_q', 'velocity')  # the firmware's print order
    for line, reply in cfg.setup_sequence():
        assert re.compile(reply)  # every expected reply is a valid pattern


@pytest.mark.parametrize(
    'kwargs, name',
    [
        ({'motor_letter': 'm'}, 'motor_letter'),
        ({'motor_letter': 'MM'}, 'motor_letter'),
        ({'eol': '\r\n'}, 'line_ending'),
        ({'monitor_variables': ('velocity',)}, 'monitor_variables'),
        ({'monitor_variables': ('velocity', 'current_q', 'torque')}, 'monitor_variables'),
        ({'monitor_downsample': 0}, 'monitor_downsample'),
        ({'target_decimals': 9}, 'target_decimals'),
        ({'velocity_lpf_tf_s': math.inf}, 'velocity_lpf_tf_s'),
        ({'velocity_lpf_tf_s': 0.0}, 'velocity_lpf_tf_s'),  # lowpass_filter.cpp: 0 / 0
        ({'current_lpf_tf_s': 1e-7}, 'current_lpf_tf_s'),
        ({'current_lpf_tf_s': 1.5e-6}, 'current_lpf_tf_s'),  # not whole microseconds
        ({'monitor_decimals': 7}, 'monitor_decimals'),
        ({'voltage_limit_v': -1.0}, 'voltage_limit_v'),
        ({'max_abs_current_a': 0.0}, 'max_abs_current_a'),
    ],
)
def test_bad_commander_settings_name_the_parameter(kwargs, name):
    with pytest.raises(ParameterError) as err:
        CommanderConfig(**kwargs)
    assert err.value.name == name and f"parameter '{name}'" in str(err.value)


def test_monitoring_lines_parse_to_si_units():
    cfg = CommanderConfig(monitor_variables=('voltage_q', 'current_q', 'velocity', 'angle'))
    s = cfg.parse_monitor('11.6400\t2500.0000\t157.0796\t12.5000')
    assert (s.voltage_q_v, s.current_q_a, s.velocity_rad_s, s.angle_rad) == (
        11.64,
        2.5,
        157.0796,
        12.5,
    )
    line = cfg.monitor_line(
        {'voltage_q': 1.0, 'current_q': -1234.5, 'velocity': 52.36, 'angle': 0.5}
    )
    assert line == b'1.000\t-1234.500\t52.360\t0.500\r\n'  # monitor_decimals 3
    assert cfg.parse_monitor(line.decode().strip()).current_q_a == pytest.approx(-1.2345)


@pytest.mark.parametrize(
    'text, cause',
    [
        ('11.64\t2500.0\t157.0', PARTIAL),
        ('11.64\t2500.0\t157.0\t1.0\t2.0', PARTIAL),
        ('11.64\t25x0.0\t157.0\t1.0', MALFORMED),
        ('11.64\t\t157.0\t1.0', MALFORMED),
        ('11.64\tnan\t157.0\t1.0', MALFORMED),
        ('11.64\t2500.0\t9999.0\t1.0', OUT_OF_RANGE),
        ('11.64\t-99000.0\t157.0\t1.0', OUT_OF_RANGE),
        ('99.0\t2500.0\t157.0\t1.0', OUT_OF_RANGE),
    ],
)
def test_bad_monitoring_lines_are_dropped_with_a_cause(text, cause):
    cfg = CommanderConfig(monitor_variables=('voltage_q', 'current_q', 'velocity', 'angle'))
    with pytest.raises(DroppedLine) as err:
        cfg.parse_monitor(text)
    assert err.value.cause == cause


def test_the_worst_case_line_bounds_the_serial_stream():
    """Each field at its plausibility limit: 30 bytes + a 10-byte echo at 2 kHz = 800 kbit/s."""
    cfg = CommanderConfig(max_abs_voltage_v=24.0, max_abs_current_a=50.0)
    assert cfg.worst_case_line_bytes() == len(b'-24.000\t-50000.000\t-1500.000\r\n') == 30
    assert cfg.worst_case_echo_bytes() == len(b'M-24.000\r\n') == 10
    line = cfg.monitor_line({'voltage_q': -24.0, 'current_q': -50000.0, 'velocity': -1500.0})
    assert len(line) == cfg.worst_case_line_bytes()
    with_angle = CommanderConfig(
        monitor_variables=('voltage_q', 'current_q', 'velocity', 'angle'), max_abs_voltage_v=24.0
    )
    assert with_angle.worst_case_line_bytes() == 30 + len('\t-4294967040.000')
    assert bits_per_second(40 * 2000) == 800_000 < 0.9 * 921_600


# ---- the link against a scripted port -----------------------------------------------------
class FakeBoard:
    """
    A port that answers the setup sequence like the firmware in machine-readable mode.

    It streams scripted monitoring bytes once enabled.  ``fail_reads`` makes reads raise;
    ``silent`` makes it stop answering (verbose 0); ``friendly`` makes it answer as a
    Commander at power-up does.  ``opened`` records the keyword arguments of every open.
    """

    LINE = b'1.0000\t100.0000\t50.0000\r\n'  # voltage_q, current_q [mA], velocity

    def __init__(self, cfg, stream=b'', rate_lines=200):
        self.cfg, self.stream, self.rate_lines = cfg, stream, rate_lines
        self.written = []
        self.rx = b''
        self.enabled = False
        self.closed = False
        self.fail_reads = False
        self.silent = False
        self.friendly = False
        self.opened = []
        self.watchdog = {'W': 'W', 'WT': 'WT100', 'WS': 'WS0'}  # {}: a sketch without one
        self.t_open = time.monotonic()
        self._ticks = 0

    def __call__(self, port, baud, **kwargs):  # used as serial_factory
        if port == '/dev/missing':
            raise OSError(2, 'No such file or directory')
        self.opened.append(kwargs)
        return self

    # pyserial's surface used by the link
    @property
    def in_waiting(self):
        return len(self.rx)

    def reset_input_buffer(self):
        self.rx = b''

    def write(self, data):
        if self.closed:
            raise OSError(5, 'Input/output error')
        self.written.append(data)
        for line in data.decode().split(self.cfg.eol)[:-1]:
            reply = self._reply(line)
            if reply is not None and not self.silent:
                self.rx += (reply + '\r\n').encode()
        return len(data)

    def _reply(self, line):
        m = self.cfg.motor_letter
        if not line:
            return None
        if line == f'{m}E1':
            self.enabled = True
        if line == f'{m}E0':
            self.enabled = False
        if self.friendly:
            if line.startswith(m + 'E'):
                return f'Status: {int(self.enabled)}'
            return 'Target: ' + line[1:]
        if line == '@3':
            return '@machine'
        if line == f'{m}E':
            return f'{m}E{int(self.enabled)}'
        for pattern, reply in (('C0', 'Ctorque'), ('T0', 'Tvolt'), ('WT1', 'WTSVPWM')):
            if line == m + pattern:
                return m + reply
        if line == f'{m}M#3':
            return f'{m}M3'
        if line in ('W', 'WT', 'WS'):  # the shipped sketch's command watchdog
            return self.watchdog.get(line)  # none: no reply at all (Commander.cpp)
        return line  # ME0/ME1, #6, MVF0.000001, MMS..., MMD..., targets echo as sent

    def read(self, n):
        if self.fail_reads or self.closed:
            raise OSError(5, 'device reports readiness to read but returned no data')
        time.sleep(0.002)
        # monitoring lines at rate_lines per second of wall time (numbers only)
        due = int((time.monotonic() - self.t_open) * self.rate_lines) - self._ticks
        for _ in range(max(0, due)):
            self._ticks += 1
            if self.enabled and self.stream:
                self.rx += self.stream
                self.stream = b''
            self.rx += self.LINE
        out, self.rx = self.rx[:n], self.rx[n:]
        return out

    def close(self):
        self.closed = True


POLLS = (b'ME\n', b'W\n')  # written by the reader thread in between: status poll, keep-alive
WAIT_S = 30.0  # a liveness bound: what must happen happens long before (never the verdict)


def run_link(board, fs=200.0, port='/dev/fake', seconds=None, until=None, **kwargs):
    samples = []
    events = []
    link = CommanderLink(
        CommanderConfig(),
        port,
        115200,
        fs,
        serial_factory=board,
        rate_check_s=0.2,
        on_sample=lambda k, s, t, u: samples.append((k, s)),
        on_event=lambda level, text: events.append((level, text)),
        **kwargs,
    )
    stop = threading.Event()
    thread = threading.Thread(target=link.run, args=(stop,), daemon=True)
    thread.start()
    deadline = time.monotonic() + (seconds or WAIT_S)
    while time.monotonic() < deadline and not (until and until(link, samples)):
        time.sleep(0.01)
    stop.set()
    thread.join(WAIT_S)
    return link, samples, events


def start_running(link):
    """Run the link in a thread until it is running; returns (stop event, thread)."""
    stop = threading.Event()
    thread = threading.Thread(target=link.run, args=(stop,), daemon=True)
    thread.start()
    assert wait_for(lambda: link.state == RUNNING)
    return stop, thread


def fake_link(board, **kwargs):
    kwargs.setdefault('rate_check_s', 0.2)
    kwargs.setdefault('sample_timeout_s', 2.0)  # a fake board's lines come per read call
    return CommanderLink(
        CommanderConfig(), '/dev/fake', 115200, 200.0, serial_factory=board, **kwargs
    )


def test_link_configures_then_streams_and_drops_bad_lines_without_publishing_them():
    bad = (
        b'1.0\t100.0\r\n'  # partial (2 of 3 fields)
        b'1.0\t1x0.0\t50.0\r\n'  # malformed
        b'1.0\t100.0\t50000.0\r\n'  # out of range (speed)
        b'MOT debug text\r\n'
    )  # neither sample nor reply
    board = FakeBoard(CommanderConfig(), stream=bad)
    link, samples, events = run_link(
        board, until=lambda link, s: len(s) >= 40, sample_timeout_s=2.0
    )
    sent = b''.join(board.written).decode().split('\n')
    assert sent[:7] == ['', 'ME0', 'M0.000', '@3', 'ME0', 'MC0', 'MT0'] and 'ME1' in sent
    assert sent.index('ME1') > sent.index('MMD10')  # enabled only after the configuration
    assert board.opened == [
        {'timeout': 0.02, 'write_timeout': 0.5, 'exclusive': True, 'dtr': True, 'rts': True}
    ]
    assert link.connections == 1 and link.measured_rate_hz is not None
    c = link.counters()
    assert (c['dropped_partial'], c['dropped_malformed'], c['dropped_out_of_range']) == (1, 1, 1)
    assert c['other_lines'] >= 1
    assert len(samples) >= 40 and all(
        s.velocity_rad_s == 50.0 and s.current_q_a == 0.1 for _, s in samples
    )
    ks = [k for k, _ in samples]
    # the three dropped lines came first: they were still samples of the board, so the indices
    # skip them
    assert ks == list(range(3, 3 + len(samples)))


def test_targets_are_written_only_while_running_and_counted():
    board = FakeBoard(CommanderConfig())
    link = fake_link(board)
    assert link.send_target(1.0) is False and link.targets_dropped == 1 and board.written == []
    stop, thread = start_running(link)
    n_before = len(board.written)
    assert link.send_target(2.25) and link.send_target(-3.5)
    targets = [w for w in board.written[n_before:] if w not in POLLS]  # status polls between
    assert targets == [b'M2.250\n', b'M-3.500\n']
    assert wait_for(lambda: link.target_acks >= 2)  # the echoes of both targets
    assert link.targets_sent == 2
    # a lost controller: zero target and disable; the next target re-enables first
    link.safe_stop('test')

    def written():  # without the status polls, which the reader thread writes in between
        return [w for w in board.written if w not in POLLS]

    assert written()[-1] == b'M0.000\nME0\n' and not link.motor_enabled
    assert link.send_target(1.5)
    assert written()[-2:] == [b'ME1\n', b'M1.500\n']
    stop.set()
    thread.join(WAIT_S)
    assert link.shutdown() is True  # board acknowledged ME0
    assert written()[-1] == b'M0.000\nME0\n' and board.closed
    assert link.shutdown() is True and board.written.count(b'M0.000\nME0\n') == 2  # once only


def test_a_read_error_disconnects_and_no_target_is_written_until_reconfigured():
    board = FakeBoard(CommanderConfig())
    link = fake_link(board, backoff_initial_s=0.05, backoff_max_s=0.2)
    stop, thread = start_running(link)
    board.fail_reads = True
    assert wait_for(lambda: link.state == DISCONNECTED)
    assert link.serial_errors == 1
    board.closed = True
    n_written = len(board.written)
    assert link.send_target(4.0) is False and link.targets_dropped == 1
    assert len(board.written) == n_written  # nothing blind
    # plug back in: a fresh board object answers the setup again
    board2 = FakeBoard(CommanderConfig())
    link._serial_factory = board2
    assert wait_for(lambda: link.state == RUNNING and link.connections == 2)
    stop.set()
    thread.join(WAIT_S)
    # a reconnection starts with the flush and the configuration, never a target
    assert board2.written[:2] == [b'\nME0\nM0.000\n', b'@3\n']


def test_a_missing_port_backs_off_exponentially():
    """Each retry waits at least twice as long as the one before, up to the maximum."""
    attempts = []

    def factory(port, baud, **kwargs):
        attempts.append(time.monotonic())
        raise OSError(2, 'No such file or directory')

    link = CommanderLink(
        CommanderConfig(),
        '/dev/missing',
        115200,
        200.0,
        serial_factory=factory,
        backoff_initial_s=0.05,
        backoff_max_s=0.4,
        on_event=lambda level, text: events.append(level),
    )
    events = []
    stop = threading.Event()
    thread = threading.Thread(target=link.run, args=(stop,), daemon=True)
    thread.start()
    assert wait_for(lambda: len(attempts) >= 6)
    stop.set()
    thread.join(WAIT_S)
    gaps = [b - a for a, b in zip(attempts, attempts[1:])][:5]
    for gap, least in zip(gaps, (0.05, 0.1, 0.2, 0.4, 0.4)):
        assert gap >= least - 0.005, gaps  # never sooner (a busy host only makes them longer)
    assert link.connections == 0 and link.connect_failures >= 6
    assert events.count('warning') == 1  # the same failure is warned once


def test_a_wrong_monitoring_rate_does_not_enable_the_motor():
    board = FakeBoard(CommanderConfig(), rate_lines=100)  # 100 lines/s, the nodes expect 200 Hz
    link, samples, events = run_link(
        board,
        until=lambda link, s: link.connect_failures >= 2,
        backoff_initial_s=0.1,
        backoff_max_s=0.1,
    )
    assert link.connect_failures >= 2 and link.connections == 0 and samples == []
    assert b'ME1\n' not in board.written
    assert any('lines/s but sample_rate_hz is 200' in text for _, text in events)
    assert len(board.opened) == 1  # retried on the open port: no reopen, no auto-reset


def test_link_parameters_are_checked():
    board = FakeBoard(CommanderConfig())
    for kwargs, name in (
        ({'baud_rate': 0}, 'baud_rate'),
        ({'backoff_initial_s': 1.0, 'backoff_max_s': 0.5}, 'reconnect_backoff_max_s'),
        ({'rate_tolerance': 1.5}, 'rate_tolerance'),
        ({'sample_timeout_s': 0.001}, 'sample_timeout_s'),  # < 5 sample periods
        ({'status_poll_s': 0.0}, 'status_poll_s'),
        ({'dtr': 'yes'}, 'serial_dtr'),
    ):
        args = {'baud_rate': 115200, **kwargs}
        baud = args.pop('baud_rate')
        with pytest.raises(ParameterError, match=name):
            CommanderLink(CommanderConfig(), '/dev/x', baud, 200.0, serial_factory=board, **args)


def test_a_board_that_stops_echoing_targets_is_configured_again():
    """
    Check that a board that stops echoing targets is configured again.

    A board that reset in place comes back with its power-up settings (other monitoring columns,
    user-friendly replies); the missing machine-readable echo of a target is how the link
    notices when nothing else does.  It is configured again on the open port.
    """
    board = FakeBoard(CommanderConfig())
    link = fake_link(board, reply_timeout_s=0.2, backoff_initial_s=0.05, status_poll_s=100.0)
    stop, thread = start_running(link)
    assert link.send_target(1.0)
    assert wait_for(lambda: link.target_acks >= 1)
    assert link.counters()['echo_timeouts'] == 0
    board.silent = True
    assert link.send_target(2.0)
    assert wait_for(lambda: link.echo_timeouts)
    board.silent = False
    assert wait_for(lambda: link.connections == 2)
    stop.set()
    thread.join(WAIT_S)
    assert link.echo_timeouts == 1 and link.reconfigurations == 1 and link.serial_errors == 0
    assert len(board.opened) == 1  # the port stayed open


def test_a_user_friendly_reply_means_the_board_reset():
    board = FakeBoard(CommanderConfig())
    link = fake_link(board, backoff_initial_s=0.05)
    stop, thread = start_running(link)
    board.friendly = True  # the poll's ME is answered 'Status: 1'
    assert wait_for(lambda: link.reconfigurations == 1)
    board.friendly = False
    assert wait_for(lambda: link.connections == 2)
    stop.set()
    thread.join(WAIT_S)
    assert link.echo_timeouts == 0 and link.status_polls >= 1


def test_dtr_and_rts_are_passed_to_the_port():
    board = FakeBoard(CommanderConfig())
    link = fake_link(board, dtr=False, rts=False)
    stop, thread = start_running(link)
    stop.set()
    thread.join(WAIT_S)
    assert board.opened[0]['dtr'] is False and board.opened[0]['rts'] is False
