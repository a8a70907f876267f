# SPDX-FileCopyrightText: 2026 nt_event_control maintainers
# SPDX-License-Identifier: Apache-2.0

"""
Findings of a run against the real Arduino-FOC v2.4.0 firmware, each reproduced first.

(a) A sketch with Tf = 0 and a second velocity read: ``lowpass_filter.cpp`` turns the velocity
filter into NaN from the second loop on, for good (0 / 0 when two calls fall in the same
microsecond; a later Tf does not clear it), so every monitoring line prints ``nan``.  The bridge
configured, enabled and then dropped every line as malformed, with the motor enabled and nothing
controlling it.  Now: never enabled without a stream of valid samples (at configure at most 10 %
of the rate-check lines may be invalid), and ``malformed_stream_samples`` invalid lines in a row
while running are a latched fault (zero target, ``ME0``, ERROR).
"""

import threading
import time

from bridge_helpers import wait_for
from nt_event_control.simplefoc.link import CommanderLink
from nt_event_control.simplefoc.link import FAULT
from nt_event_control.simplefoc.link import RUNNING
from nt_event_control.simplefoc.protocol import CommanderConfig
from nt_event_control.simplefoc.sim.sketch import README_SKETCH
import pytest
import serial
from test_simplefoc_firmware import rigs  # noqa: F401 (fixture)
from test_simplefoc_link import FakeBoard
from test_simplefoc_link import WAIT_S


NAN_LINE = b'1.000\t100.000\tnan\r\n'  # voltage_q, current_q [mA], velocity: the finding's lines


def _run(board, **kwargs):
    kwargs.setdefault('rate_check_s', 0.2)
    kwargs.setdefault('sample_timeout_s', 2.0)
    link = CommanderLink(
        CommanderConfig(), '/dev/fake', 115200, 200.0, serial_factory=board, **kwargs
    )
    stop = threading.Event()
    thread = threading.Thread(target=link.run, args=(stop,), daemon=True)
    thread.start()
    return link, stop, thread


def test_a_stream_of_nan_velocities_is_never_enabled():
    board = FakeBoard(CommanderConfig())
    board.LINE = NAN_LINE
    link, stop, thread = _run(board)
    try:
        assert wait_for(lambda: link.connect_failures >= 2)
    finally:
        stop.set()
        thread.join(WAIT_S)
    sent = b''.join(board.written).decode().split('\n')
    assert 'ME1' not in sent and link.connections == 0  # before: enabled, 0 samples published
    assert 'monitoring lines were valid samples' in link.last_failure
    assert "velocity field 'nan' is not a number" in link.last_failure


def test_a_stream_that_turns_all_malformed_while_running_is_a_latched_fault():
    board = FakeBoard(CommanderConfig())
    link, stop, thread = _run(board, invalid_samples_limit=10)
    try:
        assert wait_for(lambda: link.state == RUNNING and link.samples > 20)
        assert link.send_target(2.0)
        n = len(board.written)
        board.LINE = NAN_LINE
        assert wait_for(lambda: link.state == FAULT)
        assert link.send_target(2.0) is False  # commands dropped: latched
        time.sleep(0.2)
    finally:
        stop.set()
        thread.join(WAIT_S)
    assert link.invalid_stream_faults == 1 and link.drive_faults == 1
    assert b'M0.000\nME0\n' in board.written[n:]
    # at the 10th invalid line in a row, not later
    assert '10 monitoring lines in a row were no valid sample' in link.fault_reason
    sent = b''.join(board.written).decode().split('\n')
    assert sent.count('ME1') == 1  # never enabled again


def test_isolated_bad_lines_are_no_fault():
    board = FakeBoard(CommanderConfig(), stream=NAN_LINE * 9)  # 9 in a row, then valid ones
    link, stop, thread = _run(board, invalid_samples_limit=10)
    try:
        assert wait_for(lambda: link.state == RUNNING and link.dropped['malformed'] == 9)
        assert wait_for(lambda: link.samples > 30)
    finally:
        stop.set()
        thread.join(WAIT_S)
    assert link.drive_faults == 0 and link.invalid_stream_faults == 0


@pytest.mark.realtime
def test_the_finding_on_the_simulated_board_tf_0_and_a_second_velocity_read(
    tmp_path,
    rigs,  # noqa: F811
):
    """
    The sketch's Tf = 0 met two calls in one microsecond before the bridge set its 1 us.

    The simulated board keeps the NaN (lowpass_filter.cpp), as the real firmware did.
    """
    r = rigs(tmp_path, README_SKETCH.with_values(extra_velocity_read=True))
    r.dev.start()
    with serial.Serial(r.dev.link, 115200, timeout=0.5) as ser:  # the sketch's Tf = 0, running
        ser.write(b'MVF0\nMMD10\n')
        assert wait_for(lambda: r.dev.summary()['velocity_lpf_tf_s'] == 0.0)
        ser.read(4096)
        text = ser.read(4096).decode('latin-1')
    assert 'nan' in text  # every line's velocity
    r.start(board=False)
    assert wait_for(lambda: r.link.connect_failures >= 2)
    assert r.link.connections == 0 and r.dev.summary()['enabled'] == 0  # never enabled
    assert r.dev.summary()['velocity_lpf_tf_s'] == pytest.approx(1e-6)  # set, and still NaN
    assert 'monitoring lines were valid samples' in r.link.last_failure


# ---- (c) the current-sense check on a response ------------------------------------------------
@pytest.mark.realtime
def test_a_noiseless_current_sense_passes_the_test_pulse(tmp_path, rigs):  # noqa: F811
    """Before, the check ran with the motor disabled: a noiseless sense read exactly 0, refused."""
    (tmp_path / 'old').mkdir()
    (tmp_path / 'new').mkdir()
    old = rigs(tmp_path / 'old', plant={'current_noise_a': 0.0}, current_sense_test_a=0.0).start()
    assert wait_for(lambda: old.link.connect_failures >= 1)
    assert 'current_q was exactly 0 in all' in old.link.last_failure  # the finding
    old.stop()
    r = rigs(tmp_path / 'new', plant={'current_noise_a': 0.0}).start()
    assert wait_for(lambda: r.link.connections == 1)  # the pulse drew its current: linked
    assert r.link.current_test_peak_a >= 0.5  # of the 1 A at rest
    rx = [w['rx'] for w in r.wire() if w['rx'] not in ('ME', 'W')]
    first = rx.index('ME1')
    assert rx[first - 1 : first + 3] == ['M0.360', 'ME1', 'M0.000', 'ME0']  # R_s x 1 A, then off


@pytest.mark.realtime
def test_no_current_sense_fails_the_test_pulse(tmp_path, rigs):  # noqa: F811
    r = rigs(tmp_path, README_SKETCH.with_values(current_sense=False, debug=False)).start()
    assert wait_for(lambda: r.link.connect_failures >= 2)
    assert r.link.connections == 0 and r.link.current_test_peak_a == 0.0
    assert 'test pulse' in r.link.last_failure and 'no current sense' in r.link.last_failure
