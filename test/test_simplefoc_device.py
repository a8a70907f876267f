# SPDX-FileCopyrightText: 2026 nt_event_control maintainers
# SPDX-License-Identifier: Apache-2.0

"""
The simulated SimpleFOC board through a real pty and pyserial.

The board is nt_event_control.simplefoc.sim_device.  No ROS.  Each test plugs a device in at
a tmp_path link and talks to it as the bridge would talk to /dev/ttyACM0.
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
from nt_event_control.simplefoc.sim_device import main
from nt_event_control.simplefoc.sim_device import SimulatedSimpleFOC
import pytest
import serial


ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
PARAMS = os.path.join(ROOT, 'config', 'simplefoc.yaml')
CFG = CommanderConfig()
KT = 4.0 * 0.0064  # n_p psi_f of config/simplefoc.yaml
R_S, B = 0.36, 2.637e-6


def steady_speed(u_q):
    """Omega at rest of the voltage-driven PMSM: kt u / (kt^2 + R B)."""
    return KT * u_q / (KT * KT + R_S * B)


@pytest.fixture
def device(tmp_path):
    """Yield a device at rest (initial_speed_rpm 0), its wire log in tmp_path/wire.jsonl."""
    dev = SimulatedSimpleFOC(
        PARAMS,
        str(tmp_path / 'ttySFOC'),
        overrides={'initial_speed_rpm': 0.0},
        log_path=str(tmp_path / 'wire.jsonl'),
    )
    dev.start()
    yield dev
    dev.stop()


def open_port(link):
    ser = serial.Serial(link, 115200, timeout=0.1)
    ser.reset_input_buffer()  # what was written while nobody had the port open
    ser.read_until(
        b'\n'
    )  # and the rest of a line cut by the flush (monitoring runs from power-up)
    ser.timeout = 0.5
    return ser


class Lines:
    r"""Complete lines from a port (without '\r\n'); monitoring lines and replies told apart."""

    def __init__(self, ser):
        self.ser = ser
        self.buf = b''
        self.pending = []

    def _fill(self):
        self.buf += self.ser.read(max(1, self.ser.in_waiting))
        *lines, self.buf = self.buf.split(b'\n')
        self.pending += [ln.rstrip(b'\r').decode('latin-1') for ln in lines]

    def collect(self, seconds):
        """All lines arriving for this long (and those already read)."""
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            self._fill()
        out, self.pending = self.pending, []
        return out

    def reply(self, command, timeout=1.0):
        """
        Send one command, return the first line that is not a monitoring line.

        None: none came.
        """
        self.pending = [ln for ln in self.pending if is_monitor(ln)]
        self.ser.write(command if isinstance(command, bytes) else (command + '\n').encode('ascii'))
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            for i, ln in enumerate(self.pending):
                if not is_monitor(ln):
                    after = i + 1
                    self.pending = self.pending[after:]  # what came after the reply stays
                    return ln
            self.pending = []
            self._fill()
        return None

    def monitor(self, seconds):
        """Return the parsed monitoring samples (MMS0101011 assumed) arriving for this long."""
        return [CFG.parse_monitor(ln) for ln in self.collect(seconds) if is_monitor(ln)]


def is_monitor(line):
    """Match monitoring lines of two or more variables: numbers separated by tabs."""
    return '\t' in line


def configure(lines):
    """Run the bridge's setup sequence (motor disabled, torque/voltage mode, MMS0101011, MMD10)."""
    for cmd, expected in CFG.setup_sequence():
        got = lines.reply(cmd)
        assert got is not None and re.fullmatch(expected, got), (cmd, expected, got)


# ---- Commander ---------------------------------------------------------------------------------
def test_power_up_human_replies_then_machine_readable_setup(device):
    lines = Lines(open_port(device.link))
    # power-up defaults, in the firmware's user-friendly mode
    assert lines.reply('ME') == 'Status: 1'  # enabled at power-up
    assert lines.reply('MC') == 'Motion:vel'  # velocity mode: a bridge must set torque
    assert lines.reply('MT') == 'Torque: volt'
    assert lines.reply('MMS') == 'Monitor | 1100011'  # target, voltage_q, velocity, angle
    assert lines.reply('MMD') == 'Monitor | downsample: 100'
    assert lines.reply('MVF') == 'PID vel| Tf: 0.005'
    assert lines.reply('MQF') == 'PID curr q| Tf: 0.005'
    lines.ser.write(
        b'ME\r'
    )  # isSentinel warns of a '\r' each time it sees one: 3 times for this line
    assert [ln for ln in lines.collect(0.3) if not is_monitor(ln)] == [
        'Warn: \\r detected! '
    ] * 3 + ['Status: 1']
    assert lines.reply('M2.5') == 'Target: 2.500'
    assert lines.reply('@1') == 'on!'  # on_request: values only
    assert lines.reply('M-1.25') == '-1.250'
    assert lines.reply('MC') == 'vel'
    # machine-readable: exactly the replies the bridge expects, prefixed by the command letters
    replies = []
    for cmd, expected in CFG.setup_sequence():
        got = lines.reply(cmd)
        replies.append(got)
        assert got is not None and re.fullmatch(expected, got), (cmd, expected, got)
    assert replies == [
        '@machine',
        'ME0',
        'MCtorque',
        'MTvolt',
        'M0.000',
        'MVF0.000',
        'MQF0.000',
        'MMS0101011',
        'MMD10',
    ]
    assert lines.reply(b'MMD10\r') == 'MMD10'  # '\r' ends a line too (no warning here)
    assert lines.reply('M') == 'M0.000'  # target query
    assert lines.reply('MMG0') == 'MMG0.000'


def test_monitoring_rate_and_format(device):
    ser = open_port(device.link)
    lines = Lines(ser)
    configure(lines)
    lines.collect(0.2)
    s0 = device.summary()
    t0, sent0 = time.monotonic(), s0['monitor_lines_sent']
    got = lines.collect(1.5)
    elapsed = time.monotonic() - t0
    s1 = device.summary()
    # exactly one line per 10 loop steps, none dropped while the client reads
    assert abs((s1['steps'] - s0['steps']) / 10 - (s1['monitor_lines_sent'] - sent0)) <= 1
    assert s1['tx_dropped_lines'] == s0['tx_dropped_lines']
    monitor = [ln for ln in got if is_monitor(ln)]
    assert len(monitor) == len(got)  # nothing else on the wire now
    rate = len(monitor) / elapsed
    assert abs(rate / 2000.0 - 1.0) < 0.10, rate  # 20 kHz loop / MMD10
    sent_rate = (s1['monitor_lines_sent'] - sent0) / elapsed
    assert abs(sent_rate / 2000.0 - 1.0) < 0.10, sent_rate
    for ln in monitor:
        assert re.fullmatch(r'-?\d+\.\d{4}(\t-?\d+\.\d{4}){3}', ln), ln
        s = CFG.parse_monitor(ln)  # raises DroppedLine if not
        assert s.voltage_q_v == 0.0 and abs(s.velocity_rad_s) < 3.0 and abs(s.current_q_a) < 0.5
    assert device.summary()['skipped_steps'] == 0
    with pytest.raises(DroppedLine):
        CFG.parse_monitor('M0.000')


def test_torque_mode_speed_rises_disabled_does_not(device):
    lines = Lines(open_port(device.link))
    configure(lines)  # disabled, target 0
    still = lines.monitor(0.3)
    assert len(still) > 300
    assert all(abs(s.velocity_rad_s) < 3.0 and s.voltage_q_v == 0.0 for s in still)
    assert lines.reply('M2') == 'M2.000'  # target set, motor still disabled
    lines.collect(0.1)
    assert all(abs(s.velocity_rad_s) < 3.0 and s.voltage_q_v == 0.0 for s in lines.monitor(0.3))
    assert lines.reply('ME1') == 'ME1'
    run = lines.monitor(0.4)
    assert all(s.voltage_q_v == 2.0 for s in run[5:])
    assert run[0].velocity_rad_s < run[-1].velocity_rad_s
    end = [s.velocity_rad_s for s in run[-50:]]
    assert abs(sum(end) / len(end) / steady_speed(2.0) - 1.0) < 0.05, (
        sum(end) / len(end),
        steady_speed(2.0),
    )
    assert abs(device.summary()['speed_rad_s'] - steady_speed(2.0)) < 3.0
    assert lines.reply('M0') == 'M0.000' and lines.reply('ME0') == 'ME0'
    lines.collect(0.2)
    assert all(abs(s.velocity_rad_s) < 3.0 and s.voltage_q_v == 0.0 for s in lines.monitor(0.2))


def test_default_velocity_mode_applies_zero_volts_until_mc0(device):
    lines = Lines(open_port(device.link))
    for cmd, reply in (
        ('@3', '@machine'),
        ('MMS0101011', 'MMS0101011'),
        ('MMD10', 'MMD10'),
        ('M2', 'M2.000'),
    ):
        assert lines.reply(cmd) == reply
    lines.collect(0.1)
    idle = lines.monitor(0.3)
    assert idle and all(s.voltage_q_v == 0.0 and abs(s.velocity_rad_s) < 3.0 for s in idle)
    assert device.summary()['enabled'] == 1 and device.summary()['motion_control'] == 1
    assert lines.reply('MC0') == 'MCtorque'
    lines.collect(0.1)
    run = lines.monitor(0.2)
    assert all(s.voltage_q_v == 2.0 for s in run) and run[-1].velocity_rad_s > 0.9 * steady_speed(
        2.0
    )


def test_verbose_nothing_gives_no_replies(device):
    ser = open_port(device.link)
    lines = Lines(ser)
    assert lines.reply('@3') == '@machine'
    assert lines.reply('MMD0') == 'MMD0'  # monitoring off: the wire goes quiet
    ser.write(b'@0\n')
    time.sleep(0.1)
    ser.reset_input_buffer()
    ser.write(b'ME1\nM1\nMX\nMMG5\nMC0\n@0\nM\n')
    time.sleep(0.3)
    assert ser.read(ser.in_waiting) == b''
    assert device.summary()['verbose'] == 0 and device.summary()['target'] == 1.0
    assert lines.reply('@3') == '@machine'


def test_unknown_commands_and_long_lines(device):
    lines = Lines(open_port(device.link))
    assert lines.reply('@3') == '@machine'
    assert lines.reply('MMD0') == 'MMD0'
    assert lines.reply('X1\nMX') == 'MXerr'  # an unregistered id: no reply at all
    assert lines.reply('MVP1') == 'MVPerr'  # PID gains are not modelled
    assert lines.reply('MMX') == 'MMXerr'
    assert lines.reply('MMG9') == 'MMGerr'
    assert lines.reply('@1') == 'on!'
    assert lines.reply('MX') == 'err'
    assert device.summary()['errors_replied'] == 5
    assert lines.reply('@3') == '@machine'
    # the Commander's 20-byte buffer: a 19-character body runs, a 20-character one is lost
    assert lines.reply('M1.5' + '0' * 15) == 'M1.500'
    assert lines.reply('M2.5' + '0' * 16 + '\nM') == 'M1.500'
    assert device.summary()['lines_overrun'] == 1
    assert lines.reply('MMS1') == 'MMS1000000' and lines.reply('MMC') == 'MMCclear'
    assert lines.reply('MMS') == 'MMS0000000'


def test_targets_received_and_wire_log(device, tmp_path):
    lines = Lines(open_port(device.link))
    configure(lines)  # one target line: M0.000
    targets = ['M1', 'M-0.5', 'M+2.25', 'M0.001', 'M3']
    for t in targets:
        assert lines.reply(t).startswith('M')
        assert lines.reply('M') is not None  # a query is not a target
    s = device.summary()
    assert s['targets_received'] == len(targets) + 1
    assert s['targets_received_by_session'] == {'1': len(targets) + 1}
    assert s['target'] == 3.0
    texts = [text for _, session, text in device.wire_log]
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


def test_unplug_hangs_up_and_plug_starts_session_2(device):
    open_port(device.link).close()  # a client closing is no unplug
    ser = open_port(device.link)
    lines = Lines(ser)
    configure(lines)
    assert lines.reply('ME1') == 'ME1' and lines.reply('M2') == 'M2.000'
    assert lines.reply('MMD7') == 'MMD7'
    device.unplug()
    assert not os.path.lexists(device.link)
    with pytest.raises(serial.SerialException):
        end = time.monotonic() + 2.0
        while time.monotonic() < end:
            ser.read(100)  # EOF/EIO -> SerialException
    ser.close()
    steps = device.steps
    time.sleep(0.3)  # no watchdog: it keeps running on 2 V
    assert device.steps - steps > 4000
    assert device.summary()['tx_dropped_lines'] > 0
    path = device.plug()
    assert os.path.realpath(device.link) == path and device.session == 2
    lines = Lines(open_port(device.link))
    assert lines.reply('@3') == '@machine'
    assert lines.reply('MMD') == 'MMD7'  # the board kept its state
    assert abs(device.summary()['speed_rad_s'] - steady_speed(2.0)) < 3.0  # still spinning on 2 V
    assert lines.reply('M1') == 'M1.000'
    assert device.summary()['targets_received_by_session'] == {'1': 2, '2': 1}


# ---- the process form --------------------------------------------------------------------------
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


def test_process_plug_unplug_quit(tmp_path):
    log = tmp_path / 'wire.jsonl'
    proc, link = _start_process(tmp_path, '--log', str(log), '--set', 'initial_speed_rpm=0.0')
    try:
        ser = open_port(link)
        lines = Lines(ser)
        configure(lines)
        assert lines.reply('ME1') == 'ME1'
        assert lines.reply('M1.5') == 'M1.500'
        assert lines.reply('M-1') == 'M-1.000'
        proc.stdin.write('unplug\n')
        proc.stdin.flush()
        assert proc.stdout.readline() == 'unplugged\n'
        assert not os.path.lexists(link)
        ser.close()
        proc.stdin.write('plug\n')
        proc.stdin.flush()
        again = proc.stdout.readline().split()
        assert again[0] == 'plugged' and os.path.realpath(link) == again[1]
        lines = Lines(open_port(link))
        assert lines.reply('@3') == '@machine' and lines.reply('M0.5') == 'M0.500'
        proc.stdin.write('quit\n')
        proc.stdin.flush()
        out, err = proc.communicate(timeout=10)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert proc.returncode == 0, err
    summary = json.loads(out.strip().splitlines()[-1])
    assert summary['session'] == 2 and not summary['plugged']
    assert summary['targets_received'] == 4  # M0.000, M1.5, M-1 | M0.5
    assert summary['targets_received_by_session'] == {'1': 3, '2': 1}
    assert summary['lines_received'] == len(CFG.setup_sequence()) + 3 + 2
    assert summary['error'] is None and summary['skipped_steps'] == 0
    records = [json.loads(r) for r in log.read_text().splitlines()]
    assert [(r['session'], r['rx']) for r in records if 'rx' in r][-3:] == [
        (1, 'M-1'),
        (2, '@3'),
        (2, 'M0.5'),
    ]
    assert [r['event'] for r in records if 'event' in r] == [
        'plugged',
        'unplugged',
        'plugged',
        'unplugged',
    ]
    assert not os.path.lexists(link)


def test_process_sigterm_prints_summary(tmp_path):
    proc, link = _start_process(tmp_path)
    try:
        lines = Lines(open_port(link))
        assert lines.reply('M1') == 'Target: 1.000'
        proc.send_signal(signal.SIGTERM)
        out, err = proc.communicate(timeout=10)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert proc.returncode == 0, err
    summary = json.loads(out.strip().splitlines()[-1])
    assert summary['targets_received'] == 1 and summary['steps'] > 0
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
        timeout=20,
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
