# SPDX-FileCopyrightText: 2026 nt_event_control maintainers
# SPDX-License-Identifier: Apache-2.0

r"""
A SimpleFOC board in place of the simulated plant.

Bridge, observer and controller as three processes.

    ros2 launch nt_event_control simplefoc_bridge.launch.py
    ros2 launch nt_event_control simplefoc_bridge.launch.py port:=/dev/serial/by-id/usb-... \
        params_file:=/path/to.yaml
    ros2 launch nt_event_control simplefoc_bridge.launch.py activate:=true

The bridge is a managed node: by default it starts **unconfigured** (port closed, the motor as the
board left it at power-up, nothing sent) and is brought up by hand (README, "Lifecycle of the
bridge")::

    ros2 lifecycle set /bridge configure   # open the port, configure the board, ME0
    ros2 lifecycle set /bridge activate    # ME1 once observer and controller are there

``activate:=true`` sets the bridge's ``autostart`` instead: configure and activate at start.
Observer and controller start active (their ``autostart`` is true).

Every node reads ``params_file`` (default: the installed ``config/simplefoc.yaml``; sections
``/**/bridge``, ``/**/observer``, ``/**/controller`` plus ``/**``); one that does not exist
is rejected before any process starts.  No simulated time: the stamps of ``joint_states`` are
the bridge's sample instants.  Stop with Ctrl-C: the bridge sends a zero target, disables the
motor and closes the port before it exits, however many stop signals it receives.  The launch
shuts down when the bridge exits, or when the observer or the controller exits with an error
(the bridge then stops the motor as on Ctrl-C).
"""

from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument
from launch.actions import OpaqueFunction
from launch.substitutions import LaunchConfiguration
from nt_event_control.launching import bridge_arguments
from nt_event_control.launching import bridge_overrides
from nt_event_control.launching import existing_params_file
from nt_event_control.launching import loop_node
from nt_event_control.launching import shipped_config
from nt_event_control.launching import shutdown_on_exit
from nt_event_control.launching import sigint_to_launch_only


def launch_setup(context):
    """Return the shutdown rules, then observer, controller and bridge."""
    namespace = LaunchConfiguration('namespace').perform(context)
    params_file = existing_params_file(LaunchConfiguration('params_file').perform(context))
    bridge = loop_node('bridge', namespace, [params_file, bridge_overrides(context)])
    observer = loop_node('observer', namespace, [params_file])
    controller = loop_node('controller', namespace, [params_file])
    return [
        shutdown_on_exit(bridge, 'the bridge exited', errors_only=False),
        shutdown_on_exit(observer, 'the observer failed', errors_only=True),
        shutdown_on_exit(controller, 'the controller failed', errors_only=True),
        observer,
        controller,
        bridge,
    ]


def generate_launch_description():
    sigint_to_launch_only()
    return LaunchDescription(
        [
            DeclareLaunchArgument(
                'params_file',
                default_value=shipped_config('simplefoc.yaml'),
                description='parameters file with bridge/observer/controller sections',
            ),
            *bridge_arguments(
                'bring the bridge up to active (motor enabled once the loop is there) at start; '
                'false: it waits unconfigured for ros2 lifecycle set'
            ),
            DeclareLaunchArgument(
                'namespace', default_value='', description='ROS namespace of the three nodes'
            ),
            OpaqueFunction(function=launch_setup),
        ]
    )
