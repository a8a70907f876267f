# SPDX-FileCopyrightText: 2026 nt_event_control maintainers
# SPDX-License-Identifier: Apache-2.0

"""
ament_flake8 with ROS's stock configuration, as the ament_python template runs it.

In a process of its own: flake8 checks files in a multiprocessing pool forked from the caller,
and this suite's process holds DDS threads by then (earlier tests' rclpy contexts).  A fork of
a multi-threaded process may inherit a lock another thread held; in one full run a pool worker
died that way and multiprocessing.Pool waited for its result forever.  A fresh interpreter has
no such threads.
"""

import json
import os
import subprocess
import sys

import pytest


ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
PYTHON_DIRS = ['nt_event_control', 'test', 'bench', 'doc', 'launch', 'setup.py']
CHILD = (
    'import json, sys\n'
    'from ament_flake8.main import main_with_errors\n'
    'rc, errors = main_with_errors(argv=sys.argv[1:])\n'
    'print(json.dumps({"rc": rc, "errors": errors}))\n'
)


@pytest.mark.flake8
@pytest.mark.linter
def test_flake8():
    paths = [os.path.join(ROOT, p) for p in PYTHON_DIRS]
    proc = subprocess.run(
        [sys.executable, '-c', CHILD, *paths],
        capture_output=True,
        text=True,
        timeout=900,  # a hang guard only
        check=False,
        cwd=ROOT,
    )
    assert proc.returncode == 0, f'ament_flake8 did not run:\n{proc.stderr[-2000:]}'
    out = json.loads(proc.stdout.strip().splitlines()[-1])
    errors = out['errors']
    assert out['rc'] == 0, f'Found {len(errors)} code style errors / warnings:\n' + '\n'.join(
        errors
    )
