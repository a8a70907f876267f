# SPDX-FileCopyrightText: 2026 nt_event_control maintainers
# SPDX-License-Identifier: Apache-2.0

from glob import glob
import os
import xml.etree.ElementTree as ET

from setuptools import find_packages
from setuptools import setup


package_name = 'nt_event_control'
# the one source of the version: package.xml (CHANGELOG.rst's newest entry must match it)
version = ET.parse(
    os.path.join(os.path.dirname(os.path.abspath(__file__)), 'package.xml')
).findtext('version')
test_requires = ['pytest', 'hypothesis', 'coverage', 'lxml', 'PyYAML', 'mcap-ros2-support']

setup(
    name=package_name,
    version=version,
    packages=find_packages(exclude=['test']),
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
        (
            os.path.join('share', package_name, 'config'),
            sorted(
                glob(os.path.join('config', '*.yaml')) + glob(os.path.join('config', '*.xml'))
            ),
        ),
        (
            os.path.join('share', package_name, 'launch'),
            sorted(glob(os.path.join('launch', '*.py'))),
        ),
        (
            os.path.join('share', package_name, 'security'),
            sorted(glob(os.path.join('security', '*.xml'))),
        ),
        (
            os.path.join('share', package_name, 'firmware', 'nt_event_control_board'),
            [os.path.join('firmware', 'nt_event_control_board', 'nt_event_control_board.ino')],
        ),
    ],
    install_requires=['setuptools'],
    zip_safe=True,
    maintainer='nt_event_control maintainers',
    maintainer_email='maintainers@nt-event-control.invalid',
    description='Event-based control: rclpy nodes (plant, observer, '
    'controller, sim) around a ROS-free numerical core.',
    license='Apache-2.0',
    # tests_require is ignored by setuptools >= 72; colcon test and pip read extras_require
    tests_require=test_requires,
    extras_require={
        'test': test_requires,
        # the sweep on a Dask cluster (--scheduler); not needed otherwise
        'distributed': ['dask==2026.8.0', 'distributed==2026.8.0'],
    },
    entry_points={
        'console_scripts': [
            'plant = nt_event_control.nodes.entry:plant',
            'observer = nt_event_control.nodes.entry:observer',
            'controller = nt_event_control.nodes.entry:controller',
            'sim = nt_event_control.nodes.sim_main:main',
            'offline = nt_event_control.offline:main',
            'sweep = nt_event_control.sweep:main',
            'bridge = nt_event_control.nodes.entry:bridge',
            'simplefoc_sim = nt_event_control.simplefoc.sim_device:main',
            'recorder = nt_event_control.nodes.entry:recorder',
            'composed = nt_event_control.nodes.entry:composed',
            'composed_bridge = nt_event_control.nodes.entry:composed_bridge',
            'identify = nt_event_control.identify:main',
        ],
    },
)
