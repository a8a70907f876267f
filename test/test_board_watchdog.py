# SPDX-FileCopyrightText: 2026 nt_event_control maintainers
# SPDX-License-Identifier: Apache-2.0

"""
The sketch's command watchdog on the simulated board, stepped by hand on the board's own clock.

Protocol (doc/board_watchdog.md): every line the Commander dispatches to a sketch command (the
motor letter, ``W``) feeds it; ``W`` is a keep-alive, ``WT`` replies the timeout, ``WS`` whether
the watchdog disabled the motor since the last ``ME1``; once the motor is enabled and no feed came
for more than the timeout, the loop sets the target to 0, disables the motor and prints
``WD:expired`` once.  A board without it (the firmware's defaults) does not answer ``W`` at all.
"""

from nt_event_control.simplefoc.sim.sketch import FIRMWARE_DEFAULTS
from nt_event_control.simplefoc.sim.sketch import README_SKETCH
from nt_event_control.simplefoc.sim.sketch import WATCHDOG_TIMEOUT_MS
import pytest
from test_simplefoc_device import Bench
from test_simplefoc_device import is_monitor


LOOP_HZ = 20000  # the simulated board's loop rate (Bench's default)
TIMEOUT_STEPS = WATCHDOG_TIMEOUT_MS * LOOP_HZ // 1000  # 2000 loop periods


@pytest.fixture
def wd(tmp_path):
    b = Bench(tmp_path, README_SKETCH)
    b.configure()
    yield b
    b.close()


def _texts(lines):
    return [ln for ln in lines if not is_monitor(ln)]


def test_the_readme_sketch_answers_its_timeout_and_state(wd):
    assert WATCHDOG_TIMEOUT_MS == 100
    assert wd.reply('WT') == 'WT100'  # machine-readable: the Commander's W, then the sketch's
    assert wd.reply('WS') == 'WS0'
    assert wd.cmd('W') == ['W']  # the keep-alive: the line the Commander began is ended


def test_no_feed_for_more_than_the_timeout_disables_the_motor_once(wd):
    assert wd.reply('ME1') == 'ME1'
    assert wd.reply('M3') == 'M3.000'  # the last feed: at this period
    assert _texts(wd.run(TIMEOUT_STEPS - 1)) == []  # exactly the timeout: still on
    s = wd.dev.summary()
    assert s['enabled'] == 1 and s['target'] == 3.0 and s['watchdog_trips'] == 0
    assert _texts(wd.run(2)) == ['WD:expired']  # the first period past it
    s = wd.dev.summary()
    assert s['enabled'] == 0 and s['target'] == 0.0 and s['drive'] == 'coasting'
    assert s['watchdog_trips'] == 1 and s['watchdog_tripped'] is True
    assert _texts(wd.run(10 * TIMEOUT_STEPS)) == []  # printed once
    assert wd.reply('WS') == 'WS1'
    assert wd.reply('M2') == 'M2.000'  # a target never enables it
    assert wd.dev.summary()['enabled'] == 0
    assert wd.reply('ME1') == 'ME1'  # only ME1 does, and clears the flag
    assert wd.reply('WS') == 'WS0'
    assert wd.dev.summary()['enabled'] == 1


def test_keep_alives_and_motor_lines_feed_it(wd):
    assert wd.reply('ME1') == 'ME1'
    for i in range(20):  # 20 x 0.9 timeouts, alternately a keep-alive and a status query
        assert _texts(wd.run(TIMEOUT_STEPS * 9 // 10)) == []
        wd.cmd('W' if i % 2 else 'ME')
    s = wd.dev.summary()
    assert s['enabled'] == 1 and s['watchdog_trips'] == 0
    assert s['watchdog_max_feed_gap_s'] == pytest.approx(0.09, abs=1e-4)


def test_lines_that_are_not_sketch_commands_do_not_feed_it(wd):
    assert wd.reply('ME1') == 'ME1'
    for _ in range(3):  # Commander's own commands and unregistered ids
        wd.run(TIMEOUT_STEPS // 3)
        wd.send('@3')
        wd.send('X1')
    assert 'WD:expired' in _texts(wd.run(TIMEOUT_STEPS // 2))
    assert wd.dev.summary()['enabled'] == 0


def test_a_disabled_motor_never_trips_it(wd):
    assert _texts(wd.run(5 * TIMEOUT_STEPS)) == []
    assert wd.dev.summary()['watchdog_trips'] == 0


def test_a_board_without_a_watchdog_does_not_answer_and_keeps_its_target(tmp_path):
    b = Bench(tmp_path, README_SKETCH.with_values(watchdog_timeout_ms=None))
    try:
        b.configure()
        assert b.cmd('WT') == []  # Commander.cpp: an id nobody registered gets no reply
        assert b.reply('ME1') == 'ME1'
        assert b.reply('M3') == 'M3.000'
        assert _texts(b.run(5 * TIMEOUT_STEPS)) == []
        s = b.dev.summary()
        assert s['enabled'] == 1 and s['target'] == 3.0 and s['watchdog_trips'] == 0
    finally:
        b.close()
    assert FIRMWARE_DEFAULTS.watchdog_timeout_ms is None


def test_a_reset_clears_the_flag_and_the_boot_ends_with_a_feed(tmp_path):
    b = Bench(tmp_path, README_SKETCH.with_values(boot_time_scale=0.01))
    try:
        b.configure()
        assert b.reply('ME1') == 'ME1'
        assert 'WD:expired' in _texts(b.run(2 * TIMEOUT_STEPS))
        b.dev.reset()
        b.run(int(0.08 * LOOP_HZ))  # the boot (7.3 s x 0.01)
        s = b.dev.summary()
        assert not s['booting'] and s['enabled'] == 1 and s['watchdog_tripped'] is False
        # init() enabled the motor at target 0: nothing feeds it, so it trips a timeout later
        assert 'WD:expired' in _texts(b.run(TIMEOUT_STEPS + 10))
        assert b.dev.summary()['enabled'] == 0
    finally:
        b.close()
