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
    pulse = rx[first - 1:first + 3]
    assert pulse == ['M0.360', 'ME1', 'M0.000', 'ME0']  # R_s x 1 A, then off


@pytest.mark.realtime
def test_no_current_sense_fails_the_test_pulse(tmp_path, rigs):  # noqa: F811
    r = rigs(tmp_path, README_SKETCH.with_values(current_sense=False, debug=False)).start()
    assert wait_for(lambda: r.link.connect_failures >= 2)
    assert r.link.connections == 0 and r.link.current_test_peak_a == 0.0
    # the first attempt's pulse names it; a later attempt may find the shaft it turned still
    # coasting, and then does not pulse again until it is at rest
    assert r.said('no current sense') and r.said('test pulse'), r.events


# ---- (b) a supply setting above the bus -------------------------------------------------------
@pytest.mark.realtime
def test_a_supply_setting_above_the_bus_is_a_gain_fault(tmp_path, rigs):  # noqa: F811
    """
    driver.voltage_power_supply = 48 on a 24 V bus: MLU reads 13.856 V, every volt is half a volt.

    The residual check alone did not see it (a 4 V command leaves 2 V, inside its bound); the gain
    over a 400-sample window does, within two windows of the first command (0.4 s at 2 kHz).
    """
    # the bridge's configure-time pulse would refuse it already (next test): off in this test
    r = rigs(
        tmp_path, README_SKETCH.with_values(voltage_power_supply_v=48.0), current_sense_test_a=0.0
    )
    r.start()
    assert wait_for(lambda: r.link.connections == 1)  # MLU passes: the finding
    k0 = r.samples[-1][0]
    assert r.link.send_target(4.0)
    assert wait_for(lambda: r.link.state == FAULT)
    assert 'applies 0.5' in r.link.fault_reason, r.link.fault_reason
    # the reader thread latches the fault, then hands on the sample (with u_q 0): wait for it
    assert wait_for(lambda: any(k > k0 and u == 0.0 for k, s, u in r.samples))
    k_fault = next(k for k, s, u in r.samples if k > k0 and u == 0.0)
    assert k_fault - k0 <= 2 * 400 + 50  # samples, on the board's timeline
    assert wait_for(lambda: r.dev.summary()['enabled'] == 0)


def test_the_gain_check_passes_a_drive_that_follows_and_names_one_that_does_not():
    from nt_event_control.simplefoc.drive_check import DriveCheck

    r_s, l_s, kt, fs = 0.36, 2e-4, 0.0256, 2000.0
    for gain, fault in ((1.0, False), (1.25, False), (0.5, True), (2.0, True), (0.8, False)):
        check = DriveCheck(r_s, l_s, kt, fs, samples=10_000)  # the residual check out of the way
        omega, reasons = 0.0, []
        for k in range(1200):  # steady state at 4 V reported, gain x 4 V applied
            u = 4.0
            omega = gain * u / kt  # no load: the back-EMF takes the applied volts
            reasons.append(check.update(u, 0.0, omega))
        found = [x for x in reasons if x]
        assert bool(found) == fault, (gain, found)
        assert check.last_gain == pytest.approx(gain, rel=1e-6)


@pytest.mark.realtime
def test_a_supply_setting_above_the_bus_fails_the_configure_pulse(tmp_path, rigs):  # noqa: F811
    """At 48 V on 24 V the test pulse at rest draws about half of R_s x 1 A: never enabled."""
    r = rigs(tmp_path, README_SKETCH.with_values(voltage_power_supply_v=48.0)).start()
    assert wait_for(lambda: r.link.connect_failures >= 1)
    assert r.link.connections == 0 and 0.0 < r.link.current_test_peak_a < 0.5
    assert 'driver.voltage_power_supply' in r.link.last_failure


# ---- (d) after a reconfiguration, no re-enable before the loop resumes -------------------------
@pytest.mark.realtime
def test_after_a_reset_the_motor_stays_disabled_until_the_next_command(
    tmp_path,
    rigs,  # noqa: F811
):
    """
    The finding: configured again under load, the board sat enabled at target 0 for about 6 s.

    while the controller held its command (stale estimates).  Now the bridge does not send ME1
    after a reconfiguration: the motor stays disabled, samples stream with u_q 0, and the
    controller's next command enables it first (0 samples between that command and the enable).
    """
    sketch = README_SKETCH.with_values(boot_time_scale=0.05)
    # the boot messages tell of the reset; the configure pulse (not what this is about) would wait
    # for the coasting motor to come to rest (J/B = 2.7 s)
    r = rigs(tmp_path, sketch, current_sense_test_a=0.0).start()
    assert wait_for(lambda: r.link.connections == 1 and len(r.samples) > 200)
    assert r.link.send_target(2.0)
    assert wait_for(lambda: r.dev.summary()['enabled'] == 1)
    r.dev.reset()
    assert wait_for(lambda: r.link.connections == 2)
    n = len(r.samples)
    assert wait_for(lambda: len(r.samples) > n + 400)  # 0.2 s of the new timeline, no command
    s = r.dev.summary()
    assert s['enabled'] == 0 and not r.link.motor_enabled  # before: ME1 at once, target 0
    assert all(u == 0.0 for _, _, u in r.samples[n:])
    rx = [w['rx'] for w in r.wire() if w['rx'] not in ('ME', 'W')]
    assert r.link.send_target(1.0)  # the loop resumes: enabled with its first command
    assert wait_for(lambda: r.dev.summary()['enabled'] == 1 and r.dev.summary()['target'] == 1.0)
    after = [w['rx'] for w in r.wire() if w['rx'] not in ('ME', 'W')]
    after = after[len(rx):]
    assert after[:2] == ['ME1', 'M1.000']
