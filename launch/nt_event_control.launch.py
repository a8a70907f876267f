# SPDX-FileCopyrightText: 2026 nt_event_control maintainers
# SPDX-License-Identifier: Apache-2.0

r"""
Plant, observer and controller of nt_event_control as three processes.

    ros2 launch nt_event_control nt_event_control.launch.py
    ros2 launch nt_event_control nt_event_control.launch.py namespace:=motor1 \
        params_file:=/path/to.yaml

Every node reads ``params_file`` (default: the installed ``config/pmsm.yaml``), whose
sections are ``/**/plant``, ``/**/observer``, ``/**/controller`` (any namespace) plus ``/**``.
A ``params_file`` that does not exist is rejected before any process starts (launch_ros alone
would warn and start the nodes without it).  The observer and controller run on the plant's
``/clock`` (``use_sim_time``).

Shutdown: when the plant has simulated ``duration_s`` it exits, and the launch stops the others
(SIGINT), so each logs its summary; the launch also shuts down when the plant fails or when the
observer or the controller exits with an error (a bad parameter: status 2), rather than leave a
loop waiting for a node that is gone.  Ctrl-C stops every node once, however many stop signals
each receives.

``namespace`` applies to all three (a section written ``plant:`` would match only ``/plant``,
which is why the shipped files use ``/**/plant:``).  ``/clock`` stays global: run one
namespaced loop per ROS domain.
"""

from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument
from launch.actions import OpaqueFunction
from launch.substitutions import LaunchConfiguration
from nt_event_control.launching import existing_params_file
from nt_event_control.launching import loop_node
from nt_event_control.launching import shipped_config
from nt_event_control.launching import shutdown_on_exit
from nt_event_control.launching import sigint_to_launch_only


def launch_setup(context):
    """Return the shutdown rules, then the three nodes."""
    namespace = LaunchConfiguration('namespace').perform(context)
    params_file = existing_params_file(LaunchConfiguration('params_file').perform(context))
    sim_time = [params_file, {'use_sim_time': True}]
    plant = loop_node('plant', namespace, [params_file])
    observer = loop_node('observer', namespace, sim_time)
    controller = loop_node('controller', namespace, sim_time)
    return [
        shutdown_on_exit(plant, 'the plant exited', errors_only=False),
        shutdown_on_exit(observer, 'the observer failed', errors_only=True),
        shutdown_on_exit(controller, 'the controller failed', errors_only=True),
        observer,
        controller,
        plant,
    ]


def generate_launch_description():
    sigint_to_launch_only()
    return LaunchDescription(
        [
            DeclareLaunchArgument(
                'params_file',
                default_value=shipped_config('pmsm.yaml'),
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
