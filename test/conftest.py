# SPDX-FileCopyrightText: 2026 nt_event_control maintainers
# SPDX-License-Identifier: Apache-2.0

"""Shared fixtures: parameter dicts resolved from the shipped configuration files."""

import os
import sys
import time

import domains
from nt_event_control.core.params import read_params_file
from nt_event_control.core.params import resolve
import pytest


ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
CONFIG = os.path.join(ROOT, 'config')
# keep the tests off any other DDS traffic, and the xdist workers off each other's (domains.py)
domains.set_session_domain()


def load(name, **overrides):
    return resolve(read_params_file(os.path.join(CONFIG, name)), overrides)


@pytest.fixture
def pmsm_params():
    return load('pmsm.yaml')


@pytest.fixture
def arm_params():
    return load('robot_arm.yaml')


@pytest.fixture(autouse=True)
def free_shut_down_contexts():
    """After each test, its shut-down rclpy contexts leave the domain (ros_helpers)."""
    yield
    if 'rclpy' in sys.modules:
        from ros_helpers import free_shut_down_contexts as free

        free()


def warm_compiled_kernels() -> str:
    """
    Compile (or load from the disk cache) the numba kernels of every shipped configuration.

    Done once per session with the coverage tracer paused: numba's compiler is Python that makes
    millions of calls, and under the tracer a cold compile took 301 s instead of about 12 s.  The
    machine code lands in the kernel cache (compiled/jit.py), so the tests and the node processes
    they start load it instead of compiling.  What is measured is unchanged: the package's own
    lines run again in the tests; this only keeps the tracer out of numba.
    """
    from nt_event_control.core.compiled import jit
    from nt_event_control.core.simulator import simulate

    if not jit.enabled():
        return 'compiled kernels off (NT_EVENT_CONTROL_JIT=0)'
    try:
        import coverage
    except ImportError:  # pragma: no cover - coverage is a test dependency
        coverage = None
    cov = coverage.Coverage.current() if coverage is not None else None
    if cov is not None:
        cov.stop()
    t0 = time.perf_counter()
    try:
        for name in ('pmsm.yaml', 'robot_arm.yaml', 'simplefoc.yaml'):
            simulate(load(name, duration_s=0.01))
        warm_lanes()
    finally:
        if cov is not None:
            cov.start()
    return f'compiled kernels ready in {time.perf_counter() - t0:.1f} s ({jit.cache_dir()})'


def warm_lanes() -> None:
    """Compile the sweep's lane loop (compiled/lanes.py) for the PMSM, as the sweep tests do."""
    from nt_event_control import sweep
    from nt_event_control.core.compiled import compiled_run
    from nt_event_control.core.compiled import lanes
    from nt_event_control.core.metrics import metrics_spec
    from nt_event_control.core.simulator import build_loop

    run = compiled_run.prepare(build_loop(load('pmsm.yaml', duration_s=0.01), compiled=True), 201)
    wt = sweep.wire_thresholds(sweep.commander({}), 20)
    lanes.compile_batch(lanes.make_batches([run], metrics_spec(run.meta, 201), wt)[0])


def pytest_sessionstart(session):
    """Warm the compiled kernels before the first test (see :func:`warm_compiled_kernels`)."""
    line = warm_compiled_kernels()
    reporter = session.config.pluginmanager.get_plugin('terminalreporter')
    if reporter is not None:
        reporter.write_line(f'[conftest] {line}')


def pytest_configure(config):
    """Register the markers: ament lint (``-m linter`` runs them alone) and ``realtime``."""
    # pytest-rerunfailures comes with colcon-core; a verdict of this suite never needs a rerun
    if getattr(config.option, 'reruns', 0) or getattr(config.option, 'only_rerun', None):
        raise pytest.UsageError(
            'this suite does not rerun failed tests (doc/development.md)'
        )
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
