# SPDX-FileCopyrightText: 2026 nt_event_control maintainers
# SPDX-License-Identifier: Apache-2.0

"""
The bridge's side of the board's command watchdog, against a scripted port (no pty, no timing).

At configure ``WT`` reads the timeout (a board without a watchdog is refused, or run with a
warning); while running the reader thread writes the keep-alive ``W`` whenever nothing else was
written for ``keepalive_s``; ``WD:expired`` or ``WS1`` is the board stopping by itself: u_q 0 from
that line on, a latched fault, never enabled again until the link is reopened
(doc/board_watchdog.md).
"""

import threading

from bridge_helpers import wait_for
from nt_event_control.core.errors import ParameterError
from nt_event_control.core.params import read_params_file
from nt_event_control.simplefoc.config import bridge_parameters
from nt_event_control.simplefoc.link import CommanderLink
from nt_event_control.simplefoc.link import FAULT
from nt_event_control.simplefoc.link import RUNNING
from nt_event_control.simplefoc.protocol import CommanderConfig
import pytest
from test_simplefoc_firmware import PARAMS
from test_simplefoc_link import FakeBoard
from test_simplefoc_link import WAIT_S


def _link(board, samples=None, events=None, **kwargs):
    kwargs.setdefault('rate_check_s', 0.2)
    kwargs.setdefault('sample_timeout_s', 2.0)
    kwargs.setdefault('status_poll_s', 10.0)  # no status polls: only keep-alives in between
    return CommanderLink(
        CommanderConfig(),
        '/dev/fake',
        115200,
        200.0,
        serial_factory=board,
        on_sample=lambda k, s, t, u: (samples if samples is not None else []).append((k, u)),
        on_event=lambda level, text: (events if events is not None else []).append((level, text)),
        **kwargs,
    )


class Running:
    """The link's reader thread."""

    def __init__(self, link):
        self.link = link
        self.stop = threading.Event()
        self.thread = threading.Thread(target=link.run, args=(self.stop,), daemon=True)
        self.thread.start()

    def end(self):
        self.stop.set()
        self.thread.join(WAIT_S)


def _lines(board):
    return b''.join(board.written).decode().split('\n')


def test_the_shipped_parameters_and_their_checks():
    p = bridge_parameters(read_params_file(PARAMS))
    assert p['require_board_watchdog'] is True and p['watchdog_keepalive_s'] == 0.025
    for name, value in (('watchdog_keepalive_s', 0.0), ('require_board_watchdog', 1)):
        kwargs = {'keepalive_s' if name[0] == 'w' else 'require_watchdog': value}
        with pytest.raises(ParameterError, match=name):
            _link(FakeBoard(CommanderConfig()), **kwargs)
    with pytest.raises(ParameterError, match='motor_letter'):
        CommanderConfig(motor_letter='W')  # the watchdog's command id


def test_configure_reads_the_timeout_and_keep_alives_feed_it_while_running():
    board = FakeBoard(CommanderConfig())
    link = _link(board)
    r = Running(link)
    try:
        assert wait_for(lambda: link.state == RUNNING)
        assert link.board_watchdog_ms == 100
        assert wait_for(lambda: link.keepalives_sent >= 20)
        assert wait_for(lambda: link.keepalive_acks >= 20)  # the board's 'W' lines
    finally:
        r.end()
    sent = _lines(board)
    assert sent.index('WT') < sent.index('WS') < sent.index('ME1')  # read before the enable
    assert 'W' not in sent[: sent.index('ME1')]  # keep-alives only while running
    assert sent.count('W') == link.keepalives_sent
    # counted in the bytes on the wire: 2 bytes each
    assert link.bytes_sent == sum(len(w) for w in board.written)


def test_a_board_without_a_watchdog_is_refused_and_never_enabled():
    board = FakeBoard(CommanderConfig())
    board.watchdog = {}  # Commander.cpp: an id nobody registered gets no reply
    events = []
    link = _link(board, events=events, reply_timeout_s=0.2)
    r = Running(link)
    try:
        assert wait_for(lambda: link.connect_failures >= 2)
    finally:
        r.end()
    assert 'ME1' not in _lines(board) and link.connections == 0
    assert 'no command watchdog' in link.last_failure
    assert 'require_board_watchdog: false' in link.last_failure


def test_without_require_a_board_without_a_watchdog_runs_with_a_warning():
    board = FakeBoard(CommanderConfig())
    board.watchdog = {}
    events = []
    link = _link(board, events=events, reply_timeout_s=0.2, require_watchdog=False)
    r = Running(link)
    try:
        assert wait_for(lambda: link.state == RUNNING)
    finally:
        r.end()
    assert link.board_watchdog_ms is None and link.watchdog_checked and link.keepalives_sent == 0
    assert any(lv == 'warning' and 'no command watchdog' in t for lv, t in events)
    assert any('board watchdog NONE' in t for _, t in events)


def test_a_keep_alive_too_long_for_the_boards_timeout_is_refused():
    board = FakeBoard(CommanderConfig())
    board.watchdog['WT'] = 'WT80'  # 80 ms: a keep-alive at most every 20 ms
    link = _link(board, keepalive_s=0.025)
    r = Running(link)
    try:
        assert wait_for(lambda: link.connect_failures >= 1)
    finally:
        r.end()
    assert link.connections == 0 and 'watchdog_keepalive_s = 0.025 s' in link.last_failure


def test_wd_expired_is_a_latched_fault_with_u_q_0_from_that_line_on():
    board = FakeBoard(CommanderConfig())
    samples, events = [], []
    link = _link(board, samples=samples, events=events)
    r = Running(link)
    try:
        assert wait_for(lambda: link.state == RUNNING and len(samples) > 5)
        assert link.send_target(1.0)
        n = len(board.written)
        board.rx += b'WD:expired\r\n'  # the board's watchdog stopped the motor
        assert wait_for(lambda: link.state == FAULT)
        k_fault = samples[-1][0]
        assert wait_for(lambda: len(samples) > k_fault + 20)  # monitoring goes on
        assert link.send_target(2.0) is False  # commands dropped
        assert b'M0.000\nME0\n' in board.written[n:]  # zero target and ME0 all the same
    finally:
        r.end()
    assert all(u == 0.0 for k, u in samples if k > k_fault)
    assert link.watchdog_trips == 1 and link.drive_faults == 1
    assert "the board's watchdog disabled the motor (WD:expired)" in link.fault_reason
    assert any(lv == 'error' and 'WD:expired' in t for lv, t in events)
    assert _lines(board).count('ME1') == 1  # never enabled again


def test_ws1_at_a_reconfiguration_after_the_enable_is_a_latched_fault():
    """The host came back after the board's watchdog stopped the motor, and reconfigured."""
    board = FakeBoard(CommanderConfig())
    link = _link(board, backoff_initial_s=0.05, backoff_max_s=0.1)
    r = Running(link)
    try:
        assert wait_for(lambda: link.state == RUNNING)
        board.watchdog['WS'] = 'WS1'
        board.enabled = False  # the watchdog disabled it
        with link._lock:
            link._reconfigure_locked('test: the board stopped answering')
        assert wait_for(lambda: link.state == FAULT)
    finally:
        r.end()
    assert link.watchdog_trips == 1 and 'WS1 at the reconfiguration' in link.fault_reason
    assert _lines(board).count('ME1') == 1  # configured again, never enabled again
    # a fresh configuration (the lifecycle's cleanup + configure) clears the latch
    link.reopen()
    assert link.fault_reason is None


def test_ws1_at_the_first_configuration_is_no_fault():
    """A board that tripped before this bridge ran (powered up with no host) is configured."""
    board = FakeBoard(CommanderConfig())
    board.watchdog['WS'] = 'WS1'
    events = []
    link = _link(board, events=events)
    r = Running(link)
    try:
        assert wait_for(lambda: link.state == RUNNING)
    finally:
        r.end()
    assert link.fault_reason is None and link.watchdog_trips == 0
    assert any('watchdog had disabled the motor before this configuration' in t for _, t in events)
