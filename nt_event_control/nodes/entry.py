# SPDX-FileCopyrightText: 2026 nt_event_control maintainers
# SPDX-License-Identifier: Apache-2.0

"""
The node executables' entry points: a stop signal is a request from the first instant.

A console script imports its module before it calls ``main``, and the nodes' modules import
rclpy, numpy, scipy and sympy: seconds on a loaded host.  A SIGINT in that time (a launch
stopped while it starts) raised KeyboardInterrupt inside an import and the node died with -2,
no summary.  Here the stop handler (:class:`.stop.StopRequest`) is installed first and the
module imported after; the runner takes over the signals received meanwhile, builds the node
and stops it at once: exit 0 with its summary.  This module imports nothing heavy.
"""

import importlib

from . import stop as _stop

# called after the handler is installed and before the node's module is imported (tests)
before_import = None


def _run(module: str, function: str = 'main') -> int:
    request = _stop.StopRequest()
    request.install()
    _stop.early = request
    if before_import is not None:
        before_import()
    return getattr(importlib.import_module(f'{__package__}.{module}'), function)()


def plant() -> int:
    return _run('plant_node')


def observer() -> int:
    return _run('observer_node')


def controller() -> int:
    return _run('controller_node')


def bridge() -> int:
    return _run('bridge_node')


def recorder() -> int:
    return _run('recorder')


def composed() -> int:
    return _run('composed')


def composed_bridge() -> int:
    return _run('composed', 'main_bridge')
