# SPDX-FileCopyrightText: 2026 nt_event_control maintainers
# SPDX-License-Identifier: Apache-2.0

r"""
A SimpleFOC board in place of the simulated plant.

Bridge, observer and controller as three processes.

    ros2 launch nt_event_control simplefoc_bridge.launch.py
    ros2 launch nt_event_control simplefoc_bridge.launch.py port:=/dev/serial/by-id/usb-... \
        params_file:=/path/to.yaml

Every node reads ``params_file`` (default: the installed ``config/simplefoc.yaml``; sections
``/**/bridge``, ``/**/observer``, ``/**/controller`` plus ``/**``).  No simulated time: the
stamps of ``joint_states`` are the bridge's sample instants.  Stop with Ctrl-C: the bridge
sends a zero target, disables the motor and closes the port before it exits.
"""

import os

from ament_index_python.packages import get_package_share_directory
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument
from launch.actions import OpaqueFunction
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node


PACKAGE = 'nt_event_control'


def launch_setup(context):
    namespace = LaunchConfiguration('namespace').perform(context)
    params_file = LaunchConfiguration('params_file').perform(context)
    port = LaunchConfiguration('port').perform(context)
    bridge_params = [params_file] + ([{'port': port}] if port else [])
    return [
        Node(
            package=PACKAGE,
            executable=name,
            name=name,
            namespace=namespace,
            output='screen',
            emulate_tty=True,
            parameters=bridge_params if name == 'bridge' else [params_file],
        )
        for name in ('observer', 'controller', 'bridge')
    ]


def generate_launch_description():
    default_params = os.path.join(get_package_share_directory(PACKAGE), 'config', 'simplefoc.yaml')
    return LaunchDescription(
        [
            DeclareLaunchArgument(
                'params_file',
                default_value=default_params,
                description='parameters file with bridge/observer/controller sections',
            ),
            DeclareLaunchArgument(
                'port',
                default_value='',
                description="serial device of the board (empty: the file's bridge.port)",
            ),
            DeclareLaunchArgument(
                'namespace', default_value='', description='ROS namespace of the three nodes'
            ),
            OpaqueFunction(function=launch_setup),
        ]
    )
