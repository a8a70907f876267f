# SPDX-FileCopyrightText: 2026 nt_event_control maintainers
# SPDX-License-Identifier: Apache-2.0

"""
What the package's launch files share: the params-file check and the shutdown rules.

Imported by ``launch/*.launch.py`` only (it needs ``launch`` and ``launch_ros``, which a ROS 2
install has and the PyPI wheels used for the tests here do not).
"""

import os

from ament_index_python.packages import get_package_share_directory
from launch.actions import DeclareLaunchArgument
from launch.actions import EmitEvent
from launch.actions import RegisterEventHandler
from launch.event_handlers import OnProcessExit
from launch.events import Shutdown
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node


PACKAGE = 'nt_event_control'


def shipped_config(name: str) -> str:
    """Return the installed path of a shipped parameters file."""
    return os.path.join(get_package_share_directory(PACKAGE), 'config', name)


def existing_params_file(path: str) -> str:
    """
    Return ``path`` if it is a file, else raise: the launch stops before starting anything.

    launch_ros itself only warns about a missing file and starts the nodes without it.
    """
    if not os.path.isfile(path):
        shipped = os.path.dirname(shipped_config('pmsm.yaml'))
        raise RuntimeError(f'params_file {path!r} not found; the shipped files are in {shipped}')
    return path


def launch_bool(name: str, text: str) -> bool:
    """Return a launch argument given as true/false; anything else stops the launch, naming it."""
    value = text.strip().lower()
    if value not in ('true', 'false'):
        raise RuntimeError(f'launch argument {name}:={text!r}: must be true or false')
    return value == 'true'


def bridge_arguments(activate_description: str) -> list:
    """Return the bridge's launch arguments ``port`` and ``activate``."""
    return [
        DeclareLaunchArgument(
            'port',
            default_value='',
            description="serial device of the board (empty: the file's bridge.port)",
        ),
        DeclareLaunchArgument(
            'activate',
            default_value='false',
            choices=['true', 'false'],
            description=activate_description,
        ),
    ]


def bridge_overrides(context) -> dict:
    """Return the bridge's parameters from ``port`` and ``activate`` (``autostart``, ``port``)."""
    port = LaunchConfiguration('port').perform(context)
    activate = launch_bool('activate', LaunchConfiguration('activate').perform(context))
    return {'autostart': activate, **({'port': port} if port else {})}


def shutdown_on_exit(action, reason: str, errors_only: bool) -> RegisterEventHandler:
    """Shut the launch down when ``action`` exits (``errors_only``: with a status other than 0)."""

    def on_exit(event, context):
        if errors_only and event.returncode == 0:
            return None
        return [EmitEvent(event=Shutdown(reason=f'{reason} (exit status {event.returncode})'))]

    return RegisterEventHandler(OnProcessExit(target_action=action, on_exit=on_exit))


def loop_node(executable: str, namespace: str, parameters: list) -> Node:
    """
    One node of the loop; its name is its executable's (= its params-file section).

    Its SROS2 enclave is ``/nt_event_control/<executable>`` (security/nt_event_control.policy.xml);
    rcl uses it only when ROS_SECURITY_ENABLE=true.
    """
    return Node(
        package=PACKAGE,
        executable=executable,
        name=executable,
        namespace=namespace,
        parameters=parameters,
        ros_arguments=['--enclave', f'/{PACKAGE}/{executable}'],
        output='screen',
        emulate_tty=True,
    )


def composed_process(executable: str, namespace: str, params_file: str, overrides=None) -> Node:
    """
    Return the process of several of the loop's nodes (``composed``, ``composed_bridge``).

    No ``name``: launch_ros would remap every node of the process to it; each node keeps its
    own (= its params-file section).  ``overrides``: {node: {parameter: value}}, given as
    ``-p node:parameter:=value`` (launch_ros's dict parameters would apply to every node of the
    process).  Its SROS2 enclave is ``/nt_event_control/composed``.
    """
    args = ['--enclave', f'/{PACKAGE}/composed']
    for node, values in (overrides or {}).items():
        for name, value in values.items():
            text = str(value).lower() if isinstance(value, bool) else str(value)
            args += ['-p', f'{node}:{name}:={text}']
    return Node(
        package=PACKAGE,
        executable=executable,
        namespace=namespace,
        parameters=[params_file],
        ros_arguments=args,
        output='screen',
        emulate_tty=True,
    )
