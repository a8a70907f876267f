# SPDX-FileCopyrightText: 2026 nt_event_control maintainers
# SPDX-License-Identifier: Apache-2.0

"""
The parameter schema shared by the offline simulator and the ROS nodes.

A parameters file is in the ROS ``ros__parameters`` layout with one section per
node (``/**/plant``, ``/**/observer``, ``/**/controller``: any namespace) plus
``/**`` for what every node reads (model, sample rate, motor data).  Parameter
names are unique across sections, so ``--set NAME=VALUE`` needs no section.
The same file drives
``ros2 run nt_event_control controller --ros-args --params-file pmsm.yaml``.

This module only knows names, types, defaults, units and descriptions; the
rules are checked where the parameters enter the core objects
(:mod:`.build`), so a node and the offline simulator reject exactly the same
values with exactly the same message.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import yaml

from .errors import ParameterError
from .pmsm import PMSMParameters


SHARED, PLANT, OBSERVER, CONTROLLER, BRIDGE = '/**', 'plant', 'observer', 'controller', 'bridge'
NODE_SECTIONS = (
    PLANT,
    OBSERVER,
    CONTROLLER,
)  # the offline simulator's; the bridge's section is the bridge node's
MODELS = ('pmsm', 'robot_arm', 'strict_feedback')

FLOAT, INT, STR, BOOL, FLOATS, STRS, BOOLS = (
    'double',
    'integer',
    'string',
    'bool',
    'double_array',
    'string_array',
    'bool_array',
)


@dataclass(frozen=True)
class ParamSpec:
    """One parameter: where it lives, its type, default, unit and meaning."""

    name: str
    section: str
    kind: str
    default: Any
    description: str
    unit: str = ''
    live: bool = False  # may change at run time through the parameter services

    def coerce(self, value):
        """Check and convert a value to this parameter's type; raises ParameterError."""
        return _coerce(self.name, self.kind, value)


def _coerce(name, kind, value):
    def one(v, k):
        if k == FLOAT:
            if isinstance(v, bool) or not isinstance(v, (int, float)):
                raise ParameterError(name, f'must be a number, got {v!r}')
            return float(v)
        if k == INT:
            if isinstance(v, bool) or not isinstance(v, int):
                raise ParameterError(name, f'must be an integer, got {v!r}')
            return int(v)
        if k == STR:
            if not isinstance(v, str):
                raise ParameterError(name, f'must be a string, got {v!r}')
            return v
        if k == BOOL:
            if not isinstance(v, bool):
                raise ParameterError(name, f'must be true or false, got {v!r}')
            return v
        raise AssertionError(k)

    if kind in (FLOATS, STRS, BOOLS):
        if not isinstance(value, (list, tuple)):
            raise ParameterError(name, f'must be a list, got {value!r}')
        base = {FLOATS: FLOAT, STRS: STR, BOOLS: BOOL}[kind]
        return [one(v, base) for v in value]
    return one(value, kind)


_P = PMSMParameters()

_SHARED = [
    ParamSpec('model', SHARED, STR, 'pmsm', 'plant model: ' + ', '.join(MODELS)),
    ParamSpec(
        'sample_rate_hz', SHARED, FLOAT, 20000.0, 'controller and observer sample rate', 'Hz'
    ),
    ParamSpec('duration_s', SHARED, FLOAT, 12.0, 'length of a simulated run', 's'),
    ParamSpec(
        'metrics_transient_s',
        SHARED,
        FLOAT,
        1.0,
        'errors within this time after start and after each reference change are left out of '
        'max_abs_error',
        's',
    ),
]
_PMSM_SHARED = [
    ParamSpec('pole_pairs', SHARED, FLOAT, _P.pole_pairs, 'pole pairs n_p (Table 1)'),
    ParamSpec('stator_inductance_h', SHARED, FLOAT, _P.stator_inductance_h, 'L_s (Table 1)', 'H'),
    ParamSpec(
        'stator_resistance_ohm', SHARED, FLOAT, _P.stator_resistance_ohm, 'R_s (Table 1)', 'ohm'
    ),
    ParamSpec(
        'viscous_damping_nms_per_rad',
        SHARED,
        FLOAT,
        _P.viscous_damping_nms_per_rad,
        'B (Table 1)',
        'N m s/rad',
    ),
    ParamSpec('rotor_inertia_kgm2', SHARED, FLOAT, _P.rotor_inertia_kgm2, 'J (Table 1)', 'kg m^2'),
    ParamSpec('flux_linkage_wb', SHARED, FLOAT, _P.flux_linkage_wb, 'psi_f (Table 1)', 'Wb'),
    ParamSpec(
        'bus_voltage_v', SHARED, FLOAT, _P.bus_voltage_v, 'V_dc; |u_q| <= V_dc/sqrt(3)', 'V'
    ),
    ParamSpec(
        'rated_current_a', SHARED, FLOAT, _P.rated_current_a, 'rated current I_N (Table 1)', 'A'
    ),
    ParamSpec(
        'rated_speed_rpm', SHARED, FLOAT, _P.rated_speed_rpm, 'rated speed (Table 1)', 'rpm'
    ),
    ParamSpec(
        'metrics_recovery_band_rpm',
        SHARED,
        FLOAT,
        5.0,
        'recovery time after the load step: until |speed error| stays within this band',
        'rpm',
    ),
]
_GENERIC_SHARED = [
    ParamSpec(
        'f_expressions', SHARED, STRS, [], 'known f_1..f_n of eq. (1) in x1..xn (sympy syntax)'
    ),
    ParamSpec(
        'disturbed_channels', SHARED, BOOLS, [], 'per channel: true where d_i may be non-zero'
    ),
    ParamSpec('input_gain', SHARED, FLOAT, 1.0, 'b in u = b * u_tx'),
    ParamSpec('u_limit', SHARED, FLOAT, 0.0, '|u_tx| limit, 0 for none', 'transmitted units'),
]


def _observer_specs(channels):
    out = []
    for ch in channels:
        out.append(
            ParamSpec(
                f'observer_gains_{ch}',
                OBSERVER,
                FLOATS,
                [],
                f'h_{ch},1..h_{ch},r of eq. (4) for channel {ch} (Hurwitz polynomial)',
                live=True,
            )
        )
        out.append(
            ParamSpec(
                f'observer_bandwidth_{ch}',
                OBSERVER,
                FLOAT,
                1.0,
                f'l_{ch} >= 1 of eq. (4) for channel {ch}',
                'rad/s',
                live=True,
            )
        )
    return out


_CONTROLLER = [
    ParamSpec(
        'controller_type',
        CONTROLLER,
        STR,
        'nonrecursive',
        'nonrecursive (eqs. 9-12) or baseline (command-filtered backstepping, ref. [17])',
    ),
    ParamSpec('high_gain_L', CONTROLLER, FLOAT, 1.0, 'L >= 1 of eq. (10)', live=True),
    ParamSpec(
        'gain_K',
        CONTROLLER,
        FLOATS,
        [],
        'k_1..k_n of eq. (11); s^n + k_n s^(n-1) + ... + k_1 Hurwitz',
        live=True,
    ),
    ParamSpec(
        'lyapunov_P',
        CONTROLLER,
        FLOATS,
        [],
        'P of eq. (15), row-major n*n; empty: solve A^T P + P A = -I',
        live=True,
    ),
    ParamSpec('epsilon', CONTROLLER, FLOAT, 1.0, 'epsilon > 0 of eq. (11)', live=True),
    ParamSpec(
        'm',
        CONTROLLER,
        FLOAT,
        0.0,
        'trigger threshold of eq. (12); 0 = periodic',
        'transmitted units (V for the PMSM)',
        live=True,
    ),
    ParamSpec(
        'm_bar',
        CONTROLLER,
        FLOAT,
        0.0,
        'compensation amplitude of eq. (11); > m when m > 0',
        'transmitted units (V for the PMSM)',
        live=True,
    ),
    ParamSpec('baseline_gains', CONTROLLER, FLOATS, [], 'baseline k_1..k_n (backstepping gains)'),
    ParamSpec(
        'baseline_filter_bandwidths',
        CONTROLLER,
        FLOATS,
        [],
        'baseline command-filter bandwidths for alpha_1..alpha_(n-1)',
        'rad/s',
    ),
    ParamSpec(
        'baseline_gamma', CONTROLLER, FLOAT, 0.03, 'baseline relative trigger threshold gamma'
    ),
    ParamSpec(
        'baseline_sigma',
        CONTROLLER,
        FLOAT,
        0.5,
        'baseline absolute trigger threshold sigma',
        'transmitted units',
    ),
    ParamSpec(
        'baseline_t_max_s',
        CONTROLLER,
        FLOAT,
        0.5,
        'baseline maximum interval between updates',
        's',
    ),
]
_PMSM_CONTROLLER = [
    ParamSpec(
        'reference_times_s',
        CONTROLLER,
        FLOATS,
        [0.0],
        'speed reference schedule: change times (first 0)',
        's',
    ),
    ParamSpec(
        'reference_speed_rpm', CONTROLLER, FLOATS, [0.0], 'speed reference schedule: values', 'rpm'
    ),
    ParamSpec(
        'current_limit_a',
        CONTROLLER,
        FLOAT,
        0.0,
        'current limit (as SimpleFOC motor.current_limit): the command is kept within '
        'R_s x current_limit_a - m of the back-EMF n_p psi_f omega, so that |i_q| stays within '
        'it; 0: off (the paper has none). > m / R_s',
        'A',
    ),
]
_GENERIC_CONTROLLER = [
    ParamSpec(
        'reference_expression',
        CONTROLLER,
        STR,
        '0',
        'y_r(t) in t (sympy syntax); derivatives are symbolic',
    ),
]
_PMSM_PLANT = [
    ParamSpec(
        'initial_speed_rpm',
        PLANT,
        FLOAT,
        0.0,
        'simulated motor starts in steady state at this speed',
        'rpm',
    ),
    ParamSpec(
        'load_times_s', PLANT, FLOATS, [0.0], 'load torque schedule: change times (first 0)', 's'
    ),
    ParamSpec('load_torque_nm', PLANT, FLOATS, [0.0], 'load torque schedule: values T_L', 'N m'),
    ParamSpec(
        'speed_noise_rpm', PLANT, FLOAT, 0.0, 'std of white noise on the measured speed', 'rpm'
    ),
    ParamSpec('current_noise_a', PLANT, FLOAT, 0.0, 'std of white noise on the measured i_q', 'A'),
    ParamSpec(
        'noise_seed', PLANT, INT, 0, 'seed of the sensor-noise generator (runs are repeatable)'
    ),
    ParamSpec(
        'overcurrent_trip_multiple',
        PLANT,
        FLOAT,
        4.5,
        'the simulated drive trips when |i_q| exceeds this multiple of rated_current_a, '
        'and latches: 0 V from then on (>= 1; .inf: no trip)',
        'x rated current',
    ),
    ParamSpec(
        'command_lease_s',
        PLANT,
        FLOAT,
        0.5,
        'liveliness lease the plant requests on u_q_command; a controller silent at the DDS '
        'level this long is dead and the plant applies 0 V (>= the 0.25 s the controller '
        'offers)',
        's',
    ),
]
_GENERIC_PLANT = [
    ParamSpec('initial_state', PLANT, FLOATS, [], 'x(0)'),
    ParamSpec(
        'disturbance_expressions',
        PLANT,
        STRS,
        [],
        'd_1(t)..d_n(t) of the simulated plant (sympy syntax)',
    ),
    ParamSpec('plant_substeps', PLANT, INT, 4, 'RK4 steps per sample for the simulated plant'),
]

# Read by the ROS nodes only (the offline simulator has no transport).
_NODES = [
    ParamSpec(
        'time_mode',
        SHARED,
        STR,
        'lockstep',
        'lockstep: the plant advances only after the controller decided; '
        'paced: at real_time_factor',
    ),
    ParamSpec(
        'joint_name',
        SHARED,
        STR,
        'motor',
        'name of the motor in joint_states (see the topic contract)',
    ),
    ParamSpec(
        'clock_reset_s',
        SHARED,
        FLOAT,
        0.1,
        'a stamp this far before the last one is a clock reset (state is dropped); smaller steps '
        'back are rejected as out of order',
        's',
    ),
    ParamSpec(
        'max_gap_samples',
        SHARED,
        INT,
        50,
        'a joint_states stamp more than this many samples after the last accepted one is ahead '
        'of the sample clock: rejected, unless 3 consecutive messages confirm the break, which '
        'is then a resync (O(1); no stepping over the gap); smaller gaps are stepped over',
        'samples',
    ),
    ParamSpec(
        'input_speed_limit_multiple',
        SHARED,
        FLOAT,
        2.0,
        'joint_states with |speed| above this multiple of rated_speed_rpm are implausible and '
        'rejected; |i_q| is bounded by (V_dc/sqrt(3) + n_p psi_f omega_max) / R_s and the '
        'applied |u_q| by V_dc/sqrt(3) + 1 %',
        'x rated speed',
    ),
    ParamSpec(
        'estimate_timeout_samples',
        CONTROLLER,
        INT,
        20,
        'estimates older than this many samples are stale: estimate_loss_policy applies',
        'samples',
    ),
    ParamSpec(
        'estimate_loss_policy',
        CONTROLLER,
        STR,
        'hold_command',
        'with stale estimates: hold_command (send nothing, keep the last command), '
        'hold_last_estimates (decide with the last estimates received) or zero_feedforward '
        '(decide with zero disturbance estimates: under load this can trip the drive)',
    ),
    ParamSpec(
        'real_time_factor', PLANT, FLOAT, 1.0, 'paced mode: simulated seconds per wall second'
    ),
    ParamSpec(
        'clock_every_samples', PLANT, INT, 20, 'publish /clock every this many samples', 'samples'
    ),
    ParamSpec(
        'lockstep_peers',
        PLANT,
        INT,
        2,
        'start once this many subscribers listen to joint_states (observer + controller)',
    ),
    ParamSpec(
        'lockstep_reoffer_s',
        PLANT,
        FLOAT,
        0.1,
        'lockstep: publish a sample again (same stamp, same content) when it is still '
        'undecided this long after it was offered, so that a message lost at start-up (an '
        'endpoint not yet matched) cannot stall the loop',
        's',
    ),
]

# The SimpleFOC hardware bridge (nodes/bridge_node.py; the rules are checked in simplefoc/).
_BRIDGE = [
    ParamSpec('port', BRIDGE, STR, '/dev/ttyACM0', 'serial device of the SimpleFOC board'),
    ParamSpec('baud_rate', BRIDGE, INT, 921600, 'serial baud rate', 'bit/s'),
    ParamSpec('line_ending', BRIDGE, STR, '\n', "the Commander's end of line: \\n or \\r"),
    ParamSpec(
        'motor_letter', BRIDGE, STR, 'M', "command id of the motor (commander.add('M', ...))"
    ),
    ParamSpec(
        'monitor_variables',
        BRIDGE,
        STRS,
        ['voltage_q', 'current_q', 'velocity'],
        'monitored variables (must include current_q and velocity): target, voltage_q, voltage_d, '
        'current_q, current_d, velocity, angle (angle grows without bound: off by default)',
    ),
    ParamSpec(
        'monitor_downsample',
        BRIDGE,
        INT,
        10,
        'firmware loop calls per monitoring line (MMD)',
        'loop calls',
    ),
    ParamSpec(
        'monitor_decimals',
        BRIDGE,
        INT,
        3,
        'decimals of each monitored value on the wire (MM#)',
        'digits',
    ),
    ParamSpec(
        'target_decimals', BRIDGE, INT, 3, 'decimals of the voltage target on the wire', 'digits'
    ),
    ParamSpec(
        'velocity_lpf_tf_s',
        BRIDGE,
        FLOAT,
        1.0e-6,
        "firmware velocity low-pass time constant to set (MVF, >= 1e-6: 0 can make the firmware's "
        "filter NaN for good); < 0 keeps the firmware's",
        's',
    ),
    ParamSpec(
        'current_lpf_tf_s',
        BRIDGE,
        FLOAT,
        1.0e-6,
        'firmware q-current low-pass time constant to set (MQF, >= 1e-6); < 0 keeps the '
        "firmware's",
        's',
    ),
    ParamSpec(
        'max_speed_rpm',
        BRIDGE,
        FLOAT,
        10000.0,
        'monitoring lines with a larger |speed| are dropped',
        'rpm',
    ),
    ParamSpec(
        'max_current_a',
        BRIDGE,
        FLOAT,
        50.0,
        'monitoring lines with a larger |i_q| are dropped',
        'A',
    ),
    ParamSpec('reply_timeout_s', BRIDGE, FLOAT, 0.5, 'wait for each configuration reply', 's'),
    ParamSpec(
        'boot_timeout_s',
        BRIDGE,
        FLOAT,
        10.0,
        'wait for a board that is booting (SimpleFOC init + alignment take 4-8 s)',
        's',
    ),
    ParamSpec(
        'serial_dtr',
        BRIDGE,
        BOOL,
        True,
        'DTR asserted after the port opens (as the OS and pyserial leave it; false only for a '
        'board that needs it low -- changing it can itself reset a board)',
    ),
    ParamSpec(
        'serial_rts', BRIDGE, BOOL, True, 'RTS asserted after the port opens (see serial_dtr)'
    ),
    ParamSpec(
        'reconnect_backoff_initial_s',
        BRIDGE,
        FLOAT,
        0.1,
        'first wait before reopening a lost port',
        's',
    ),
    ParamSpec('reconnect_backoff_max_s', BRIDGE, FLOAT, 2.0, 'the wait doubles up to this', 's'),
    ParamSpec(
        'rate_check_s',
        BRIDGE,
        FLOAT,
        0.5,
        'monitoring rate measured this long at each connection',
        's',
    ),
    ParamSpec(
        'rate_tolerance',
        BRIDGE,
        FLOAT,
        0.02,
        'the measured line rate must be within this fraction of sample_rate_hz, else no enable',
    ),
    ParamSpec(
        'sample_timeout_s',
        BRIDGE,
        FLOAT,
        0.1,
        'no monitoring line for this long while running: the board reset or stopped '
        '(configured again)',
        's',
    ),
    ParamSpec(
        'status_poll_s',
        BRIDGE,
        FLOAT,
        0.1,
        "ask the board's enable state (ME) this often while running",
        's',
    ),
    ParamSpec(
        'require_board_watchdog',
        BRIDGE,
        BOOL,
        True,
        "refuse a board whose sketch has no command watchdog (no reply to 'WT' at configure); "
        'false runs it with a warning at every activation and WARN on /diagnostics (the motor '
        'then keeps its last target whenever the host stops)',
    ),
    ParamSpec(
        'watchdog_keepalive_s',
        BRIDGE,
        FLOAT,
        0.025,
        "while running, write the board watchdog's keep-alive 'W' when no other line was "
        "written for this long; at most 1/4 of the board's timeout (read with 'WT')",
        's',
    ),
    ParamSpec(
        'current_sense_test_a',
        BRIDGE,
        FLOAT,
        1.0,
        'current-sense check at configure: a pulse of R_s x this many amperes for 10 monitoring '
        'lines, motor at rest; the board must report at least half of it (0: the old check, '
        'current_q exactly 0 in every line of the rate check)',
        'A',
    ),
    ParamSpec(
        'malformed_stream_samples',
        BRIDGE,
        INT,
        10,
        'this many monitoring lines in a row that are no valid sample (malformed, nan, out of '
        'range) while running are a latched fault: zero target, ME0; at configure at most 10 % '
        'of the rate-check lines may be invalid',
    ),
    ParamSpec(
        'follow_check_tolerance_v',
        BRIDGE,
        FLOAT,
        2.0,
        'drive check: residual of the q-axis voltage equation allowed beyond the relative part',
        'V',
    ),
    ParamSpec(
        'follow_check_relative',
        BRIDGE,
        FLOAT,
        0.3,
        'drive check: allowed residual as a fraction of |R i| + |L di/dt| + |n_p psi_f omega|',
    ),
    ParamSpec(
        'follow_check_samples',
        BRIDGE,
        INT,
        20,
        'drive check: this many consecutive samples over the bound are a drive fault (0: off)',
        'samples',
    ),
    ParamSpec(
        'follow_check_gain_tolerance',
        BRIDGE,
        FLOAT,
        0.3,
        'drive check: the drive gain estimated over follow_check_gain_samples (the response to '
        'u_q against the motor model) may be off 1 by this much (a supply setting above the bus)',
    ),
    ParamSpec(
        'follow_check_gain_samples',
        BRIDGE,
        INT,
        400,
        'drive check: samples per gain estimate (0.2 s at 2 kHz); a window with less than '
        'follow_check_tolerance_v rms is not judged',
    ),
    ParamSpec(
        'wait_for_subscribers',
        BRIDGE,
        INT,
        2,
        'enable the motor (and start the timeline) once this many subscribers listen to '
        'joint_states (observer + controller) and a u_q_command publisher exists',
    ),
    ParamSpec(
        'link_capacity_check',
        BRIDGE,
        BOOL,
        True,
        'refuse to start when the monitoring stream cannot fit baud_rate (false for native USB, '
        'whose baud rate is nominal)',
    ),
]

BRIDGE_SPECS = {
    s.name: s for s in _BRIDGE
}  # not in specs_for(): the offline simulator has no bridge

_DISTURBED = {'pmsm': [1, 2], 'robot_arm': [2, 3]}


def specs_for(model: str, disturbed_channels: list[int] | None = None) -> dict[str, ParamSpec]:
    """All parameter specs for a model, by name."""
    if model not in MODELS:
        raise ParameterError('model', f"unknown model {model!r}; known: {', '.join(MODELS)}")
    specs = list(_SHARED)
    if model == 'pmsm':
        specs += _PMSM_SHARED + _PMSM_CONTROLLER + _PMSM_PLANT
    else:
        specs += _GENERIC_SHARED + _GENERIC_CONTROLLER + _GENERIC_PLANT
    channels = _DISTURBED.get(model, disturbed_channels or [])
    specs += _observer_specs(channels) + _CONTROLLER + _NODES
    return {s.name: s for s in specs}


def read_params_file(path: str) -> dict[str, dict[str, Any]]:
    """Sections of a ROS parameters file: {section: {name: value}}."""
    try:
        with open(path, encoding='utf-8') as fh:
            doc = yaml.safe_load(fh)
    except OSError as exc:
        raise ParameterError('params_file', f'cannot read {path}: {exc.strerror}') from None
    except yaml.YAMLError as exc:
        raise ParameterError('params_file', f'{path} is not valid YAML: {exc}') from None
    if not isinstance(doc, dict):
        raise ParameterError('params_file', f"{path} must map node names to 'ros__parameters'")
    out = {}
    for section, body in doc.items():
        if not isinstance(body, dict) or 'ros__parameters' not in body:
            raise ParameterError(
                'params_file', f"section {section!r} of {path} has no 'ros__parameters'"
            )
        # "/**/controller" (any namespace), "/controller" and "controller" all name the controller
        name = str(section)
        key = SHARED if name in ('/**', '**') else name.split('/')[-1]
        out[key] = dict(body['ros__parameters'] or {})
    return out


def parse_set(assignment: str) -> tuple[str, Any]:
    """``NAME=VALUE`` with VALUE in YAML syntax (``m=0.4``, ``gain_K=[2.5, 3.0]``)."""
    if '=' not in assignment:
        raise ParameterError('--set', f'expected NAME=VALUE, got {assignment!r}')
    name, text = assignment.split('=', 1)
    name = name.strip()
    try:
        value = yaml.safe_load(text)
    except yaml.YAMLError:
        value = text
    if value is None:
        value = text
    return name, value


def _promote(spec: ParamSpec, value):
    """YAML writes 1 for 1.0 and [14, 5, 2] for floats; accept integers where floats are meant."""
    if spec.kind == FLOAT and isinstance(value, int) and not isinstance(value, bool):
        return float(value)
    if spec.kind == FLOATS and isinstance(value, list):
        return [float(v) if isinstance(v, int) and not isinstance(v, bool) else v for v in value]
    return value


def resolve(
    sections: dict[str, dict[str, Any]],
    overrides: dict[str, Any] | None = None,
    only_section: str | None = None,
) -> dict[str, Any]:
    """
    Merge defaults, file sections and overrides into one checked {name: value}.

    ``only_section``: a node's view (``/**`` plus its own section).  Unknown names
    in the file's sections for this model, and unknown overrides, are errors.
    """
    overrides = dict(overrides or {})
    merged: dict[str, Any] = {}
    for section, body in sections.items():
        if section not in (SHARED,) + NODE_SECTIONS:
            continue  # sections of other nodes (e.g. a bridge) are not ours
        merged.update({k: v for k, v in body.items() if k != 'use_sim_time'})
    model = overrides.get('model', merged.get('model', 'pmsm'))
    if not isinstance(model, str):
        raise ParameterError('model', f'must be a string, got {model!r}')
    disturbed = merged.get('disturbed_channels', overrides.get('disturbed_channels', []))
    channels = [i + 1 for i, d in enumerate(disturbed) if d] if isinstance(disturbed, list) else []
    specs = specs_for(model, channels)
    for section, body in sections.items():
        if section not in (SHARED,) + NODE_SECTIONS:
            continue
        for name in body:
            if name == 'use_sim_time':
                continue
            if name not in specs:
                raise ParameterError(
                    name, f'unknown parameter for model {model!r} (section {section!r})'
                )
            if specs[name].section != section and section != SHARED:
                raise ParameterError(
                    name, f'belongs in section {specs[name].section!r}, found in {section!r}'
                )
    for name in overrides:
        if name not in specs:
            raise ParameterError(name, f'unknown parameter for model {model!r}')
    merged.update(overrides)
    out = {}
    for name, spec in specs.items():
        if only_section is not None and spec.section not in (SHARED, only_section):
            continue
        out[name] = spec.coerce(_promote(spec, merged.get(name, spec.default)))
    return out
