# SPDX-FileCopyrightText: 2026 nt_event_control maintainers
# SPDX-License-Identifier: Apache-2.0

"""
The bridge's parameters (``/**/bridge`` section of a params file) -> a CommanderConfig, a link.

Shared by the bridge node, ``bench/bench_serial.py`` and the tests, so all talk about the same
lines.
"""

from __future__ import annotations

import math

from .drive_check import DriveCheck
from .link import CommanderLink
from .protocol import CommanderConfig
from ..core.errors import ParameterError
from ..core.params import _promote
from ..core.params import BRIDGE_SPECS
from ..core.params import SHARED
from ..core.params import specs_for
from ..core.reference import rpm_to_rad_s


def commander_config(p: dict) -> CommanderConfig:
    """
    Return a CommanderConfig from bridge parameters by their names.

    See core.params, bridge section.
    """
    return CommanderConfig(
        motor_letter=p['motor_letter'],
        eol=p['line_ending'],
        monitor_variables=tuple(p['monitor_variables']),
        monitor_downsample=p['monitor_downsample'],
        monitor_decimals=p['monitor_decimals'],
        target_decimals=p['target_decimals'],
        velocity_lpf_tf_s=p['velocity_lpf_tf_s'],
        current_lpf_tf_s=p['current_lpf_tf_s'],
        max_abs_velocity_rad_s=rpm_to_rad_s(p['max_speed_rpm']),
        max_abs_current_a=p['max_current_a'],
        max_abs_voltage_v=p['bus_voltage_v'],
        voltage_limit_v=p['bus_voltage_v'] / math.sqrt(3.0),  # what plant and controller clip at
    )


def drive_check(p: dict):
    """Return the DriveCheck of the motor data (``/**``), or None (follow_check_samples 0)."""
    if p['follow_check_samples'] == 0:
        return None
    return DriveCheck(
        p['stator_resistance_ohm'],
        p['stator_inductance_h'],
        p['pole_pairs'] * p['flux_linkage_wb'],
        p['sample_rate_hz'],
        tolerance_v=p['follow_check_tolerance_v'],
        relative=p['follow_check_relative'],
        samples=p['follow_check_samples'],
        gain_tolerance=p['follow_check_gain_tolerance'],
        gain_samples=p['follow_check_gain_samples'],
    )


def make_link(p: dict, **kwargs) -> CommanderLink:
    """Return the CommanderLink of bridge parameters; ``kwargs``: callbacks, serial_factory."""
    return CommanderLink(
        commander_config(p),
        p['port'],
        p['baud_rate'],
        p['sample_rate_hz'],
        reply_timeout_s=p['reply_timeout_s'],
        boot_timeout_s=p['boot_timeout_s'],
        backoff_initial_s=p['reconnect_backoff_initial_s'],
        backoff_max_s=p['reconnect_backoff_max_s'],
        rate_check_s=p['rate_check_s'],
        rate_tolerance=p['rate_tolerance'],
        sample_timeout_s=p['sample_timeout_s'],
        status_poll_s=p['status_poll_s'],
        dtr=p['serial_dtr'],
        rts=p['serial_rts'],
        drive_check=drive_check(p),
        require_watchdog=p['require_board_watchdog'],
        keepalive_s=p['watchdog_keepalive_s'],
        invalid_samples_limit=p['malformed_stream_samples'],
        current_test_a=p['current_sense_test_a'],
        current_test_v=p['current_sense_test_a'] * p['stator_resistance_ohm'],
        current_test_kt=p['pole_pairs'] * p['flux_linkage_wb'],
        **kwargs,
    )


def bridge_parameters(sections: dict) -> dict:
    """
    Return the bridge's view of a params file (``read_params_file`` sections).

    Defaults, ``/**``, then the bridge section, each value checked against its spec.  Unknown
    bridge names are errors.
    """
    wanted = [
        s for s in specs_for('pmsm').values() if s.section == SHARED or s.name == 'command_lease_s'
    ]
    wanted += list(BRIDGE_SPECS.values())
    names = {s.name for s in wanted}
    own = sections.get('bridge', {})
    for name in own:
        if name != 'use_sim_time' and name not in names:
            raise ParameterError(name, "unknown parameter for the bridge (section 'bridge')")
    merged = {**sections.get(SHARED, {}), **own}
    return {s.name: s.coerce(_promote(s, merged.get(s.name, s.default))) for s in wanted}
