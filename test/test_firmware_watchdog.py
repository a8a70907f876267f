# SPDX-FileCopyrightText: 2026 nt_event_control maintainers
# SPDX-License-Identifier: Apache-2.0

"""
The sketch's command watchdog on the real Arduino-FOC v2.4.0 firmware (host build).

Raw Commander lines over the pty, as the bridge writes them: the board is configured and
enabled, fed, then left alone.  What is judged is the board's own account (the lines it
printed, its ``ME``/``WS`` replies, the host board's summary of the motor object and the
driver), never a time.
"""

import os
import time

from bridge_helpers import at_loop_priority  # noqa: F401 (autouse fixture)
from bridge_helpers import wait_for
from firmware_board import start_real_board
import pytest
import serial


pytestmark = pytest.mark.realtime

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
PARAMS = os.path.join(ROOT, 'config', 'simplefoc.yaml')
BOOT_S = 20.0  # liveness bound of the firmware's boot (7.3 s of its own delays)
# the sketch's watchdog built with 1 s instead of its 100 ms: this process feeds it from Python
# on a loaded machine, and its mechanics are the same (the bridge's keep-alive is the bridge's)
TIMEOUT_MS = 1000
CONFIGURE = ['@3', 'ME0', 'MC0', 'MT0', 'M0', 'MWT1', 'MMS0101010', 'MM#3', 'MMD10']


class Board:
    """The real-firmware board and a pyserial port on its pty, with a line reader."""

    def __init__(self, tmp_path):
        self.path, self.proc = start_real_board(
            str(tmp_path / 'ttyACM0'),
            PARAMS,
            overrides={'initial_speed_rpm': 0.0},
            log_path=str(tmp_path / 'wire.jsonl'),
            watchdog_timeout_ms=TIMEOUT_MS,
        )
        self.ser = serial.Serial(str(tmp_path / 'ttyACM0'), 921600, timeout=0)
        self.lines = []
        self._rest = b''

    def read(self):
        data = self._rest + self.ser.read(65536)
        *done, self._rest = data.split(b'\n')
        self.lines += [d.rstrip(b'\r').decode('latin-1') for d in done]
        return self.lines

    def ask(self, line, reply_prefix):
        """Write ``line``; return the first reply line starting with ``reply_prefix``."""
        n = len(self.read())
        self.ser.write(line.encode() + b'\n')
        found = []

        def answered():
            found[:] = [x for x in self.read()[n:] if x.startswith(reply_prefix)]
            return bool(found)

        assert wait_for(answered, 5.0), (line, self.lines[n:][-5:])
        return found[0]

    def summary(self):
        import json

        self.proc.stdin.write('summary\n')
        self.proc.stdin.flush()
        return json.loads(self.proc.stdout.readline())

    def close(self):
        self.ser.close()
        try:
            self.proc.communicate('quit\n', timeout=30)
        finally:
            if self.proc.poll() is None:
                self.proc.kill()
                self.proc.wait(30)


@pytest.fixture
def board(tmp_path):
    b = Board(tmp_path)
    yield b
    b.close()


def _samples_after(lines, start):
    """Return the monitoring lines (voltage_q, current_q, velocity) from index ``start`` on."""
    out = []
    for text in lines[start:]:
        parts = text.split('\t')
        if len(parts) == 3:
            out.append(tuple(float(p) for p in parts))
    return out


def test_the_real_firmware_watchdog_disables_the_motor_and_a_target_does_not_enable_it(board):
    # boot: motor.init() enables the motor, nobody feeds the watchdog: it trips at once
    assert wait_for(lambda: 'MOT:Ready.' in board.read(), BOOT_S)
    assert wait_for(lambda: 'WD:expired' in board.read(), 10.0)
    for line in CONFIGURE:
        board.ask(line, line[:2] if line[0] == 'M' else line[0])
    assert board.ask('WT', 'WT') == f'WT{TIMEOUT_MS}'
    assert board.ask('WS', 'WS') == 'WS1'  # tripped at boot, no ME1 since
    assert board.ask('ME1', 'ME') == 'ME1'
    assert board.ask('WS', 'WS') == 'WS0'  # ME1 cleared it
    assert board.ask('M2', 'M2') == 'M2.000'
    # fed every 20 ms (well inside the timeout): driven, no trip
    fed_from = len(board.read())
    for _ in range(25):
        board.ser.write(b'W\n')
        time.sleep(0.02)
        board.read()
    s = board.summary()
    assert s['enabled'] == 1 and s['target'] == 2.0 and s['drive'] == 'on'
    assert 'WD:expired' not in board.read()[fed_from:]
    # each keep-alive answered by exactly the line "W" (the Commander's echo of the letter)
    # (unless the pty's buffer overflowed while this process did not read: counted, dropped)
    assert wait_for(lambda: board.read()[fed_from:].count('W') == 25, 5.0) or (
        board.summary()['tx_dropped_bytes'] > 0
    )
    assert any(v == 2.0 for v, _, _ in _samples_after(board.lines, fed_from))
    # the host stops sending: the board trips by itself
    quiet_from = len(board.read())
    assert wait_for(lambda: 'WD:expired' in board.read()[quiet_from:], 10.0)
    trip = board.lines.index('WD:expired', quiet_from)
    n = len(board.read())
    assert wait_for(lambda: len(_samples_after(board.read(), n)) > 50, 5.0)
    after = _samples_after(board.lines, trip + 1)
    assert after and all(v == 0.0 for v, _, _ in after)  # monitored voltage 0 from the trip on
    s = board.summary()
    assert s['enabled'] == 0 and s['target'] == 0.0 and s['watchdog_tripped'] == 1
    assert s['drive'] == 'coasting' and s['applied_voltage_v'] == 0.0  # enable pin low
    assert board.lines.count('WD:expired') == 2  # once at boot, once now
    # a target line feeds the watchdog but does not enable the motor
    assert board.ask('M3', 'M3') == 'M3.000'
    assert board.ask('ME', 'ME') == 'ME0'
    assert board.ask('WS', 'WS') == 'WS1'
    s = board.summary()
    assert s['enabled'] == 0 and s['drive'] == 'coasting'
    # only an explicit ME1 enables it again, and clears the flag
    assert board.ask('ME1', 'ME') == 'ME1'
    assert board.ask('WS', 'WS') == 'WS0'
    assert board.summary()['enabled'] == 1
