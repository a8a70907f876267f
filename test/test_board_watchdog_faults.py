# SPDX-FileCopyrightText: 2026 nt_event_control maintainers
# SPDX-License-Identifier: Apache-2.0

"""
The host stops, the board stops by itself: each host-side fault once, what happened (no times).

The bridge's serial side runs as a process of its own (``test/link_process.py``) and is
SIGSTOPped, SIGKILLed, held with the interpreter lock in a C call, or its cable is pulled
(``test/watchdog_faults.py``).  Asserted: the board's own watchdog disabled the motor (enable
low, target 0, no volts applied), and once the bridge runs again it reports the stop as a
latched fault naming the watchdog, publishes nothing as if the motor were driven, and nothing
enables the motor again.  The times are ``bench/bench_watchdog_faults.py``'s.  The real board
is the Arduino-FOC 2.4.0 firmware's host build (:mod:`firmware_board`), one boot for the four
faults (2 s, the sketch with its alignment known); it is skipped, with the reason, without the
vendor tarballs or a C++ compiler.
"""

import pytest
import watchdog_faults as W


pytestmark = pytest.mark.realtime  # the simulated board's 2 kHz loop, as test_simplefoc_firmware
# widened as the other tests' timeouts are (the bench keeps the sketch's 100 ms): on this shared
# host even a SCHED_FIFO bridge process wrote nothing for up to 110 ms now and then
TIMEOUT_MS = 300
FAULT_S = 0.8  # longer than it: the board must trip


@pytest.fixture(scope='module', params=['simulated', 'real'])
def board(request, tmp_path_factory):
    if request.param == 'real':
        why = W.real_board_unavailable()
        if why:
            pytest.skip(why)
    b = W.start_board(request.param, str(tmp_path_factory.mktemp(request.param)), TIMEOUT_MS)
    yield b
    b.stop()


@pytest.mark.parametrize('fault', W.FAULTS)
def test_the_board_stops_by_itself_and_the_bridge_never_drives_it_again(board, fault):
    r = W.fault_trial(board, fault, FAULT_S)
    assert not r['tripped_before_fault'], r  # the host itself stalled past the timeout first
    assert r['tripped'], r  # before: the board kept its 1.5 V
    after = r['board_after']
    assert after['enabled'] == 0 and after['target'] == 0.0 and after['drive'] == 'coasting'
    assert after['applied_voltage_v'] == 0.0
    assert r['board_end']['enabled'] == 0 and r['enables_after'] == 0, r  # never re-enabled
    if fault == 'sigkill':
        return  # nobody left to report it: the next bridge configures afresh
    assert r['reported'], r
    bridge = r['bridge']
    assert bridge['state'] == 'fault' and bridge['watchdog_trips'] == 1, bridge
    assert "the board's watchdog disabled the motor" in bridge['fault_reason'], bridge
    assert bridge['driven_in_fault'] == 0, bridge  # u_q 0 from the board's stop on
