# SPDX-FileCopyrightText: 2026 nt_event_control maintainers
# SPDX-License-Identifier: Apache-2.0

"""
Node parameters: declared from the core's parameter schema, with descriptors and ranges.

Every node declares its parameters here (:func:`declare_core_parameters`), so that a value
enters through the same checks as offline (``core/params.py``) and a bad one stops the node
with one line naming it (:class:`StartupError`).
"""

from __future__ import annotations

import os

from rcl_interfaces.msg import FloatingPointRange
from rcl_interfaces.msg import IntegerRange
from rcl_interfaces.msg import ParameterDescriptor
from rcl_interfaces.msg import ParameterType
from rcl_interfaces.msg import SetParametersResult
from rclpy.exceptions import InvalidParameterValueException
from rclpy.exceptions import ParameterUninitializedException
from rclpy.parameter import Parameter

from ..core.errors import ParameterError
from ..core.params import BOOL
from ..core.params import BOOLS
from ..core.params import FLOAT
from ..core.params import FLOATS
from ..core.params import INT
from ..core.params import MODELS
from ..core.params import ParamSpec
from ..core.params import SHARED
from ..core.params import specs_for
from ..core.params import STR
from ..core.params import STRS


_ROS_TYPE = {
    FLOAT: ParameterType.PARAMETER_DOUBLE,
    INT: ParameterType.PARAMETER_INTEGER,
    STR: ParameterType.PARAMETER_STRING,
    BOOL: ParameterType.PARAMETER_BOOL,
    FLOATS: ParameterType.PARAMETER_DOUBLE_ARRAY,
    STRS: ParameterType.PARAMETER_STRING_ARRAY,
    BOOLS: ParameterType.PARAMETER_BOOL_ARRAY,
}


_PY_TYPE = {
    FLOAT: Parameter.Type.DOUBLE,
    INT: Parameter.Type.INTEGER,
    STR: Parameter.Type.STRING,
    BOOL: Parameter.Type.BOOL,
    FLOATS: Parameter.Type.DOUBLE_ARRAY,
    STRS: Parameter.Type.STRING_ARRAY,
    BOOLS: Parameter.Type.BOOL_ARRAY,
}


PACKAGE = 'nt_event_control'


class StartupError(RuntimeError):
    """A node cannot start; the message is the one line to print."""


def shipped_config_dir() -> str | None:
    """
    Return the directory of the shipped parameter files, or None.

    On an installed package it is ``$(ros2 pkg prefix --share nt_event_control)/config``
    (found through the ament index); run from a source checkout, the checkout's ``config/``.
    """
    try:
        from ament_index_python.packages import get_package_share_directory

        installed = os.path.join(get_package_share_directory(PACKAGE), 'config')
        if os.path.isdir(installed):
            return installed
    except Exception:  # not installed, or no ament index on this path
        pass
    here = os.path.dirname(os.path.abspath(__file__))
    source = os.path.join(os.path.dirname(os.path.dirname(here)), 'config')
    return source if os.path.isfile(os.path.join(source, 'pmsm.yaml')) else None


def shipped_files_text() -> str:
    """Say where the shipped parameter files are, for an error message."""
    where = shipped_config_dir()
    if where is None:
        return (
            'the shipped files are in $(ros2 pkg prefix --share nt_event_control)/config '
            '(package not found on this path)'
        )
    names = ', '.join(sorted(f for f in os.listdir(where) if f.endswith('.yaml')))
    return f'the shipped files are in {where}: {names}'


def params_file_arguments(argv: list, default_name: str) -> tuple[list, str]:
    """
    Check the ``--params-file`` arguments of a command line before rcl reads them.

    Every named file must exist: otherwise :class:`StartupError` with one line naming it and
    where the shipped files are (rcl would print a traceback).  With none named, the shipped
    ``default_name`` is put first, so that ``-p`` values on the command line still outrank it.
    Returns ``(argv, note)``; ``note`` is the line that says the default was used ('' otherwise).
    """
    named = []
    in_ros = False
    for i, arg in enumerate(argv):
        if arg == '--ros-args':
            in_ros = True
        elif arg == '--':
            in_ros = False
        elif in_ros and arg == '--params-file':
            if i + 1 >= len(argv):
                raise StartupError('--params-file needs a file name; ' + shipped_files_text())
            named.append(argv[i + 1])
    for path in named:
        if not os.path.isfile(path):
            relative = '' if os.path.isabs(path) else f' (relative to {os.getcwd()})'
            raise StartupError(
                f'parameters file {path!r} not found{relative}; {shipped_files_text()}'
            )
    if named:
        return list(argv), ''
    where = shipped_config_dir()
    default = os.path.join(where, default_name) if where else None
    if default is None or not os.path.isfile(default):
        raise StartupError(
            f'no --params-file given and the shipped default {default_name} is not found; '
            + shipped_files_text()
        )
    # first, so that the command line's own -p values outrank the file's (rcl: later wins)
    rest = list(argv[1:])
    if rest[:1] == ['--ros-args']:
        rest = rest[1:]
    elif rest:
        rest = ['--'] + rest  # ends the ROS arguments before the program's own
    return (
        list(argv[:1]) + ['--ros-args', '--params-file', default] + rest,
        f'no --params-file given: using the shipped default {default}',
    )


def descriptor(spec: ParamSpec) -> ParameterDescriptor:
    text = spec.description + (f' [{spec.unit}]' if spec.unit else '')
    if not spec.live:
        text += ' (read at start)'
    d = ParameterDescriptor(
        name=spec.name,
        type=_ROS_TYPE[spec.kind],
        description=text,
        read_only=not spec.live,
        dynamic_typing=False,
    )
    if spec.kind == FLOAT and spec.name in _FLOAT_RANGES:
        lo, hi = _FLOAT_RANGES[spec.name]
        d.floating_point_range = [FloatingPointRange(from_value=lo, to_value=hi, step=0.0)]
    if spec.kind == INT and spec.name in _INT_RANGES:
        lo, hi = _INT_RANGES[spec.name]
        d.integer_range = [IntegerRange(from_value=lo, to_value=hi, step=1)]
    return d


# Ranges shown to users through `ros2 param describe`; the core still checks every rule.
_FLOAT_RANGES = {
    'm': (0.0, 1e3),
    'm_bar': (0.0, 1e3),
    'real_time_factor': (1e-6, 1e3),
    'watchdog_keepalive_s': (1e-3, 10.0),
}


_INT_RANGES = {'clock_every_samples': (1, 1_000_000), 'malformed_stream_samples': (1, 1_000_000)}


def declare_core_parameters(node, section: str, extra: list[ParamSpec] = ()) -> dict:
    """
    Declare ``model``, then every spec of ``section`` and ``/**``, then ``extra``.

    ``model`` is declared first (the nodes drive the PMSM only).

    Returns the values as a plain dict.  Type errors (a string where a number is
    expected) surface here as StartupError naming the parameter.
    """
    try:
        node.declare_parameter(
            'model',
            'pmsm',
            ParameterDescriptor(
                name='model',
                type=ParameterType.PARAMETER_STRING,
                read_only=True,
                description='plant model; the ROS nodes support pmsm (read at start)',
            ),
        )
        model = node.get_parameter('model').value
    except Exception as err:  # rclpy raises several types for wrong override types
        raise StartupError(f"parameter 'model': {err}") from None
    if model != 'pmsm':
        raise StartupError(
            f"parameter 'model': the ROS nodes drive the PMSM only (other models run "
            f'offline), got {model!r}'
        )
    specs = [
        s
        for s in specs_for(model).values()
        if s.section in (SHARED, section) and s.name != 'model'
    ]
    values = {'model': model}
    for spec in list(specs) + list(extra):
        try:
            if spec.kind in (FLOATS, STRS, BOOLS) and not spec.default:
                node.declare_parameter(spec.name, _PY_TYPE[spec.kind], descriptor(spec))
            else:
                node.declare_parameter(spec.name, spec.default, descriptor(spec))
            try:
                value = node.get_parameter(spec.name).value
            except ParameterUninitializedException:
                value = None  # an empty array: the spec's default applies
        except Exception as err:
            raise StartupError(f"parameter '{spec.name}': {_type_message(err, spec)}") from None
        value = spec.default if value is None else _plain(value)
        try:
            values[spec.name] = spec.coerce(value)
        except ParameterError as err:
            raise StartupError(str(err)) from None
    _warn_unused_overrides(node)
    return values


def declare_node_parameter(node, descriptor: ParameterDescriptor, default, rule: str):
    """
    Declare a node-only parameter (not in the core's schema) and return its value.

    rclpy raises several exception types for an override it refuses (range, type); each becomes
    one :class:`StartupError` line naming the parameter, its ``rule`` and rclpy's first line.
    """
    try:
        node.declare_parameter(descriptor.name, default, descriptor)
    except Exception as err:  # rclpy raises several types (range, type) for a bad override
        text = str(err).splitlines()[0] if str(err) else type(err).__name__
        raise StartupError(f"parameter '{descriptor.name}': {rule} ({text})") from None
    return node.get_parameter(descriptor.name).value


def unused_overrides(node) -> list:
    """
    Names given a value (params file or -p) that the node never declared; rclpy ignores them.

    The schema's shared parameters (a params file's ``/**`` section, meant for every node of the
    loop) are not counted: a node that takes none of them, the recorder, ignores them by design.
    """
    overrides = getattr(node, '_parameter_overrides', {})  # rclpy keeps them here (Jazzy)
    shared = {s.name for m in MODELS for s in specs_for(m).values() if s.section == SHARED}
    return sorted(n for n in overrides if not node.has_parameter(n) and n not in shared)


def _warn_unused_overrides(node) -> None:
    """
    Say once per name that a given value is ignored.

    That way nothing given is dropped without a word.
    """
    for name in unused_overrides(node):
        node.get_logger().warning(
            f"parameter '{name}' is not a parameter of node '{node.get_name()}': its "
            f"value is ignored (a typo, or meant for another node's section?)"
        )


def _type_message(err: Exception, spec: ParamSpec) -> str:
    text = str(err).splitlines()[0] if str(err) else type(err).__name__
    ranges = descriptor(spec).floating_point_range or descriptor(spec).integer_range
    if isinstance(err, InvalidParameterValueException) and ranges:
        # the value has the right type; rclpy refused it against the descriptor's range
        return f'must be in [{ranges[0].from_value}, {ranges[0].to_value}] ({text})'
    return f'must be of type {spec.kind} ({text})'


def set_parameters_result(ok: bool, reason: str = '') -> SetParametersResult:
    return SetParametersResult(successful=ok, reason=reason)


def parameter_values(params) -> dict:
    """{name: python value} of a list of rclpy Parameters (arrays as lists)."""
    return {p.name: _plain(p.value) for p in params}


def _plain(value):
    """Rclpy returns arrays as array.array or tuples; the core takes lists."""
    if hasattr(value, 'tolist'):
        return value.tolist()
    if isinstance(value, tuple):
        return list(value)
    return value
