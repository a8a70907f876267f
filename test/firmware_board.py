# SPDX-FileCopyrightText: 2026 nt_event_control maintainers
# SPDX-License-Identifier: Apache-2.0

"""
The real Arduino-FOC v2.4.0 firmware, built for the host (``test/firmware/build.py``), as a board.

:class:`RealBoardProcess` has the surface of :class:`bridge_helpers.BoardProcess` (the simulated
board): ``start()``, ``stop()``, ``summary()``, ``reset()``, ``driver_fault()``,
``sketch_disable()``, ``unplug()``, ``plug()``, ``link``, ``received()``, so a test runs the same
steps against either (:func:`make_board`, ``board='simulated'`` or ``'real'``).  The sketch is
the package's (``firmware/nt_event_control_board/nt_event_control_board.ino``), compiled as it
is; a :class:`~nt_event_control.simplefoc.sim.sketch.Sketch` that differs from the README
sketch maps to the build options the sketch honours (``NTEC_*``, ``SIMPLEFOC_DISABLE_DEBUG``),
a test-only sketch (``test/firmware/sketches/``), or a host option (``reset_on_open``,
``rx_buffer_bytes``); what the real firmware cannot be (another release, a free-running loop)
raises :class:`Unsupported` with the reason.  The firmware's boot runs in real time with its own
delays; a test that asks for a short boot (``boot_time_scale`` < 0.5) gets the sketch with a
known alignment (``NTEC_ZERO_ELECTRIC_ANGLE``: Arduino-FOC's own ``zero_electric_angle``,
``sensor_direction`` and ``skip_align``): 2 s instead of 7.3 s.

Its summary has the simulated board's watchdog keys too (what the fault trials of
``test/watchdog_faults.py`` read): ``watchdog_timeout_ms`` (the sketch's
``WATCHDOG_TIMEOUT_MS``), ``watchdog_trips`` (the sketch's ``watchdog_tripped`` rising after a
``loop()`` call, since this process started), ``watchdog_trip_clock`` (the last trip on the
board's clock, placed on CLOCK_MONOTONIC, seconds) and ``watchdog_trip_monotonic`` (when the
host ran that loop, CLOCK_MONOTONIC, seconds); lost output is counted in bytes
(``tx_dropped_bytes``), not lines.

:func:`start_real_board` starts one and returns ``(pty_path, process)`` for tests that drive
the pty and the process themselves (the fault tests).  The real board's boot is the firmware's
own, in real time: 7.3 s with the sketch's alignment (``boot_timeout_s`` 10 s covers it).
"""

import importlib.util
import json
import os
import subprocess

from bridge_helpers import _received
from bridge_helpers import board_priority
from bridge_helpers import wait_for
from bridge_helpers import WAIT_S
from nt_event_control.core.params import PLANT
from nt_event_control.core.params import read_params_file
from nt_event_control.core.params import resolve
from nt_event_control.simplefoc.sim.sketch import FIRMWARE_DEFAULTS
from nt_event_control.simplefoc.sim.sketch import README_SKETCH
import pytest


HERE = os.path.dirname(os.path.abspath(__file__))
SKETCHES = os.path.join(HERE, 'firmware', 'sketches')
BOARDS = ['simulated', 'real']
# rad; the host board's sensor is mounted 0.7 rad off the rotor's d axis, 4 pole pairs: what the
# firmware's alignment finds (and prints, "MOT:Zero elec. angle: 2.80")
ZERO_ELECTRIC_ANGLE = 2.8


def _load_build():
    spec = importlib.util.spec_from_file_location(
        'nt_firmware_build', os.path.join(HERE, 'firmware', 'build.py')
    )
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


build = _load_build()


class Unsupported(Exception):
    """A sketch setting the real firmware build cannot have (the reason is the message)."""


def real_variant(sketch) -> tuple:
    """
    Return ``(sketch_file, defines, host_args)`` for a Sketch value; raise Unsupported.

    Only the settings below differ from the README sketch's in the tests; any other raises.
    """
    if sketch == FIRMWARE_DEFAULTS.with_values(pacing='paced'):
        return os.path.join(SKETCHES, 'firmware_defaults.ino'), (), ()
    source = build.SKETCH
    defines, host = [], []
    for name, value in vars(sketch).items():
        if value == getattr(README_SKETCH, name):
            continue
        if name == 'firmware_version':
            raise Unsupported(f'the real-firmware build is Arduino-FOC 2.4.0, not {value}')
        if name == 'pacing':
            raise Unsupported(
                "a free-running loop's rate on the host is the host's, not an MCU's: "
                'only the paced sketch is built'
            )
        if name == 'current_sense':
            defines.append(f'NTEC_CURRENT_SENSE={int(value)}')
        elif name == 'debug':
            if not value:
                defines.append('SIMPLEFOC_DISABLE_DEBUG')
        elif name == 'monitor_downsample':
            defines.append(f'NTEC_MONITOR_DOWNSAMPLE={int(value)}')
        elif name == 'voltage_power_supply_v':
            defines.append(f'NTEC_SUPPLY_V={float(value)!r}f')
        elif name == 'extra_velocity_read':
            source = os.path.join(SKETCHES, 'extra_velocity_read.cpp')
        elif name == 'reset_on_open':
            host += ['--reset-on-open', str(int(value))]
        elif name == 'rx_buffer_bytes':
            host += ['--rx-buffer-bytes', str(int(value))]
        elif name == 'watchdog_timeout_ms':
            if value is None:
                raise Unsupported("the package's sketch always has its command watchdog")
            defines.append(f'NTEC_WATCHDOG_TIMEOUT_MS={int(value)}')
        elif name == 'boot_time_scale':
            if value < 0.5:  # a test that asks for a short boot: the aligned sketch's 2 s
                defines.append(f'NTEC_ZERO_ELECTRIC_ANGLE={ZERO_ELECTRIC_ANGLE!r}f')
        else:
            raise Unsupported(f'no real-firmware variant for the sketch setting {name}={value!r}')
    return source, tuple(defines), tuple(host)


def motor_args(params_file, overrides=None, load=False) -> list:
    """
    Return the host board's motor options from a params file (``/**``, ``/**/plant``).

    ``load``: apply the plant section's load schedule (from the first ``ME1``).  Off by
    default: the load is a constant torque, which spins a motor held at u_q = 0 backwards
    without bound (the board tests run longer than its 10 s onset, the firmware's boot is 7.3 s).
    """
    overrides = dict(overrides or {})
    speed_rpm = overrides.pop('initial_speed_rpm', None)
    for name in overrides:
        raise Unsupported(f'the real-firmware board has no plant setting {name}')
    p = resolve(read_params_file(params_file), only_section=PLANT)
    speed = (p['initial_speed_rpm'] if speed_rpm is None else speed_rpm) * 2 * 3.141592653589793
    schedule = zip(p['load_times_s'], p['load_torque_nm'])
    load = ','.join(f'{t!r}:{v!r}' for t, v in schedule) if load else ''

    return [
        '--R', repr(p['stator_resistance_ohm']),
        '--L', repr(p['stator_inductance_h']),
        '--psi', repr(p['flux_linkage_wb']),
        '--J', repr(p['rotor_inertia_kgm2']),
        '--B', repr(p['viscous_damping_nms_per_rad']),
        '--pole-pairs', str(int(p['pole_pairs'])),
        '--bus-v', repr(p['bus_voltage_v']),
        '--current-noise-a', repr(p['current_noise_a']),
        '--seed', str(int(p['noise_seed'])),
        '--initial-speed-rad-s', repr(speed / 60.0),
        *(['--load', load] if load else []),
    ]  # fmt: skip


def executable(sketch=README_SKETCH, watchdog_timeout_ms=None) -> tuple:
    """Build (or find) the executable for ``sketch``; return ``(path, host_args)``; or skip."""
    reason = build.skip_reason()
    if reason:
        pytest.skip(reason)
    source, defines, host = real_variant(sketch)
    if watchdog_timeout_ms is not None:  # over the sketch value's
        defines = tuple(d for d in defines if not d.startswith('NTEC_WATCHDOG_TIMEOUT_MS='))
        defines += (f'NTEC_WATCHDOG_TIMEOUT_MS={int(watchdog_timeout_ms)}',)
    return build.build(source, defines), list(host)


def start_real_board(
    link,
    params_file,
    sketch=README_SKETCH,
    overrides=None,
    log_path=None,
    watchdog_timeout_ms=None,
):
    """
    Start the real-firmware board; return ``(pty_path, process)`` once its pty is published.

    ``link``: the symlink to publish the pty's slave at (``pty_path`` is the slave itself);
    ``params_file``: the motor's data (``/**``, ``/**/plant``); ``sketch``: a Sketch value (see
    :func:`real_variant`); ``overrides``: ``{'initial_speed_rpm': ...}``; ``log_path``: the
    wire log (JSON lines of what the firmware read); ``watchdog_timeout_ms``: the sketch's
    ``WATCHDOG_TIMEOUT_MS`` (None: its own, 100 ms).  ``process`` is a ``subprocess.Popen``
    with text pipes: write the control lines (``summary``, ``reset``, ``fault``, ``disable``,
    ``unplug``, ``plug``, ``quit``) to its stdin, read the answers from its stdout; on
    ``quit``, SIGTERM or SIGINT it prints its JSON summary as the last line and exits.  The
    firmware boots at once (7.3 s, in real time) and prints ``WD:expired`` about 0.1 s after
    its boot when nothing feeds the watchdog (the motor is enabled by ``motor.init()``).
    Skips the test when the tarballs or the compiler are missing.
    """
    exe, host = executable(sketch, watchdog_timeout_ms)
    args = [exe, '--link', os.path.abspath(link), *motor_args(params_file, overrides), *host]
    if log_path:
        args += ['--log', log_path]
    proc = subprocess.Popen(
        args,
        stdin=subprocess.PIPE,
        stdout=subprocess.PIPE,
        stderr=subprocess.DEVNULL,
        text=True,
        preexec_fn=board_priority,
    )
    first = proc.stdout.readline()
    if not first.startswith('plugged '):
        proc.kill()
        raise AssertionError(f'the real-firmware board did not start: {first!r}')
    return first.split(' ', 1)[1].strip(), proc


class RealBoardProcess:
    """The real firmware's host build as a process, with BoardProcess's surface."""

    def __init__(
        self,
        params_file,
        link,
        overrides=None,
        log_path=None,
        sketch=README_SKETCH,
        watchdog_timeout_ms=None,
    ):
        self.params_file = params_file
        self.watchdog_timeout_ms = watchdog_timeout_ms
        self.link = os.path.abspath(link)
        self.log_path = log_path
        self.overrides = overrides
        self.sketch = sketch
        real_variant(sketch)  # Unsupported now, not at start()
        motor_args(params_file, overrides)
        self.proc = None
        self.slave = None
        self.last_summary = None

    def start(self):
        if self.proc is None:
            self.slave, self.proc = start_real_board(
                self.link,
                self.params_file,
                self.sketch,
                self.overrides,
                self.log_path,
                self.watchdog_timeout_ms,
            )
            if self.sketch.boot_time_scale < 1.0 and not self.sketch.reset_on_open:
                # the simulated board's shortened boot is over before a client opens the
                # port; the firmware's takes its 7.3 s: wait for it likewise
                assert wait_for(lambda: not self.summary()['booting'], WAIT_S)
        return self

    def _ask(self, word, answer):
        self.proc.stdin.write(word + '\n')
        self.proc.stdin.flush()
        line = self.proc.stdout.readline()
        if not line.startswith(answer):
            raise AssertionError(f'the real-firmware board answered {word!r} with {line!r}')
        return line

    def summary(self) -> dict:
        return json.loads(self._ask('summary', '{'))

    def reset(self):
        self._ask('reset', 'ok reset')

    def driver_fault(self):
        self._ask('fault', 'ok fault')

    def sketch_disable(self):
        self._ask('disable', 'ok disable')

    def unplug(self):
        self._ask('unplug', 'unplugged')

    def plug(self):
        self._ask('plug', 'plugged ')

    def received(self) -> list:
        return _received(self.log_path)

    def stop(self):
        proc, self.proc = self.proc, None
        if proc is None:
            return self.last_summary
        try:
            stdout, _ = proc.communicate('quit\n', timeout=WAIT_S)
            self.last_summary = json.loads(stdout.strip().splitlines()[-1])
        finally:
            if proc.poll() is None:
                proc.kill()
                proc.wait(WAIT_S)
        return self.last_summary


def make_board(
    board,
    params_file,
    link,
    overrides=None,
    log_path=None,
    sketch=README_SKETCH,
    watchdog_timeout_ms=None,
):
    """
    Return the simulated board or the real firmware, by name ('simulated', 'real'); or skip.

    ``watchdog_timeout_ms``: the real sketch's command watchdog (None: its 100 ms); the
    simulated board ignores it.
    """
    from bridge_helpers import BoardProcess

    if board == 'simulated':
        return BoardProcess(params_file, link, overrides, log_path, sketch)
    if board != 'real':
        raise ValueError(f"board must be one of {BOARDS}, got {board!r}")
    reason = build.skip_reason()
    if reason:
        pytest.skip(reason)
    try:
        return RealBoardProcess(
            params_file, link, overrides, log_path, sketch, watchdog_timeout_ms
        )
    except Unsupported as exc:
        pytest.skip(f'simulated board only: {exc}')
