# SPDX-FileCopyrightText: 2026 nt_event_control maintainers
# SPDX-License-Identifier: Apache-2.0

"""Shared fixtures: parameter dicts resolved from the shipped configuration files."""

import os

from nt_event_control.core.params import read_params_file
from nt_event_control.core.params import resolve
import pytest


ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
CONFIG = os.path.join(ROOT, 'config')


def load(name, **overrides):
    return resolve(read_params_file(os.path.join(CONFIG, name)), overrides)


@pytest.fixture
def pmsm_params():
    return load('pmsm.yaml')


@pytest.fixture
def arm_params():
    return load('robot_arm.yaml')


def pytest_configure(config):
    """Register the markers: ament lint (``-m linter`` runs them alone) and ``realtime``."""
    for name, text in (
        ('linter', 'a lint test (flake8, pep257, copyright)'),
        ('flake8', 'ament_flake8 with the stock ROS configuration'),
        ('pep257', 'ament_pep257 docstring style'),
        ('copyright', 'LICENSE file and SPDX headers'),
        (
            'realtime',
            'judges a loop that must keep a real-time rate: run without the coverage tracer',
        ),
    ):
        config.addinivalue_line('markers', f'{name}: {text}')
