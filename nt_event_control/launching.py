# SPDX-FileCopyrightText: 2026 nt_event_control maintainers
# SPDX-License-Identifier: Apache-2.0

"""
What the package's launch files share: the params-file check and the shutdown rules.

Imported by ``launch/*.launch.py`` only: it needs ``launch`` and ``launch_ros``, which a ROS 2
install has (they have no PyPI wheels; doc/ros_tools_testing.md says how the tests get them).
"""

import os
import signal
import tempfile
import threading

from ament_index_python.packages import get_package_share_directory
from launch.actions import DeclareLaunchArgument
from launch.actions import EmitEvent
from launch.actions import RegisterEventHandler
from launch.event_handlers import OnProcessExit
from launch.events import Shutdown
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node
import yaml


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


def sigint_to_launch_only() -> None:
    """
    In the ``ros2 launch`` process, let SIGINT reach launch's own handling only.

    launch handles SIGINT through ``signal.set_wakeup_fd`` (its AsyncSafeSignalManager) and
    leaves Python's default handler in place, which raises KeyboardInterrupt wherever the main
    thread is.  A second SIGINT soon after the first (a process group's SIGINT twice, what
    ``timeout -s INT`` or a service manager sends) raised it inside one of launch's tasks
    (``TimerAction._wait_to_fire_event``: "Task exception was never retrieved"), and ``ros2
    launch`` stayed alive after all its nodes had ended.  A Python handler that does nothing keeps
    the C-level handler, so every SIGINT still reaches launch's manager through the wakeup fd
    ("user interrupted with ctrl-c"), and none raises.  Called by each launch file while it is
    loaded (launch loads them in its main thread; elsewhere it does nothing).
    """
    if threading.current_thread() is threading.main_thread():
        signal.signal(signal.SIGINT, lambda signum, frame: None)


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


class NodeFailed(RuntimeError):
    """A node of the launch exited with a status other than 0."""


def shutdown_on_exit(action, reason: str, errors_only: bool) -> RegisterEventHandler:
    """
    Shut the launch down when ``action`` exits (``errors_only``: with a status other than 0).

    A status other than 0 is raised as :class:`NodeFailed` from the event handler: launch's
    ``LaunchService.run`` catches an exception of an action or event handler, logs it (``Caught
    exception in launch ...: <reason> (exit status N)``), shuts the launch down as a ``Shutdown``
    event would (every other node gets SIGINT) and returns 1, so ``ros2 launch`` exits 1 and a
    service manager or a script sees the failure.  A ``Shutdown`` event alone ends the launch
    with 0.
    """

    def on_exit(event, context):
        if event.returncode != 0:
            raise NodeFailed(f'{reason} (exit status {event.returncode})')
        if errors_only:
            return None
        return [EmitEvent(event=Shutdown(reason=f'{reason} (exit status 0)'))]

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


def overrides_file(namespace: str, overrides: dict) -> str:
    """
    Write ``overrides`` ({node: {parameter: value}}) as a parameters file; return its path.

    Each section is the node's fully qualified name, as launch_ros writes a node's dict
    parameters: given after ``params_file`` it wins over every entry of that file for the node
    (rcl applies the sections in the order they first appear, a later file's value replacing an
    earlier one's in the same section).  ``-p node:name:=value`` before ``--params-file`` (what
    launch_ros makes of ``ros_arguments``) would lose to the file's ``/**/node`` section.
    """
    prefix = '/' + namespace.strip('/') if namespace.strip('/') else ''
    doc = {f'{prefix}/{node}': {'ros__parameters': dict(v)} for node, v in overrides.items()}
    with tempfile.NamedTemporaryFile(
        mode='w', prefix='nt_event_control_overrides_', suffix='.yaml', delete=False
    ) as fh:
        yaml.safe_dump(doc, fh, default_flow_style=False)
    return fh.name


def composed_process(executable: str, namespace: str, params_file: str, overrides=None) -> Node:
    """
    Return the process of several of the loop's nodes (``composed``, ``composed_bridge``).

    No ``name``: launch_ros would remap every node of the process to it; each node keeps its
    own (= its params-file section).  ``overrides``: {node: {parameter: value}}, given in a
    parameters file after ``params_file`` (:func:`overrides_file`; launch_ros's dict parameters
    would apply to every node of the process).  SROS2 enclave: ``/nt_event_control/composed``.
    """
    parameters = [params_file]
    if overrides:
        parameters.append(overrides_file(namespace, overrides))
    return Node(
        package=PACKAGE,
        executable=executable,
        namespace=namespace,
        parameters=parameters,
        ros_arguments=['--enclave', f'/{PACKAGE}/composed'],
        output='screen',
        emulate_tty=True,
    )
