# SPDX-FileCopyrightText: 2026 nt_event_control maintainers
# SPDX-License-Identifier: Apache-2.0

"""
Importing the package first gives one BLAS thread.

No helper thread for a real-time process to wait on (a simulated board at SCHED_FIFO spun for
minutes in OpenBLAS's exec_blas_async_wait inside scipy.linalg.expm); a user's own setting wins.
"""

import os
import subprocess
import sys

import pytest


ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
PROBE = (
    'import nt_event_control, numpy, scipy.linalg, os; '
    'scipy.linalg.expm(numpy.eye(4)); '
    'print(len(os.listdir("/proc/self/task")), os.environ["OPENBLAS_NUM_THREADS"])'
)


def _threads(env_extra):
    env = {k: v for k, v in os.environ.items() if not k.endswith('_NUM_THREADS')}
    env.update(env_extra, PYTHONPATH=ROOT + os.pathsep + os.environ.get('PYTHONPATH', ''))
    out = subprocess.run(
        [sys.executable, '-c', PROBE], env=env, capture_output=True, text=True, check=True
    ).stdout.split()
    return int(out[0]), out[1]


@pytest.mark.skipif(not os.path.isdir('/proc/self/task'), reason='needs /proc (Linux)')
def test_the_package_imported_first_gives_one_blas_thread():
    assert _threads({}) == (1, '1')


@pytest.mark.skipif(not os.path.isdir('/proc/self/task'), reason='needs /proc (Linux)')
def test_a_users_blas_setting_wins():
    threads, value = _threads({'OPENBLAS_NUM_THREADS': '2'})
    assert value == '2' and threads >= 2
