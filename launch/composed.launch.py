# SPDX-FileCopyrightText: 2026 nt_event_control maintainers
# SPDX-License-Identifier: Apache-2.0

r"""
Observer and controller in one process, with the SimpleFOC bridge in it too by default.

    ros2 launch nt_event_control composed.launch.py port:=/dev/serial/by-id/usb-...
    ros2 launch nt_event_control composed.launch.py activate:=true
    ros2 launch nt_event_control composed.launch.py bridge:=false \
        params_file:=$(ros2 pkg prefix --share nt_event_control)/config/pmsm.yaml

``bridge:=true`` (the default, the recommended hardware setup: doc/ros_interface.md):
one process, ``composed_bridge``, runs bridge, observer and controller on one executor; the
bridge is managed as in ``simplefoc_bridge.launch.py`` (``activate:=true`` configures and
activates it at start, else ``ros2 lifecycle set /bridge configure`` / ``activate``).
``bridge:=false``: one process, ``composed``, runs observer and controller only, for a plant or
bridge that runs elsewhere (``ros2 run nt_event_control plant`` with ``pmsm.yaml``).

Every node reads ``params_file`` (default: the installed ``config/simplefoc.yaml``), each its
own section; one that does not exist is rejected before anything starts.  The launch shuts
down when the process exits (a stop, the bridge finished, a bad parameter).
"""

from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument
from launch.actions import OpaqueFunction
from launch.substitutions import LaunchConfiguration
from nt_event_control.launching import bridge_arguments
from nt_event_control.launching import bridge_overrides
from nt_event_control.launching import composed_process
from nt_event_control.launching import existing_params_file
from nt_event_control.launching import launch_bool
from nt_event_control.launching import shipped_config
from nt_event_control.launching import shutdown_on_exit
from nt_event_control.launching import sigint_to_launch_only


def launch_setup(context):
    """Return the shutdown rule, then the one process."""
    namespace = LaunchConfiguration('namespace').perform(context)
    params_file = existing_params_file(LaunchConfiguration('params_file').perform(context))
    with_bridge = launch_bool('bridge', LaunchConfiguration('bridge').perform(context))
    # the bridge's own parameters only (observer and controller start active)
    overrides = {'bridge': bridge_overrides(context)} if with_bridge else {}
    executable = 'composed_bridge' if with_bridge else 'composed'
    process = composed_process(executable, namespace, params_file, overrides)
    return [shutdown_on_exit(process, f'{executable} exited', errors_only=False), process]


def generate_launch_description():
    sigint_to_launch_only()
    return LaunchDescription(
        [
            DeclareLaunchArgument(
                'params_file',
                default_value=shipped_config('simplefoc.yaml'),
                description='parameters file with bridge/observer/controller sections',
            ),
            DeclareLaunchArgument(
                'bridge',
                default_value='true',
                choices=['true', 'false'],
                description='run the SimpleFOC bridge in the process too',
            ),
            *bridge_arguments('bring the bridge up to active at start (bridge:=true only)'),
            DeclareLaunchArgument(
                'namespace', default_value='', description='ROS namespace of the nodes'
            ),
            OpaqueFunction(function=launch_setup),
        ]
    )
