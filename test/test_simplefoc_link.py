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

from nt_event_control.core.errors import ParameterError
from nt_event_control.simplefoc.link import CommanderLink
from nt_event_control.simplefoc.link import DISCONNECTED
from nt_event_control.simplefoc.link import RUNNING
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
    lines = [line.decode().strip() for line, _ in cfg.setup_sequence()]
    assert lines[:4] == ['@3', 'ME0', 'MC0', 'MT0']
    assert 'MMS0001010' in lines and 'MMD7' in lines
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
        ({'max_abs_current_a': 0.0}, 'max_abs_current_a'),
    ],
)
def test_bad_commander_settings_name_the_parameter(kwargs, name):
    with pytest.raises(ParameterError) as err:
        CommanderConfig(**kwargs)
    assert err.value.name == name and f"parameter '{name}'" in str(err.value)


def test_monitoring_lines_parse_to_si_units():
    cfg = CommanderConfig()  # voltage_q, current_q [mA], velocity [rad/s], angle [rad]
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
    assert line == b'1.0000\t-1234.5000\t52.3600\t0.5000\r\n'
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
    with pytest.raises(DroppedLine) as err:
        CommanderConfig().parse_monitor(text)
    assert err.value.cause == cause


# ---- the link against a scripted port -----------------------------------------------------
class FakeBoard:
    """
    A port that answers the setup sequence like the firmware in machine-readable mode.

    It streams scripted monitoring bytes once enabled.  ``fail_reads`` makes reads raise.
    """

    def __init__(self, cfg, stream=b'', rate_lines=200):
        self.cfg, self.stream, self.rate_lines = cfg, stream, rate_lines
        self.written = []
        self.rx = b''
        self.enabled = False
        self.closed = False
        self.fail_reads = False
        self.echo_targets = True
        self.t_open = time.monotonic()
        self._ticks = 0

    def __call__(self, port, baud, **kwargs):  # used as serial_factory
        if port == '/dev/missing':
            raise OSError(2, 'No such file or directory')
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
            self.rx += (self._reply(line) + '\r\n').encode()
        return len(data)

    def _reply(self, line):
        m = self.cfg.motor_letter
        if line == '@3':
            return '@machine'
        if line == f'{m}E1':
            self.enabled = True
        for pattern, reply in (('C0', 'Ctorque'), ('T0', 'Tvolt')):
            if line == m + pattern:
                return m + reply
        if line.startswith(m + 'VF') or line.startswith(m + 'QF'):
            return line[:3] + '0.000'
        if not self.echo_targets and re.fullmatch(m + r'[+-]?[\d.]+', line):
            return (
                'Target: ' + line[1:]
            )  # a board back at its power-up verbose mode (user friendly)
        return line  # ME0/ME1, MMS..., MMD..., targets echo as sent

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
            self.rx += b'1.0000\t100.0000\t50.0000\t0.1000\r\n'
        out, self.rx = self.rx[:n], self.rx[n:]
        return out

    def close(self):
        self.closed = True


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
        on_sample=lambda k, s, t: samples.append((k, s)),
        on_event=lambda level, text: events.append((level, text)),
        **kwargs,
    )
    stop = threading.Event()
    thread = threading.Thread(target=link.run, args=(stop,), daemon=True)
    thread.start()
    deadline = time.monotonic() + (seconds or 5.0)
    while time.monotonic() < deadline and not (until and until(link, samples)):
        time.sleep(0.01)
    stop.set()
    thread.join(2.0)
    return link, samples, events


def start_running(link):
    """Run the link in a thread until it is running; returns (stop event, thread)."""
    stop = threading.Event()
    thread = threading.Thread(target=link.run, args=(stop,), daemon=True)
    thread.start()
    for _ in range(300):
        if link.state == RUNNING:
            break
        time.sleep(0.01)
    return stop, thread


def test_link_configures_then_streams_and_drops_bad_lines_without_publishing_them():
    bad = (
        b'1.0\t100.0\t50.0\r\n'  # partial (3 of 4 fields)
        b'1.0\t1x0.0\t50.0\t0.1\r\n'  # malformed
        b'1.0\t100.0\t50000.0\t0.1\r\n'  # out of range (speed)
        b'MOT: debug text\r\n'
    )  # neither sample nor reply
    board = FakeBoard(CommanderConfig(), stream=bad)
    link, samples, events = run_link(board, until=lambda link, s: len(s) >= 40)
    sent = b''.join(board.written).decode().split('\n')
    assert sent[:4] == ['@3', 'ME0', 'MC0', 'MT0'] and 'ME1' in sent
    assert sent.index('ME1') > sent.index('MMD10')  # enabled only after the configuration
    assert link.connections == 1 and link.measured_rate_hz == pytest.approx(200.0, rel=0.1)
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
    link = CommanderLink(
        CommanderConfig(), '/dev/fake', 115200, 200.0, serial_factory=board, rate_check_s=0.2
    )
    assert link.send_target(1.0) is False and link.targets_dropped == 1 and board.written == []
    stop, thread = start_running(link)
    assert link.state == RUNNING
    n_before = len(board.written)
    assert link.send_target(2.25) and link.send_target(-3.5)
    assert board.written[n_before:] == [b'M2.250\n', b'M-3.500\n']
    time.sleep(0.05)
    assert link.targets_sent == 2 and link.target_acks >= 2 - 0  # echoes of both targets
    # a lost controller: zero target and disable; the next target re-enables first
    link.safe_stop('test')
    assert board.written[-1] == b'M0.000\nME0\n' and not link.motor_enabled
    assert link.send_target(1.5)
    assert board.written[-2:] == [b'ME1\n', b'M1.500\n']
    stop.set()
    thread.join(2.0)
    assert link.shutdown() is True  # board acknowledged ME0
    assert board.written[-1] == b'M0.000\nME0\n' and board.closed


def test_a_read_error_disconnects_and_no_target_is_written_until_reconfigured():
    board = FakeBoard(CommanderConfig())
    link = CommanderLink(
        CommanderConfig(),
        '/dev/fake',
        115200,
        200.0,
        serial_factory=board,
        rate_check_s=0.2,
        backoff_initial_s=0.05,
        backoff_max_s=0.2,
    )
    stop, thread = start_running(link)
    board.fail_reads = True
    for _ in range(100):
        if link.state == DISCONNECTED:
            break
        time.sleep(0.01)
    assert link.state == DISCONNECTED and link.serial_errors == 1
    board.closed = True
    n_written = len(board.written)
    assert link.send_target(4.0) is False and link.targets_dropped == 1
    assert len(board.written) == n_written  # nothing blind
    # plug back in: a fresh board object answers the setup again
    board2 = FakeBoard(CommanderConfig())
    link._serial_factory = board2
    for _ in range(300):
        if link.state == RUNNING and link.connections == 2:
            break
        time.sleep(0.01)
    stop.set()
    thread.join(2.0)
    assert link.connections == 2
    assert (
        board2.written[0] == b'@3\n'
    )  # a reconnection starts with the configuration, never a target


def test_a_missing_port_backs_off_exponentially():
    board = FakeBoard(CommanderConfig())
    link, _, events = run_link(
        board, port='/dev/missing', seconds=1.0, backoff_initial_s=0.05, backoff_max_s=0.4
    )
    # 0.05 + 0.1 + 0.2 + 0.4 + 0.4 ... within 1 s: 5 or 6 attempts, not hundreds
    assert 3 <= link.connect_failures <= 7 and link.connections == 0
    assert (
        sum(1 for level, _ in events if level == 'warning') == 1
    )  # the same failure is warned once


def test_a_wrong_monitoring_rate_does_not_enable_the_motor():
    board = FakeBoard(
        CommanderConfig(), rate_lines=100
    )  # board streams 100 lines/s, nodes expect 200 Hz
    link, samples, events = run_link(board, seconds=1.5, backoff_initial_s=0.5, backoff_max_s=0.5)
    assert link.connections == 0 and samples == []
    assert b'ME1\n' not in board.written
    assert any('lines/s but sample_rate_hz is 200' in text for _, text in events)


def test_link_parameters_are_checked():
    with pytest.raises(ParameterError, match='baud_rate'):
        CommanderLink(
            CommanderConfig(), '/dev/x', 0, 200.0, serial_factory=FakeBoard(CommanderConfig())
        )
    with pytest.raises(ParameterError, match='reconnect_backoff_max_s'):
        CommanderLink(
            CommanderConfig(),
            '/dev/x',
            115200,
            200.0,
            backoff_initial_s=1.0,
            backoff_max_s=0.5,
            serial_factory=FakeBoard(CommanderConfig()),
        )
    with pytest.raises(ParameterError, match='rate_tolerance'):
        CommanderLink(
            CommanderConfig(),
            '/dev/x',
            115200,
            200.0,
            rate_tolerance=1.5,
            serial_factory=FakeBoard(CommanderConfig()),
        )


def test_a_board_that_stops_echoing_targets_is_configured_again():
    """
    Check that a board that stops echoing targets is configured again.

    A board that reset in place comes back with its power-up settings (other monitoring columns,
    user-friendly replies); the missing machine-readable echo of a target is how the link
    notices.
    """
    board = FakeBoard(CommanderConfig())
    link = CommanderLink(
        CommanderConfig(),
        '/dev/fake',
        115200,
        200.0,
        serial_factory=board,
        rate_check_s=0.2,
        reply_timeout_s=0.2,
        backoff_initial_s=0.05,
    )
    stop, thread = start_running(link)
    assert link.send_target(1.0)
    time.sleep(0.1)
    assert link.counters()['echo_timeouts'] == 0
    board.echo_targets = False
    assert link.send_target(2.0)
    for _ in range(100):
        if link.echo_timeouts:
            break
        time.sleep(0.01)
    stop.set()
    thread.join(2.0)
    assert link.echo_timeouts == 1 and link.serial_errors == 1
