# SPDX-FileCopyrightText: 2026 nt_event_control maintainers
# SPDX-License-Identifier: Apache-2.0

"""
The simulated SimpleFOC board through a real pty and pyserial.

The board is nt_event_control.simplefoc.sim_device.  No ROS.  Most tests step the board by hand
(:class:`Bench`: ``run_steps``, no wall clock), so what they assert is on the board's own
timeline: counts of loop periods and lines, whatever the machine's load.  The process-form tests
run the board on its clock and wait for counts, never for a time.
"""

import json
import math
import os
import re
import signal
import subprocess
import sys
import time

from nt_event_control.simplefoc.protocol import CommanderConfig
from nt_event_control.simplefoc.protocol import DroppedLine
from nt_event_control.simplefoc.sim.motor import LowPassFilter
from nt_event_control.simplefoc.sim.sketch import FIRMWARE_DEFAULTS
from nt_event_control.simplefoc.sim.sketch import README_SKETCH
from nt_event_control.simplefoc.sim_device import main
from nt_event_control.simplefoc.sim_device import SimulatedSimpleFOC
import pytest
import serial


# the README sketch without its command watchdog: these tests step the board by hand and do not
# feed it (the watchdog's own tests: test/test_board_watchdog.py)
SKETCH = README_SKETCH.with_values(watchdog_timeout_ms=None)


ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
PARAMS = os.path.join(ROOT, 'config', 'simplefoc.yaml')
BUS_V = 24.0
CFG = CommanderConfig(voltage_limit_v=BUS_V / math.sqrt(3.0))
KT = 4.0 * 0.0064  # n_p psi_f of config/simplefoc.yaml
R_S, B = 0.36, 2.637e-6
PERIODS_PER_S = 20000  # the board's loop rate
WAIT_S = 20.0  # liveness bound for what must come (never the verdict)


def steady_speed(u_q):
    """Omega at rest of the voltage-driven PMSM: kt u / (kt^2 + R B)."""
    return KT * u_q / (KT * KT + R_S * B)


def is_monitor(line):
    """Match monitoring lines of two or more variables: numbers separated by tabs."""
    return '\t' in line


class Bench:
    """
    A board stepped by hand and a pyserial client on its pty.

    :meth:`send` waits until the board has read every byte; :meth:`run` runs loop periods and
    waits until the client has every byte the board wrote: nothing depends on timing.
    """

    def __init__(self, tmp_path, sketch=SKETCH, name='ttySFOC', **overrides):
        overrides.setdefault('initial_speed_rpm', 0.0)
        self.dev = SimulatedSimpleFOC(
            PARAMS,
            str(tmp_path / name),
            overrides=overrides,
            log_path=str(tmp_path / 'wire.jsonl'),
            sketch=sketch,
        )
        self.dev.plug()
        self.ser = serial.Serial(self.dev.link, 115200, timeout=0)
        self.dev.run_steps(0)  # take notice of the open (reset_on_open)
        self.buf = b''
        self.rx_seen = 0

    def close(self):
        self.ser.close()
        self.dev.stop()

    def send(self, text):
        data = text if isinstance(text, bytes) else (text + '\n').encode('ascii')
        self.ser.write(data)
        want = self.dev.port.rx_bytes + len(data)
        end = time.monotonic() + WAIT_S
        while self.dev.port.rx_bytes < want and time.monotonic() < end:
            with self.dev._lock:
                self.dev._read_input()
        assert self.dev.port.rx_bytes == want

    def run(self, periods=0):
        """Run loop periods in chunks small enough for the pty buffer; return the lines."""
        dropped = self.dev.summary()['tx_dropped_lines']
        while True:
            n = min(periods, self.CHUNK)
            self.dev.run_steps(n)
            self._drain()
            periods -= n
            if periods <= 0:
                break
        assert self.dev.summary()['tx_dropped_lines'] == dropped
        *lines, self.buf = self.buf.split(b'\n')
        return [ln.rstrip(b'\r').decode('latin-1') for ln in lines]

    CHUNK = 200  # loop periods between two reads of the client (20 lines at MMD10)

    def _drain(self):
        want = self.dev.port.tx_bytes
        end = time.monotonic() + WAIT_S
        while self.rx_seen < want and time.monotonic() < end:
            chunk = self.ser.read(65536)
            self.rx_seen += len(chunk)
            self.buf += chunk
        assert self.rx_seen == want, (self.rx_seen, want)

    def cmd(self, text, periods=1):
        """Send one command, run; return the lines that are not monitoring lines."""
        self.send(text)
        return [ln for ln in self.run(periods) if not is_monitor(ln)]

    def reply(self, text):
        got = self.cmd(text)
        assert len(got) == 1, (text, got)
        return got[0]

    def monitor(self, periods):
        return [CFG.parse_monitor(ln) for ln in self.run(periods) if is_monitor(ln)]

    def configure(self):
        for line, expected in CFG.setup_sequence():
            got = self.reply(line)
            assert re.fullmatch(expected, got), (line, expected, got)
            assert CFG.check_reply(line, got) is None


@pytest.fixture
def bench(tmp_path):
    b = Bench(tmp_path)
    yield b
    b.close()


# ---- Commander ---------------------------------------------------------------------------------
def test_firmware_defaults_power_up_human_replies_then_machine_readable_setup(tmp_path):
    b = Bench(tmp_path, FIRMWARE_DEFAULTS)
    try:
        # power-up defaults, in the firmware's user-friendly mode
        assert b.reply('ME') == 'Status: 1'  # enabled at power-up (init() enables)
        assert b.reply('MC') == 'Motion:vel'  # velocity mode: a bridge must set torque
        assert b.reply('MT') == 'Torque: volt'
        assert b.reply('MMS') == 'Monitor | 1100011'  # target, voltage_q, velocity, angle
        assert b.reply('MMD') == 'Monitor | downsample: 100'
        assert b.reply('MVF') == 'PID vel| Tf: 0.005'
        assert b.reply('MQF') == 'PID curr q| Tf: 0.005'
        assert b.reply('MLU') == 'Limits| volt: 12.000'  # DEF_POWER_SUPPLY
        assert b.reply('MWT') == 'PWM Mod | type: SinePWM'
        # isSentinel warns of a '\r' each time it sees one: 3 times for this line
        assert b.cmd(b'ME\r') == ['Warn: \\r detected! '] * 3 + ['Status: 1']
        assert b.reply('M2.5') == 'Target: 2.500'
        assert b.reply('@1') == 'on!'  # on_request: values only
        assert b.reply('M-1.25') == '-1.250'
        assert b.reply('MC') == 'vel'
        # machine-readable: exactly the replies the bridge expects, prefixed by the command letters
        replies = []
        for line, expected in CFG.setup_sequence():
            got = b.reply(line)
            replies.append(got)
            assert re.fullmatch(expected, got), (line, expected, got)
        assert replies == [
            '@machine',
            'ME0',
            'MCtorque',
            'MTvolt',
            'M0.000',
            'MWTSVPWM',
            'MLU12.000',
            '#6',
            'MVF0.000001',
            'MQF0.000001',
            '#3',
            'MM3',
            'MMS0101010',
            'MMD10',
        ]
        # the firmware's 12 V limit is refused against a 24 V bus
        assert 'voltage limit' in CFG.check_reply(b'MLU\n', 'MLU12.000')
        assert b.reply(b'MMD10\r') == 'MMD10'  # '\r' ends a line too (no warning here)
        assert b.reply('M') == 'M0.000'  # target query
        assert b.reply('MMG0') == 'MMG0.000'
    finally:
        b.close()


def test_readme_sketch_power_up_is_torque_voltage_svpwm_limited_and_silent(bench):
    assert bench.reply('MC') == 'Motion:torque'
    assert bench.reply('MT') == 'Torque: volt'
    assert bench.reply('MMD') == 'Monitor | downsample: 0'  # no monitoring until MMD
    assert bench.reply('MLU') == 'Limits| volt: 13.856'  # 24 V / sqrt(3)
    assert bench.reply('MWT') == 'PWM Mod | type: SVPWM'
    assert bench.run(20000) == []  # one second of loop: not a line
    assert bench.dev.summary()['monitor_lines_sent'] == 0


def test_monitoring_one_line_per_downsample_calls_in_the_bridge_format(bench):
    bench.configure()
    bench.run(100)
    s0 = bench.dev.summary()
    lines = bench.run(20000)
    s1 = bench.dev.summary()
    assert s1['steps'] - s0['steps'] == 20000
    assert s1['monitor_lines_sent'] - s0['monitor_lines_sent'] == 2000  # one per 10 periods
    assert len(lines) == 2000 and all(is_monitor(ln) for ln in lines)
    for ln in lines:
        assert re.fullmatch(r'-?\d+\.\d{3}(\t-?\d+\.\d{3}){2}', ln), ln  # Vq, Cq [mA], vel
        s = CFG.parse_monitor(ln)  # raises DroppedLine if not
        assert s.voltage_q_v == 0.0 and abs(s.velocity_rad_s) < 3.0 and abs(s.current_q_a) < 0.5
    with pytest.raises(DroppedLine):
        CFG.parse_monitor('M0.000')


@pytest.mark.parametrize('version, every', [('2.3.2', 11), ('2.3.3', 10), ('2.4.0', 10)])
def test_monitor_prints_every_downsample_calls_and_one_more_before_2_3_3(tmp_path, version, every):
    """FOCMotor::monitor: ``monitor_cnt++ < monitor_downsample`` before v2.3.3 (11 at MMD10)."""
    b = Bench(tmp_path, SKETCH.with_values(firmware_version=version))
    try:
        assert b.reply('MMD10') == 'Monitor | downsample: 10'
        lines = b.run(11 * 10 * 100)
        assert len(lines) == 11 * 10 * 100 // every
    finally:
        b.close()


def test_a_free_running_loop_gives_fewer_lines_than_loop_rate_over_downsample(tmp_path):
    """An iteration that prints takes one more period: 11 periods per line at MMD10."""
    b = Bench(tmp_path, SKETCH.with_values(pacing='free'))
    try:
        b.cmd('MMD10')
        b.run(1)
        assert len(b.run(11000)) == 1000  # 1818 lines/s at a 20 kHz loop, not 2000
    finally:
        b.close()


def test_torque_mode_speed_rises_and_a_disabled_motor_coasts_with_a_stale_voltage_q(bench):
    bench.configure()  # disabled, target 0
    still = bench.monitor(4000)
    assert len(still) == 400
    assert all(abs(s.velocity_rad_s) < 3.0 and s.voltage_q_v == 0.0 for s in still)
    assert bench.reply('M2') == 'M2.000'  # target set, motor still disabled
    assert all(abs(s.velocity_rad_s) < 3.0 and s.voltage_q_v == 0.0 for s in bench.monitor(4000))
    assert bench.reply('ME1') == 'ME1'
    run = bench.monitor(20000)  # 1 s
    assert all(s.voltage_q_v == 2.0 for s in run)
    end = [s.velocity_rad_s for s in run[-50:]]
    assert sum(end) / len(end) == pytest.approx(steady_speed(2.0), rel=0.02)
    assert bench.reply('ME0') == 'ME0'
    off = bench.monitor(2000)  # 0.1 s after the disable
    # FOCMotor: loopFOC does not run while disabled, so voltage.q keeps its last value
    assert all(s.voltage_q_v == 2.0 for s in off)
    s = bench.dev.summary()
    assert s['enabled'] == 0 and s['voltage_q_v'] == 2.0 and s['drive'] == 'coasting'
    # the phases float: no current, the speed decays at the mechanical time constant J/B (2.7 s)
    assert all(abs(x.current_q_a) < 0.3 for x in off[20:])
    assert off[-1].velocity_rad_s > 0.9 * steady_speed(2.0)


def test_a_driver_without_enable_pin_shorts_the_windings_when_disabled(tmp_path):
    b = Bench(tmp_path, SKETCH.with_values(driver_enable_pin=False))
    try:
        b.configure()
        b.cmd('ME1')
        b.cmd('M2')
        b.run(20000)
        b.cmd('ME0')
        assert b.dev.summary()['drive'] == 'shorted'
        off = b.monitor(2000)  # braking time constant J R / kt^2 = 3.9 ms
        assert abs(off[-1].velocity_rad_s) < 0.05 * steady_speed(2.0)
    finally:
        b.close()


def test_without_a_current_sense_current_q_is_exactly_zero(tmp_path):
    b = Bench(tmp_path, SKETCH.with_values(current_sense=False))
    try:
        b.configure()
        b.cmd('ME1')
        b.cmd('M3')
        lines = [ln for ln in b.run(40) if is_monitor(ln)]
        assert b.dev.plant.i_q > 1.0  # the motor accelerates on 3 V: several amperes
        lines += [ln for ln in b.run(4000) if is_monitor(ln)]
        assert len(lines) == 404 and all(ln.split('\t')[1] == '0.000' for ln in lines)
    finally:
        b.close()
    with_sense = Bench(tmp_path, name='ttyB')
    try:
        with_sense.configure()
        assert not any(s.current_q_a == 0.0 for s in with_sense.monitor(4000))  # sensor noise
    finally:
        with_sense.close()


@pytest.mark.parametrize(
    'sketch, target, volts, voltage_q',
    [
        (SKETCH, 3.0, 3.0, 3.0),
        (SKETCH, 20.0, 24.0 / math.sqrt(3.0), 13.856),  # motor.voltage_limit
        # 12 V declared on a 24 V bus: the duty is computed on 12 V, so the motor gets 2x
        (SKETCH.with_values(voltage_power_supply_v=12.0), 3.0, 6.0, 3.0),
        # the firmware's defaults: 12 V limit, sine PWM linear to 6 (of 12 declared) -> 12 V
        (FIRMWARE_DEFAULTS.with_values(controller_torque_voltage=True), 20.0, 12.0, 12.0),
    ],
)
def test_the_volts_applied_follow_supply_limit_and_modulation(
    tmp_path, sketch, target, volts, voltage_q
):
    b = Bench(tmp_path, sketch)
    try:
        b.cmd('@3')
        b.cmd('ME1')
        b.cmd(f'M{target}')
        b.run(40000)  # 2 s: steady state
        s = b.dev.summary()
        assert s['voltage_q_v'] == pytest.approx(voltage_q, abs=1e-3)
        assert s['applied_voltage_v'] == pytest.approx(volts, rel=1e-6)
        assert s['speed_rad_s'] == pytest.approx(steady_speed(volts), rel=0.01)
    finally:
        b.close()


def test_the_lowpass_filter_turns_nan_for_good_with_tf_0_and_two_calls_in_one_microsecond():
    """lowpass_filter.cpp: alpha = Tf / (Tf + dt) = 0 / 0."""
    lpf = LowPassFilter(0.0)
    assert lpf(1.0, 1_000_000) == 1.0  # a first gap > 0.3 s resets to the input
    assert lpf(2.0, 1_000_050) == 2.0  # Tf 0: no filtering
    assert math.isnan(lpf(2.0, 1_000_050))  # the same microsecond: 0 / 0
    assert math.isnan(lpf(3.0, 1_000_100)) and math.isnan(lpf(3.0, 1_000_150))  # for good
    lpf = LowPassFilter(1e-6)
    lpf(1.0, 1_000_000)
    assert lpf(2.0, 1_000_050) == pytest.approx(2.0 - 1.0 / 51.0)  # alpha = 1/51
    y = lpf(5.0, 1_000_050)
    assert y == pytest.approx(2.0 - 1.0 / 51.0)  # dt = 0: alpha = 1, the last value holds


@pytest.mark.parametrize('tf, finite', [('0', False), ('0.000001', True)])
def test_a_sketch_that_reads_the_velocity_too_gets_nan_with_tf_0(tmp_path, tf, finite):
    b = Bench(tmp_path, SKETCH.with_values(extra_velocity_read=True))
    try:
        b.cmd('MVF' + tf)
        b.cmd('MMD10')
        b.cmd('MMS0000010')  # velocity only
        lines = b.run(2000)[1:]
        assert len(lines) == 199
        assert all(math.isfinite(float(v)) for v in lines) == finite
        assert all(v == 'nan' for v in lines) != finite
    finally:
        b.close()


# ---- reset, boot ---------------------------------------------------------------------------
BOOT_MESSAGES = [
    'MOT:Monitor enabled!',
    'MOT:Init',
    'MOT:Enable driver.',
    'MOT:Align sensor.',
    'MOT:sensor dir: CW',
    'MOT:PP check: OK!',
    'Skip dir calib.',  # FOCMotor.cpp prints it unprefixed here too (its macro's else)
    'MOT:Zero elec. angle: 2.35',
    'MOT:Align current sense.',
    'MOT:Success: 1',
    'MOT:Ready.',
]


def test_a_reset_with_the_port_open_boots_silently_and_keeps_what_fits_the_uart_ring(bench):
    bench.configure()
    bench.cmd('ME1')
    bench.cmd('M2')
    bench.run(2000)
    bench.dev.reset()
    assert bench.dev.summary()['booting']
    bench.send(b'ME\n' * 30)  # 90 bytes while loop() does not run: 64 fit
    boot_periods = int(7.324 * PERIODS_PER_S)  # the firmware's delays: 7.324 s
    assert bench.run(boot_periods - 1) == BOOT_MESSAGES[:-2]
    assert bench.dev.summary()['booting']
    out = bench.run(1 + Bench.CHUNK)  # the boot ends; loop() reads the ring
    # after the boot: user-friendly replies again, one per complete line the ring kept
    assert out == BOOT_MESSAGES[-2:] + ['Status: 1'] * 21
    s = bench.dev.summary()
    assert s['rx_overflow_bytes'] == 90 - 64 and s['resets'] == 1 and not s['booting']
    assert s['verbose'] == 2 and s['target'] == 0.0 and s['monitor_downsample'] == 0
    assert bench.run(20000) == []  # the README sketch has monitoring off after a boot


def test_boot_messages_and_time_without_a_current_sense_or_alignment(tmp_path):
    sketch = SKETCH.with_values(current_sense=False, align_sensor=False, firmware_version='2.3.5')
    b = Bench(tmp_path, sketch)
    try:
        b.dev.reset()
        assert b.run(PERIODS_PER_S // 2 - 1) == ['MOT: Monitor enabled!', 'MOT: Init']
        assert b.run(PERIODS_PER_S // 2) == ['MOT: Enable driver.']
        assert b.dev.summary()['booting']  # init() alone blocks 1.0 s, the rest is skipped
        assert b.run(1) == [
            'MOT: Align sensor.',
            'MOT: Skip dir calib.',
            'MOT: Skip offset calib.',
            'MOT: No current sense.',
            'MOT: Ready.',
        ]
        assert not b.dev.summary()['booting']
    finally:
        b.close()


def test_opening_the_port_resets_a_board_with_auto_reset(tmp_path):
    b = Bench(tmp_path, SKETCH.with_values(reset_on_open=True, boot_time_scale=0.01))
    try:
        assert b.dev.summary()['resets'] == 1 and b.dev.summary()['opens'] == 1
        b.ser.close()
        b.ser = serial.Serial(b.dev.link, 115200, timeout=0)
        b.run(0)
        assert b.dev.summary()['resets'] == 2
    finally:
        b.close()


def test_a_driver_fault_cuts_the_current_while_the_firmware_stays_enabled(bench):
    bench.configure()
    bench.cmd('ME1')
    bench.cmd('M3')
    bench.run(20000)
    bench.dev.driver_fault()
    after = bench.monitor(2000)
    s = bench.dev.summary()
    assert s['enabled'] == 1 and s['voltage_q_v'] == 3.0 and s['drive'] == 'coasting'
    assert all(x.voltage_q_v == 3.0 for x in after)  # the firmware does not know
    assert all(abs(x.current_q_a) < 0.3 for x in after[20:])


# ---- Commander details ------------------------------------------------------------------------
def test_verbose_nothing_gives_no_replies(bench):
    assert bench.reply('@3') == '@machine'
    assert bench.cmd('@0') == []
    # nothing comes back for any of these; the next reply is the one to @3
    assert bench.cmd('ME1\nM1\nMX\nMMG5\nMC0\n@0\nM') == []
    assert bench.dev.summary()['verbose'] == 0 and bench.dev.summary()['target'] == 1.0
    assert bench.reply('@3') == '@machine'


def test_unknown_commands_and_long_lines(bench):
    assert bench.reply('@3') == '@machine'
    assert bench.cmd('X1\nMX') == ['MXerr']  # an unregistered id: no reply at all
    assert bench.reply('MVP1') == 'MVPerr'  # PID gains are not modelled
    assert bench.reply('MMX') == 'MMXerr'
    assert bench.reply('MMG9') == 'MMGerr'
    assert bench.reply('@1') == 'on!'
    assert bench.reply('MX') == 'err'
    assert bench.dev.summary()['errors_replied'] == 5
    assert bench.reply('@3') == '@machine'
    # the Commander's 20-byte buffer: a 19-character body runs, a 20-character one is lost
    assert bench.reply('M1.5' + '0' * 15) == 'M1.500'
    assert bench.cmd('M2.5' + '0' * 16 + '\nM') == ['M1.500']
    assert bench.dev.summary()['lines_overrun'] == 1
    assert bench.reply('MMS1') == 'MMS1000000' and bench.reply('MMC') == 'MMCclear'
    assert bench.reply('MMS') == 'MMS0000000'
    # no type 7: the firmware's switch prints nothing, not even a line end, after its 'MWT'
    assert bench.cmd('MWT7') == []
    assert bench.reply('MLU12') == 'MWTMLU12.000'  # no clamp to the driver's limit either
    assert bench.reply('MWT1') == 'MWTSVPWM'


def test_targets_received_and_wire_log(bench, tmp_path):
    bench.configure()  # one target line: M0.000
    targets = ['M1', 'M-0.5', 'M+2.25', 'M0.001', 'M3']
    for t in targets:
        assert bench.reply(t).startswith('M')
        assert bench.reply('M') is not None  # a query is not a target
    s = bench.dev.summary()
    assert s['targets_received'] == len(targets) + 1
    assert s['targets_received_by_session'] == {'1': len(targets) + 1}
    assert s['target'] == 3.0
    texts = [text for _, session, text in bench.dev.wire_log]
    assert texts[: len(CFG.setup_sequence())] == [
        c.decode().strip() for c, _ in CFG.setup_sequence()
    ]
    n_targets = len(targets)
    assert [t for t in texts if t not in ('M',)][-n_targets:] == targets
    assert s['lines_received'] == len(texts) == len(CFG.setup_sequence()) + 2 * len(targets)
    with open(tmp_path / 'wire.jsonl', encoding='utf-8') as fh:
        records = [json.loads(r) for r in fh]
    assert [r['rx'] for r in records if 'rx' in r] == texts
    assert records[0]['event'] == 'plugged' and all(r['session'] == 1 for r in records)
    steps = [r['step'] for r in records if 'rx' in r]  # the loop period each line ran in
    assert steps == sorted(steps) and steps[-1] == bench.dev.steps - 1


def test_unplug_hangs_up_and_plug_starts_session_2(bench):
    bench.configure()
    assert bench.reply('ME1') == 'ME1' and bench.reply('M2') == 'M2.000'
    assert bench.reply('MMD7') == 'MMD7'
    bench.dev.unplug()
    assert not os.path.lexists(bench.dev.link)
    with pytest.raises(serial.SerialException):
        end = time.monotonic() + WAIT_S
        while time.monotonic() < end:
            bench.ser.read(100)  # EOF/EIO -> SerialException
    bench.ser.close()
    steps = bench.dev.steps
    bench.dev.run_steps(40000)  # no watchdog: it keeps running on 2 V
    assert bench.dev.steps - steps == 40000
    assert bench.dev.summary()['tx_dropped_lines'] > 0
    path = bench.dev.plug()
    assert os.path.realpath(bench.dev.link) == path and bench.dev.session == 2
    bench.ser = serial.Serial(bench.dev.link, 115200, timeout=0)
    bench.rx_seen, bench.buf = bench.dev.port.tx_bytes, b''
    bench.ser.reset_input_buffer()
    assert bench.cmd('@3') == ['@machine']
    assert bench.reply('MMD') == 'MMD7'  # the board kept its state
    assert abs(bench.dev.summary()['speed_rad_s'] - steady_speed(2.0)) < 3.0  # still on 2 V
    assert bench.cmd('MMD0')[-1] == 'MMD0'
    assert bench.reply('M1') == 'M1.000'
    assert bench.dev.summary()['targets_received_by_session'] == {'1': 2, '2': 1}


# ---- the process form (its own clock) --------------------------------------------------------
def _start_process(tmp_path, *extra):
    link = str(tmp_path / 'ttySFOC')
    proc = subprocess.Popen(
        [
            sys.executable,
            '-m',
            'nt_event_control.simplefoc.sim_device',
            '--params-file',
            PARAMS,
            '--link',
            link,
            *extra,
        ],
        cwd=ROOT,
        stdin=subprocess.PIPE,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    first = proc.stdout.readline().split()
    assert first[0] == 'plugged' and first[1].startswith('/dev/'), first
    assert os.path.realpath(link) == first[1]
    return proc, link


class Client:
    """Complete lines from a port, waiting for what must come (bounded by WAIT_S)."""

    def __init__(self, link):
        self.ser = serial.Serial(link, 115200, timeout=0.05)
        self.ser.reset_input_buffer()
        self.buf = b''

    def reply(self, command):
        """Send one command; return the first line that is not a monitoring line."""
        self.ser.write((command + '\n').encode('ascii'))
        end = time.monotonic() + WAIT_S
        while time.monotonic() < end:
            self.buf += self.ser.read(max(1, self.ser.in_waiting))
            while b'\n' in self.buf:
                line, self.buf = self.buf.split(b'\n', 1)
                text = line.rstrip(b'\r').decode('latin-1')
                if text and not is_monitor(text):
                    return text
        return None


def _control(proc, word, answer):
    proc.stdin.write(word + '\n')
    proc.stdin.flush()
    line = proc.stdout.readline()
    assert line.startswith(answer), line
    return line


def test_started_in_the_background_the_board_runs_until_a_stop_signal(tmp_path):
    """
    On /dev/null as stdin (``simplefoc_sim ... &`` in a script) no end of file quits it.

    It answers on its port, and SIGINT ends it with exit 0 and its summary as the last line.
    """
    link = str(tmp_path / 'ttySFOC')
    proc = subprocess.Popen(
        [sys.executable, '-m', 'nt_event_control.simplefoc.sim_device', '--params-file', PARAMS,
         '--link', link, '--sketch', 'boot_time_scale=0.01'],  # fmt: skip
        cwd=ROOT,
        stdin=subprocess.DEVNULL,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        assert proc.stdout.readline().startswith('plugged ')
        c = Client(link)
        line, expected = CFG.setup_sequence()[0]
        got = c.reply(line.decode().strip())  # an answer comes: still running after EOF
        assert got is not None and re.fullmatch(expected, got), (line, expected, got)
        assert proc.poll() is None
        c.ser.close()
        proc.send_signal(signal.SIGINT)
        out, err = proc.communicate(timeout=WAIT_S)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert proc.returncode == 0, err
    assert json.loads(out.strip().splitlines()[-1])['lines_received'] >= 1


def test_process_plug_unplug_reset_quit(tmp_path):
    log = tmp_path / 'wire.jsonl'
    proc, link = _start_process(
        tmp_path,
        '--log',
        str(log),
        '--set',
        'initial_speed_rpm=0.0',
        '--sketch',
        'boot_time_scale=0.01',
    )
    try:
        c = Client(link)
        for line, expected in CFG.setup_sequence():
            got = c.reply(line.decode().strip())
            assert got is not None and re.fullmatch(expected, got), (line, expected, got)
        assert c.reply('ME1') == 'ME1'
        assert c.reply('M1.5') == 'M1.500'
        assert c.reply('M-1') == 'M-1.000'
        _control(proc, 'unplug', 'unplugged')
        assert not os.path.lexists(link)
        c.ser.close()
        again = _control(proc, 'plug', 'plugged').split()
        assert os.path.realpath(link) == again[1]
        c = Client(link)
        assert c.reply('@3') == '@machine' and c.reply('M0.5') == 'M0.500'
        _control(proc, 'reset', 'ok reset')
        assert c.reply('ME') == 'MOT:Monitor enabled!'  # the boot messages come first
        _control(proc, 'fault', 'ok fault')
        proc.stdin.write('quit\n')
        proc.stdin.flush()
        out, err = proc.communicate(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert proc.returncode == 0, err
    summary = json.loads(out.strip().splitlines()[-1])
    assert summary['session'] == 2 and not summary['plugged']
    assert summary['targets_received'] == 4  # M0.000, M1.5, M-1 | M0.5
    assert summary['targets_received_by_session'] == {'1': 3, '2': 1}
    assert summary['resets'] == 1 and summary['driver_fault'] and summary['error'] is None
    records = [json.loads(r) for r in log.read_text().splitlines()]
    before_reset = records[: [r.get('event') for r in records].index('reset')]
    assert [(r['session'], r['rx']) for r in before_reset if 'rx' in r][-3:] == [
        (1, 'M-1'),
        (2, '@3'),
        (2, 'M0.5'),
    ]
    assert [r['event'] for r in records if 'event' in r] == [
        'plugged',
        'unplugged',
        'plugged',
        'reset',
        'fault',
        'unplugged',
    ]
    assert not os.path.lexists(link)


def test_process_sigterm_prints_summary(tmp_path):
    proc, link = _start_process(tmp_path)
    try:
        assert Client(link).reply('M1') == 'Target: 1.000'
        proc.send_signal(signal.SIGTERM)
        out, err = proc.communicate(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert proc.returncode == 0, err
    summary = json.loads(out.strip().splitlines()[-1])
    # how many loop periods ran depends on when SIGTERM lands after the reply (a clean-clone run
    # saw 0), so the summary's step count is only required to be there
    assert summary['targets_received'] == 1 and isinstance(summary['steps'], int)
    assert not os.path.lexists(link)


def test_bad_loop_rate_exits_2_naming_it(tmp_path):
    proc = subprocess.run(
        [
            sys.executable,
            '-m',
            'nt_event_control.simplefoc.sim_device',
            '--params-file',
            PARAMS,
            '--link',
            str(tmp_path / 'l'),
            '--loop-rate-hz',
            '0',
        ],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert proc.returncode == 2
    assert proc.stderr.count('\n') == 1 and proc.stderr.startswith(
        "error: parameter 'loop_rate_hz': "
    ), proc.stderr
    assert proc.stdout == '' and not os.path.lexists(tmp_path / 'l')


@pytest.mark.parametrize(
    'args, name',
    [
        (['--loop-rate-hz', 'nan'], 'loop_rate_hz'),
        (['--loop-rate-hz', '-5'], 'loop_rate_hz'),
        (['--loop-rate-hz', 'fast'], 'loop_rate_hz'),
        (['--set', 'speed_noise_rpm'], '--set'),
        (['--set', 'no_such_parameter=1'], 'no_such_parameter'),
        (['--set', 'sample_rate_hz=2000'], 'sample_rate_hz'),
        (['--motor-letter', 'MM'], 'motor_letter'),
        (['--sketch', 'pacing=wild'], 'pacing'),
        (['--sketch', 'firmware_version=2.4'], 'firmware_version'),
        (['--sketch', 'current_sense=maybe'], 'current_sense'),
        (['--sketch', 'no_such_setting=1'], 'no_such_setting'),
        (['--sketch-preset', 'mine'], 'sketch_preset'),
    ],
)
def test_bad_parameters_in_process(tmp_path, capsys, args, name):
    assert main(['--params-file', PARAMS, '--link', str(tmp_path / 'l'), *args]) == 2
    err = capsys.readouterr().err
    assert err.count('\n') == 1 and err.startswith(f"error: parameter '{name}': "), err
    assert not os.path.lexists(tmp_path / 'l')


def test_unreadable_params_file(tmp_path, capsys):
    assert (
        main(['--params-file', str(tmp_path / 'missing.yaml'), '--link', str(tmp_path / 'l')]) == 2
    )
    assert capsys.readouterr().err.startswith("error: parameter 'params_file': ")


def test_constructor_checks():
    for bad in (0.0, -1.0, math.inf, math.nan, '20000'):
        with pytest.raises(Exception, match='loop_rate_hz'):
            SimulatedSimpleFOC(PARAMS, '/nonexistent/l', loop_rate_hz=bad)
