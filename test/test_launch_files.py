# SPDX-FileCopyrightText: 2026 nt_event_control maintainers
# SPDX-License-Identifier: Apache-2.0

"""
The launch files' own logic, without ``ros2 launch`` (the bridge's ``activate``).

``launch`` and ``launch_ros`` have no PyPI wheels here (test/test_launch.py, which runs
``ros2 launch``, is skipped), so this test puts small stand-ins for the few classes the files use
into ``sys.modules``, loads ``launch/*.launch.py`` and ``nt_event_control/launching.py`` with them
and calls their functions: which launch arguments are declared, and what the bridge is given for
``activate:=true`` / ``false`` / a typo.  It checks the files' decisions, not launch itself.
"""

import importlib
import importlib.util
import os
import sys
import types

import pytest


ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
SIMPLEFOC_YAML = os.path.join(ROOT, 'config', 'simplefoc.yaml')


class _Recorded:
    """A stand-in action: keeps its arguments."""

    def __init__(self, *args, **kwargs):
        self.args, self.kwargs = args, kwargs


class _LaunchConfiguration:
    """A stand-in substitution: its value from a dict as the context."""

    def __init__(self, name):
        self.name = name

    def perform(self, context):
        return context[self.name]


@pytest.fixture
def launch_stubs(monkeypatch):
    """Fake launch / launch_ros modules (only what the files import), then the files' module."""
    names = {
        'launch': {'LaunchDescription': _Recorded},
        'launch.actions': {
            'DeclareLaunchArgument': _Recorded,
            'OpaqueFunction': _Recorded,
            'EmitEvent': _Recorded,
            'RegisterEventHandler': _Recorded,
        },
        'launch.event_handlers': {'OnProcessExit': _Recorded},
        'launch.events': {'Shutdown': _Recorded},
        'launch.substitutions': {'LaunchConfiguration': _LaunchConfiguration},
        'launch_ros': {},
        'launch_ros.actions': {'Node': _Recorded},
    }
    for name, attrs in names.items():
        module = types.ModuleType(name)
        module.__dict__.update(attrs)
        monkeypatch.setitem(sys.modules, name, module)
    monkeypatch.delitem(sys.modules, 'nt_event_control.launching', raising=False)
    launching = importlib.import_module('nt_event_control.launching')
    monkeypatch.setattr(launching, 'shipped_config', lambda name: SIMPLEFOC_YAML)

    def load(filename):
        spec = importlib.util.spec_from_file_location(
            filename.replace('.', '_'), os.path.join(ROOT, 'launch', filename)
        )
        module = importlib.util.module_from_spec(spec)
        spec.loader.exec_module(module)
        return module

    yield load
    sys.modules.pop('nt_event_control.launching', None)


def _arguments(description):
    return {
        a.args[0]: a.kwargs
        for a in description.args[0]
        if a.kwargs.get('default_value') is not None
    }


def _bridge_parameters(module, **given):
    context = {'namespace': '', 'params_file': SIMPLEFOC_YAML, 'port': '', 'activate': 'false'}
    context.update(given)
    actions = module.launch_setup(context)
    (bridge,) = [a for a in actions if a.kwargs.get('executable') == 'bridge']
    return bridge.kwargs['parameters']


def test_the_bridge_launch_activates_only_when_asked(launch_stubs):
    module = launch_stubs('simplefoc_bridge.launch.py')
    args = _arguments(module.generate_launch_description())
    assert args['activate']['default_value'] == 'false'  # off unless asked
    assert args['activate']['choices'] == ['true', 'false']
    assert _bridge_parameters(module) == [SIMPLEFOC_YAML, {'autostart': False}]
    assert _bridge_parameters(module, activate='true') == [SIMPLEFOC_YAML, {'autostart': True}]
    assert _bridge_parameters(module, activate='True', port='/dev/ttyACM1') == [
        SIMPLEFOC_YAML,
        {'autostart': True, 'port': '/dev/ttyACM1'},
    ]
    with pytest.raises(RuntimeError, match="launch argument activate:='yes': must be true or"):
        _bridge_parameters(module, activate='yes')


def test_the_simulated_loop_launch_still_loads(launch_stubs):
    module = launch_stubs('nt_event_control.launch.py')
    assert 'params_file' in _arguments(module.generate_launch_description())


def _composed(module, **given):
    context = {
        'namespace': '',
        'params_file': SIMPLEFOC_YAML,
        'bridge': 'true',
        'port': '',
        'activate': 'false',
    }
    context.update(given)
    actions = module.launch_setup(context)
    (process,) = [a for a in actions if 'executable' in a.kwargs]
    assert 'name' not in process.kwargs  # each node keeps its own name (= its file section)
    assert process.kwargs['parameters'] == [SIMPLEFOC_YAML]
    return process.kwargs['executable'], process.kwargs['ros_arguments']


def test_the_composed_launch_runs_one_process_with_or_without_the_bridge(launch_stubs):
    module = launch_stubs('composed.launch.py')
    args = _arguments(module.generate_launch_description())
    assert (
        args['bridge']['default_value'] == 'true' and args['activate']['default_value'] == 'false'
    )
    enclave = ['--enclave', '/nt_event_control/composed']
    assert _composed(module) == ('composed_bridge', enclave + ['-p', 'bridge:autostart:=false'])
    assert _composed(module, activate='true', port='/dev/ttyACM1') == (
        'composed_bridge',
        enclave + ['-p', 'bridge:autostart:=true', '-p', 'bridge:port:=/dev/ttyACM1'],
    )
    assert _composed(module, bridge='false', activate='true') == ('composed', enclave)
    with pytest.raises(RuntimeError, match="launch argument bridge:='yes': must be true or"):
        _composed(module, bridge='yes')
