# SPDX-FileCopyrightText: 2026 nt_event_control maintainers
# SPDX-License-Identifier: Apache-2.0

"""
The bridge against the simulated board's firmware behaviours, one test per failure mode.

Each test runs the bridge's serial side (:func:`nt_event_control.simplefoc.config.make_link`,
what the node runs, no ROS) in a thread of this process against the simulated board
(``sim_device``) in a process of its own on a real pty, with the board reproducing what the real
firmware does (the firmware source is named in each test; doc/simplefoc_hardware.md, "Firmware
behaviours").

The tests parametrized with ``board`` run against the simulated board and against the real
Arduino-FOC v2.4.0 firmware built for the host around the package's sketch
(:mod:`firmware_board`, ``test/firmware/``; skipped with the reason when the upstream tarballs
or a compiler are missing, or for a sketch variant the real build cannot be).

The board runs on its own clock, so these tests wait for states and counts with a liveness
bound (``WAIT_S``), never for a time.  Board process and reader thread run at the raised
priority of a deployed loop (:mod:`bridge_helpers`).  The bridge's own real-time limits that a
test is not about are widened (``reply_timeout_s``, ``sample_timeout_s`` and the line-rate
tolerance ``rate_tolerance``), because the simulated board is a process on a busy machine that
can be starved for longer than firmware ever is; the tests of the rate check keep its 2 %.
"""

import json
import math
import os
import threading

from bridge_helpers import at_loop_priority  # noqa: F401 (autouse fixture)
from bridge_helpers import raise_thread_priority
from bridge_helpers import wait_for
from firmware_board import BOARDS
from firmware_board import make_board
from nt_event_control.core.metrics import summarize
from nt_event_control.core.params import read_params_file
from nt_event_control.core.params import resolve
from nt_event_control.core.simulator import simulate
from nt_event_control.simplefoc import config as bridge_config
from nt_event_control.simplefoc.config import bridge_parameters
from nt_event_control.simplefoc.protocol import bits_per_second
from nt_event_control.simplefoc.sim.sketch import FIRMWARE_DEFAULTS
from nt_event_control.simplefoc.sim.sketch import README_SKETCH
import pytest
import serial


# The simulated board keeps the firmware's 2 kHz loop in Python, and the bridge refuses a board
# whose line rate is off (as it must on hardware): under the coverage tracer the board fell to
# 700-850 lines/s. These run in the pass without it.
pytestmark = pytest.mark.realtime


ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
PARAMS = os.path.join(ROOT, 'config', 'simplefoc.yaml')
WAIT_S = 30.0  # liveness bound: what must happen happens long before
# not what these tests are about (the rate tests set rate_tolerance back to the 2 % default)
RELAXED = {'reply_timeout_s': 2.0, 'sample_timeout_s': 5.0, 'rate_tolerance': 0.5}
STRICT_RATE = {'rate_tolerance': 0.02}
# nor about the board's command watchdog (test_board_watchdog_faults.py and
# test_firmware_watchdog.py are): the reader thread of a test process on a loaded host can write
# nothing for longer than the sketch's 100 ms
RELAXED_WATCHDOG_MS = 2000


class Rig:
    """A simulated board in a process and the bridge's link in a thread, on one pty."""

    def __init__(self, tmp_path, sketch=README_SKETCH, plant=None, board='simulated', **bridge):
        if sketch.watchdog_timeout_ms is not None:
            sketch = sketch.with_values(watchdog_timeout_ms=RELAXED_WATCHDOG_MS)
        self.dev = make_board(
            board,
            PARAMS,
            str(tmp_path / 'ttyACM0'),
            overrides={'initial_speed_rpm': 0.0, **(plant or {})},
            log_path=str(tmp_path / 'wire.jsonl'),
            sketch=sketch,
            watchdog_timeout_ms=RELAXED_WATCHDOG_MS,
        )
        self.wire_log = tmp_path / 'wire.jsonl'
        self.p = bridge_parameters(read_params_file(PARAMS))
        self.p.update({'port': self.dev.link, **RELAXED, **bridge})
        self.samples = []  # (k, sample, published u_q)
        self.events = []
        self.link = None

    def _on_sample(self, k, sample, arrival_ns, u_q=None):
        self.samples.append((k, sample, u_q))

    def start(self, board=True):
        if board:
            self.dev.start()
        self.link = bridge_config.make_link(
            self.p,
            on_sample=self._on_sample,
            on_event=lambda level, text: self.events.append((level, text)),
        )
        self.stop_event = threading.Event()
        self.thread = threading.Thread(target=self._run_link, args=(self.stop_event,))
        self.thread.start()
        return self

    def _run_link(self, stop):
        raise_thread_priority()  # this thread only: the reader of a deployed bridge
        self.link.run(stop)

    def stop(self):
        if self.link is not None:
            self.stop_event.set()
            self.thread.join(WAIT_S)
        self.dev.stop()

    def said(self, text):
        return any(text in t for _, t in self.events)

    def wire(self):
        with open(self.wire_log) as fh:
            return [json.loads(r) for r in fh if '"rx"' in r]


@pytest.fixture
def rigs():
    made = []
    yield lambda *a, **kw: made.append(Rig(*a, **kw)) or made[-1]
    for r in made:
        r.stop()


# ---- item 1: a reset with the port open ----------------------------------------------------
@pytest.mark.parametrize('debug', [True, False])
@pytest.mark.parametrize('board', BOARDS)
def test_a_board_reset_with_the_port_open_is_configured_again(tmp_path, rigs, board, debug):
    """
    FOCMotor.cpp / BLDCMotor.cpp: after a reset the README sketch is silent (monitor_downsample 0).

    With debug on the boot messages say so at once; without, the sample watchdog or the status
    poll does.
    """
    sketch = README_SKETCH.with_values(debug=debug, boot_time_scale=0.05)
    r = rigs(tmp_path, sketch, board=board, sample_timeout_s=0.1).start()
    # with a 0.1 s sample watchdog a starved board process (a loaded host) can cost a
    # reconnection before the reset too: count from the connection the reset meets
    assert wait_for(lambda: r.link.connections >= 1 and len(r.samples) > 200)
    before = r.link.connections
    r.dev.reset()
    assert wait_for(lambda: r.link.connections > before)  # before: running, 0 samples, for good
    n = len(r.samples)
    assert wait_for(lambda: len(r.samples) > n + 200)  # the loop streams again
    if debug:  # the boot message, read as such or as board text while configuring again (when
        # the sample watchdog came first on a test host)
        assert r.said('a boot message') or any(
            'board text before @3' in t and 'MOT' in t for _, t in r.events
        )
    else:  # whichever comes first on the host: the sample watchdog, or the status poll that
        # the board answers late (after its boot) and in its power-up, user-friendly mode
        link = r.link
        assert link.sample_timeouts + link.status_timeouts >= 1 or r.said('user-friendly'), (
            r.events[-12:]
        )
    assert r.dev.summary()['resets'] == 1


@pytest.mark.parametrize('board', BOARDS)
def test_a_reset_to_the_firmware_default_monitoring_is_noticed(tmp_path, rigs, board):
    """
    FOCMotor.h: monitoring of target, Vq, velocity, angle every 100 calls after a reset.

    Monitored with angle, the columns count as the bridge's (voltage_q, current_q, velocity,
    angle) but mean other things; no boot messages (debug off) and no target sent: only the
    status poll, answered 'Status: 1' by the power-up Commander, gives it away.
    """
    sketch = README_SKETCH.with_values(monitor_downsample=100, debug=False, boot_time_scale=0.05)
    r = rigs(
        tmp_path,
        sketch,
        board=board,
        monitor_variables=['voltage_q', 'current_q', 'velocity', 'angle'],
        link_capacity_check=False,
        # the firmware's boot (2 s with the known alignment) within the poll's reply time, so
        # that the poll is answered after it, as the simulated board's short boot is
        **({'reply_timeout_s': 5.0} if board == 'real' else {}),
    ).start()
    assert wait_for(lambda: r.link.connections == 1 and len(r.samples) > 200)
    r.dev.reset()
    assert wait_for(lambda: r.link.connections == 2)  # before: wrong columns, for good
    assert r.said('user-friendly'), r.events[-12:]


# ---- item 2: no current sense ----------------------------------------------------------------
@pytest.mark.parametrize('at_boot', [False, True])
@pytest.mark.parametrize('board', BOARDS)
def test_a_board_without_current_sense_is_refused(tmp_path, rigs, board, at_boot):
    """FOCMotor::monitor prints motor.current, which voltage mode updates only from a sense."""
    sketch = README_SKETCH.with_values(
        current_sense=False, reset_on_open=at_boot, boot_time_scale=0.05
    )
    r = rigs(tmp_path, sketch, board=board).start()
    assert wait_for(lambda: r.link.connect_failures >= 2)
    assert r.link.connections == 0 and r.samples == []  # before: enabled, i_q = 0 published
    assert r.said('no current sense')
    assert r.said('the board said so at boot') == at_boot  # ERR-MOT:No current sense.
    rx = [w['rx'] for w in r.wire() if w['rx'] not in ('ME', 'W')]
    # enabled only for the current-sense test pulse (test_bridge_findings.py), never commanded
    pulses = [i for i, ln in enumerate(rx) if ln == 'ME1']
    assert all(rx[i + 1:i + 3] == ['M0.000', 'ME0'] for i in pulses), rx
    assert pulses or at_boot  # a board that said so at boot is refused before any pulse


# ---- item 3: the loop rate ---------------------------------------------------------------------
@pytest.mark.parametrize(
    'sketch',
    [
        README_SKETCH.with_values(firmware_version='2.3.2'),  # monitor_cnt++ < MMD: 1818 lines/s
        README_SKETCH.with_values(pacing='free'),  # loop() as fast as it goes: 1818 lines/s
    ],
    ids=['v2.3.2', 'free-running'],
)
@pytest.mark.parametrize('board', BOARDS)
def test_a_line_rate_9_percent_off_is_refused(tmp_path, rigs, board, sketch):
    r = rigs(tmp_path, sketch, board=board, **STRICT_RATE).start()
    assert wait_for(lambda: r.link.connect_failures >= 2)
    assert r.link.connections == 0  # before: accepted by the 10 % tolerance, stamps 10 % off
    assert r.said('lines/s but sample_rate_hz is 2000 Hz')
    assert abs(r.link.measured_rate_hz / (20000 / 11) - 1.0) < 0.02


@pytest.mark.parametrize('board', BOARDS)
def test_a_paced_board_is_measured_within_2_percent(tmp_path, rigs, board):
    """The control of the 2 % check: the README sketch's paced loop is accepted."""
    r = rigs(tmp_path, board=board, **STRICT_RATE).start()
    assert wait_for(lambda: r.link.connections == 1)
    assert abs(r.link.measured_rate_hz / 2000.0 - 1.0) <= 0.02


# ---- item 4: volts that are not volts --------------------------------------------------------
@pytest.mark.parametrize(
    'sketch',
    [
        README_SKETCH.with_values(voltage_power_supply_v=12.0),  # 24 V bus, default supply
        FIRMWARE_DEFAULTS.with_values(pacing='paced'),  # 12 V supply, limit, sine PWM
    ],
    ids=['supply-12V', 'firmware-defaults'],
)
@pytest.mark.parametrize('board', BOARDS)
def test_a_firmware_voltage_limit_other_than_bus_over_sqrt3_is_refused(
    tmp_path, rigs, board, sketch
):
    """BLDCMotor::init clamps motor.voltage_limit to the driver's; MLU reads it back."""
    r = rigs(tmp_path, sketch, board=board).start()
    assert wait_for(lambda: r.link.connect_failures >= 2)
    assert r.link.connections == 0  # before: enabled, every volt applied twice
    assert r.said("the firmware's voltage limit (motor.voltage_limit, MLU) is 12 V")
    assert r.dev.summary()['modulation'] == 1  # and the bridge set space-vector PWM (MWT1)


# ---- item 5: boot ------------------------------------------------------------------------------
@pytest.mark.parametrize('boot_timeout_s', [None, 3.0])
@pytest.mark.parametrize('board', BOARDS)
def test_a_board_that_resets_on_open_connects_without_being_reset_again(
    tmp_path, rigs, board, boot_timeout_s
):
    """
    Linux asserts DTR on every open; an auto-reset board then boots (BLDCMotor::init, alignment).

    4.4 s here (the firmware's 7.3 s x 0.6).  With the default boot_timeout_s (10 s) the first
    @3 wait covers it; with the old 3 s the configuration is retried on the open port, so the
    board is not reset again (before: closed, reopened, reset, for good).
    """
    sketch = README_SKETCH.with_values(reset_on_open=True, boot_time_scale=0.6)
    bridge = {} if boot_timeout_s is None else {'boot_timeout_s': boot_timeout_s}
    r = rigs(tmp_path, sketch, board=board, **bridge).start()
    assert wait_for(lambda: r.link.connections == 1)
    s = r.dev.summary()
    assert s['opens'] == 1 and s['resets'] == 1  # one open, one reset, one boot
    if boot_timeout_s is None:
        assert not r.said('within boot_timeout_s'), r.events  # the first @3 wait covered it
    else:
        assert r.link.connect_failures >= 1 and r.said('within boot_timeout_s = 3.0 s')


# ---- item 6: stale u_q -------------------------------------------------------------------------
@pytest.mark.parametrize('board', BOARDS)
def test_the_published_u_q_is_0_once_the_board_disabled_the_motor(tmp_path, rigs, board):
    """FOCMotor::loopFOC does not run while disabled: voltage.q stays, and is printed."""
    r = rigs(tmp_path, board=board).start()
    assert wait_for(lambda: r.link.connections == 1)
    assert r.link.send_target(2.0)
    assert wait_for(lambda: any(s.voltage_q_v == 2.0 for _, s, _ in r.samples[-10:]))
    r.link.safe_stop('test')
    assert wait_for(lambda: r.dev.summary()['enabled'] == 0)
    n = len(r.samples) + 50  # the lines in flight when the board ran ME0
    assert wait_for(lambda: len(r.samples) > n + 200)
    after = r.samples[n:]
    assert all(s.voltage_q_v == 2.0 for _, s, _ in after)  # the board prints the stale value
    assert all(u == 0.0 for _, _, u in after)  # before: 2.0 published, not applied


# ---- item 7: Tf 0 ------------------------------------------------------------------------------
@pytest.mark.parametrize('board', BOARDS)
def test_a_sketch_that_reads_the_velocity_too_still_streams_finite_speeds(tmp_path, rigs, board):
    """lowpass_filter.cpp: two calls in one microsecond with Tf = 0 give NaN for good."""
    r = rigs(tmp_path, README_SKETCH.with_values(extra_velocity_read=True), board=board).start()
    assert wait_for(lambda: len(r.samples) > 200)  # before: every line 'nan', dropped
    assert all(math.isfinite(s.velocity_rad_s) for _, s, _ in r.samples)
    assert r.dev.summary()['velocity_lpf_tf_s'] == pytest.approx(1e-6)


# ---- item 8: start-up order ----------------------------------------------------------------
@pytest.mark.parametrize('board', BOARDS)
def test_a_partial_line_in_the_board_buffer_is_never_applied(tmp_path, rigs, board):
    """Commander.cpp keeps a line's start across an unplug; '@3' would complete it."""
    r = rigs(tmp_path, board=board)
    r.dev.start()
    with serial.Serial(r.dev.link, 115200) as ser:  # a target cut short: 'M1.' arrives
        ser.write(b'M1.')
        assert wait_for(lambda: r.dev.summary()['rx_bytes'] == 3)
    r.start(board=False)  # the board already runs
    assert wait_for(lambda: r.link.connections == 1)
    wire = r.wire()
    i = next(i for i, w in enumerate(wire) if w['rx'].startswith('M1.'))
    disable = next(w for w in wire[i:] if w['rx'] == 'ME0')
    # the line the partial became ran in the same loop period as the ME0 after it: the 1 V
    # target was never applied (before: 'M1.@3' ran 0.25 s before the first ME0)
    assert disable['step'] == wire[i]['step'], (wire[i], disable)


# ---- item 9: baud margin ---------------------------------------------------------------------
def test_angle_is_off_by_default_and_the_worst_case_stream_fits_921600_baud():
    p = bridge_parameters(read_params_file(PARAMS))
    assert 'angle' not in p['monitor_variables']  # it grows without bound
    cfg = bridge_config.commander_config(p)
    worst = cfg.worst_case_line_bytes() + cfg.worst_case_echo_bytes()
    assert worst == 40 and bits_per_second(worst * p['sample_rate_hz']) <= 0.9 * 921600
    p['monitor_variables'] = p['monitor_variables'] + ['angle']
    cfg = bridge_config.commander_config(p)
    worst = cfg.worst_case_line_bytes() + cfg.worst_case_echo_bytes()
    assert bits_per_second(worst * p['sample_rate_hz']) > 0.9 * 921600


# ---- item 11 (b): a drive that stopped following ---------------------------------------------
def _running_at(r, volts, speed_rad_s):
    assert wait_for(lambda: r.link.connections == 1)
    assert r.link.send_target(volts)
    assert wait_for(lambda: r.samples and r.samples[-1][1].velocity_rad_s > speed_rad_s)


def _assert_latched_fault(r):
    assert wait_for(lambda: r.link.state == 'fault')  # before: running, commanding on
    assert wait_for(lambda: r.dev.summary()['enabled'] == 0 and r.dev.summary()['target'] == 0)
    assert r.link.send_target(3.0) is False and r.link.drive_faults == 1
    n = len(r.samples)
    assert wait_for(lambda: len(r.samples) > n + 100)  # monitoring goes on, u_q 0
    settled = n + 50  # past the lines in flight when the board ran ME0
    assert all(u == 0.0 for _, _, u in r.samples[settled:])


def test_a_driver_that_shuts_its_outputs_down_is_a_latched_drive_fault(tmp_path, rigs):
    """A driver IC's own trip: all switches off, the firmware does not know (BLDCDriver)."""
    r = rigs(tmp_path).start()
    _running_at(r, 3.0, 100.0)
    r.dev.driver_fault()
    r.link.send_target(6.0)  # the controller asks for more; nothing comes
    _assert_latched_fault(r)
    assert r.said('the drive is not following its voltage')


def test_a_board_that_disables_the_motor_by_itself_is_a_latched_drive_fault(tmp_path, rigs):
    """A sketch's own protection calls motor.disable() (BLDCMotor::disable): the poll sees it."""
    r = rigs(tmp_path).start()
    _running_at(r, 3.0, 100.0)
    r.dev.sketch_disable()
    _assert_latched_fault(r)
    assert r.said('the board disabled the motor by itself')


def test_a_tripped_drive_is_a_latched_drive_fault(tmp_path, rigs):
    """The simulated plant's over-current trip (here 2 x 7 A) latches the drive off: it coasts."""
    r = rigs(tmp_path, plant={'overcurrent_trip_multiple': 2.0}).start()
    assert wait_for(lambda: r.link.connections == 1)
    assert r.link.send_target(13.8)  # 38 A into a motor at rest: over 14 A
    assert wait_for(lambda: r.dev.summary()['tripped'])
    _assert_latched_fault(r)


def test_normal_running_is_no_drive_fault(tmp_path, rigs):
    r = rigs(tmp_path).start()
    _running_at(r, 4.0, 120.0)
    for u in (8.0, 1.0, -3.0, 6.0):  # voltage steps both ways
        n = len(r.samples)
        r.link.send_target(u)
        assert wait_for(lambda: len(r.samples) > n + 400)
    # the current's transient after each step exceeds the bound for a few samples, never 20
    assert r.link.state == 'running' and r.link.drive_faults == 0
    print(f'\nlargest residual (transients): {r.link.drive_check.max_residual_v:.2f} V')


# ---- item 11 (c): the hardware scenario within ratings ---------------------------------------
def test_the_shipped_hardware_scenario_stays_within_the_motor_ratings():
    p = resolve(read_params_file(PARAMS))
    metrics = summarize(simulate(p), p['metrics_transient_s'], p['metrics_recovery_band_rpm'])
    assert metrics['max_abs_i_q_a'] <= p['rated_current_a']  # before: 30.5 A of 7 A
    assert metrics['voltage_clipped_samples'] == 0
