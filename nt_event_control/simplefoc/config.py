# SPDX-FileCopyrightText: 2026 nt_event_control maintainers
# SPDX-License-Identifier: Apache-2.0

"""
The bridge's parameters (``/**/bridge`` section of a params file) -> a CommanderConfig.

Shared by the bridge node and ``bench/bench_serial.py``, so both talk about the same lines.
"""

from __future__ import annotations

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
        target_decimals=p['target_decimals'],
        velocity_lpf_tf_s=p['velocity_lpf_tf_s'],
        current_lpf_tf_s=p['current_lpf_tf_s'],
        max_abs_velocity_rad_s=rpm_to_rad_s(p['max_speed_rpm']),
        max_abs_current_a=p['max_current_a'],
        max_abs_voltage_v=p['bus_voltage_v'],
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
