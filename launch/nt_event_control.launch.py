# SPDX-FileCopyrightText: 2026 nt_event_control maintainers
# SPDX-License-Identifier: Apache-2.0

r"""
Plant, observer and controller of nt_event_control as three processes.

    ros2 launch nt_event_control nt_event_control.launch.py
    ros2 launch nt_event_control nt_event_control.launch.py namespace:=motor1 \
        params_file:=/path/to.yaml

Every node reads ``params_file`` (default: the installed ``config/pmsm.yaml``), whose
sections are ``/**/plant``, ``/**/observer``, ``/**/controller`` (any namespace) plus ``/**``.
The observer and controller run on the plant's ``/clock`` (``use_sim_time``).  When the
plant has simulated ``duration_s`` it exits, and the launch shuts the others down
(SIGINT), so each logs its summary.

``namespace`` applies to all three (a section written ``plant:`` would match only ``/plant``,
which is why the shipped files use ``/**/plant:``).  ``/clock`` stays global: run one
namespaced loop per ROS domain.
"""

import os

from ament_index_python.packages import get_package_share_directory
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument
from launch.actions import EmitEvent
from launch.actions import OpaqueFunction
from launch.actions import RegisterEventHandler
from launch.event_handlers import OnProcessExit
from launch.events import Shutdown
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node


PACKAGE = 'nt_event_control'


def node(executable: str, namespace: str, params_file: str, sim_time: bool) -> Node:
    """One node of the loop; its name is its executable's (= its params-file section)."""
    parameters = [params_file] + ([{'use_sim_time': True}] if sim_time else [])
    return Node(
        package=PACKAGE,
        executable=executable,
        name=executable,
        namespace=namespace,
        parameters=parameters,
        output='screen',
        emulate_tty=True,
    )


def launch_setup(context):
    """Return the three nodes, and a shutdown of the launch once the plant has finished its run."""
    namespace = LaunchConfiguration('namespace').perform(context)
    params_file = LaunchConfiguration('params_file').perform(context)
    plant = node('plant', namespace, params_file, sim_time=False)
    observer = node('observer', namespace, params_file, sim_time=True)
    controller = node('controller', namespace, params_file, sim_time=True)
    stop = RegisterEventHandler(
        OnProcessExit(
            target_action=plant,
            on_exit=[EmitEvent(event=Shutdown(reason='the plant finished its run'))],
        )
    )
    return [observer, controller, plant, stop]


def generate_launch_description():
    default_params = os.path.join(get_package_share_directory(PACKAGE), 'config', 'pmsm.yaml')
    return LaunchDescription(
        [
            DeclareLaunchArgument(
                'params_file',
                default_value=default_params,
                description='parameters file with plant/observer/controller sections',
            ),
            DeclareLaunchArgument(
                'namespace',
                default_value='',
                description='ROS namespace of the three nodes (empty: none)',
            ),
            OpaqueFunction(function=launch_setup),
        ]
    )
