# SPDX-FileCopyrightText: 2026 nt_event_control maintainers
# SPDX-License-Identifier: Apache-2.0

"""
The real ROS 2 command line tools (``ros2``, ``launch``, ``launch_ros``) for the tests.

Where they come from, first found first:

1. ``NT_ROS_UNDERLAY``: a colcon install base with them (what ``scripts/run_tests.sh`` builds
   and exports);
2. the environment itself: ``ros2`` on PATH and ``launch_ros`` importable (a sourced ROS 2 Jazzy
   install, or a shell that sourced the underlay);
3. the underlay cached in the checkout, ``.ros_underlay/<key>``, with the key from the tools'
   source tarball in the folder ``NT_VENDOR_DIR`` names and the Python
   version (:func:`underlay_key`; ``scripts/run_tests.sh`` builds it there).

Nothing found: the tests that need them skip, saying how to get them.  The package itself must be
on the ament index for ``ros2 launch``/``ros2 run``: an install named by ``NT_INSTALL_PREFIX`` (a
colcon install base, as ``scripts/run_tests.sh`` exports), one already on ``AMENT_PREFIX_PATH``
(``colcon test`` in a workspace), or else one colcon build of this checkout into a temporary
directory, once per session.
"""

import functools
import hashlib
import os
import shutil
import subprocess
import sys
import tempfile

import pytest


ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
PKG = 'nt_event_control'
TARBALL = 'ros2-python-tools-src.tar.gz'
HOW = (
    'source a ROS 2 Jazzy install (ros2, launch, launch_ros), or put {tarball} in NT_VENDOR_DIR '
    '(a folder of your choice) and run scripts/run_tests.sh, which builds the tools '
    'into .ros_underlay/ (or: build_underlay.sh .venv .ros_underlay/<key>; '
    'doc/ros_tools_testing.md)'
).format(tarball=TARBALL)


def vendor_dir() -> str:
    return os.environ.get('NT_VENDOR_DIR', '')


def underlay_key(tarball: str, python: str = sys.executable) -> str:
    """Return ``<sha256 of the tarball, 12 hex>-py<X.Y>``: a new tarball or Python, a new build."""
    digest = hashlib.sha256()
    with open(tarball, 'rb') as fh:
        for block in iter(lambda: fh.read(1 << 20), b''):
            digest.update(block)
    version = subprocess.run(
        [python, '-c', 'import sys; print("%d.%d" % sys.version_info[:2])'],
        capture_output=True,
        text=True,
        check=True,
    ).stdout.strip()
    return f'{digest.hexdigest()[:12]}-py{version}'


def _sourced(env: dict, prefixes: list) -> dict:
    """Return ``env`` after sourcing each colcon prefix's setup.sh in turn."""
    script = ''.join(
        f'COLCON_CURRENT_PREFIX="{p}" . "{p}/setup.sh"; unset COLCON_CURRENT_PREFIX; '
        for p in prefixes
    )
    out = subprocess.run(
        ['sh', '-c', script + 'env -0'], env=env, capture_output=True, check=True
    ).stdout.decode()
    return dict(kv.split('=', 1) for kv in out.split('\0') if '=' in kv)


def _has_tools(env: dict) -> bool:
    if shutil.which('ros2', path=env.get('PATH')) is None:
        return False
    probe = subprocess.run(
        [sys.executable, '-c', 'import launch, launch_ros, ros2cli'], env=env, capture_output=True
    )
    return probe.returncode == 0


@functools.lru_cache(maxsize=None)
def _underlay():
    """Return (underlay prefix or None, reason when not found)."""
    named = os.environ.get('NT_ROS_UNDERLAY')
    if named:
        if os.path.isfile(os.path.join(named, 'setup.sh')):
            return named, ''
        return None, f'NT_ROS_UNDERLAY={named} has no setup.sh'
    if _has_tools(dict(os.environ)):
        return '', ''
    if not vendor_dir():
        return None, f'the ROS 2 tools are not installed and NT_VENDOR_DIR is not set: {HOW}'
    tarball = os.path.join(vendor_dir(), TARBALL)
    if not os.path.isfile(tarball):
        return None, f'the ROS 2 tools are not installed and {tarball} is absent: {HOW}'
    cached = os.path.join(ROOT, '.ros_underlay', underlay_key(tarball))
    if os.path.isfile(os.path.join(cached, 'setup.sh')):
        return cached, ''
    return None, f'the ROS 2 tools underlay {cached} is not built: {HOW}'


def _on_index(env: dict) -> bool:
    return any(
        os.path.isfile(os.path.join(p, 'share', 'ament_index', 'resource_index', 'packages', PKG))
        for p in env.get('AMENT_PREFIX_PATH', '').split(os.pathsep)
        if p
    )


@functools.lru_cache(maxsize=None)
def _package_install() -> str:
    """Return a colcon install base with this package ('' if it is on the index already)."""
    named = os.environ.get('NT_INSTALL_PREFIX')
    if named:
        return named
    if _on_index(dict(os.environ)):
        return ''
    base = tempfile.mkdtemp(prefix='nt_event_control_colcon_')
    colcon = os.path.join(os.path.dirname(sys.executable), 'colcon')
    done = subprocess.run(
        [
            colcon,
            '--log-base',
            os.path.join(base, 'log'),
            'build',
            '--paths',
            ROOT,
            '--build-base',
            os.path.join(base, 'build'),
            '--install-base',
            os.path.join(base, 'install'),
        ],
        cwd=base,
        capture_output=True,
        text=True,
    )
    if done.returncode != 0:
        raise RuntimeError('colcon build of the package failed:\n' + done.stdout + done.stderr)
    return os.path.join(base, 'install')


@functools.lru_cache(maxsize=None)
def _env() -> tuple:
    underlay, reason = _underlay()
    if underlay is None:
        return None, reason
    venv_bin = os.path.dirname(sys.executable)
    env = dict(os.environ)
    env['PATH'] = venv_bin + os.pathsep + env.get('PATH', '')
    # the ros-jazzy wheels' own ament index (interfaces, ros2cli's packages) is the venv's prefix
    prefix = os.path.dirname(venv_bin)
    env['AMENT_PREFIX_PATH'] = os.pathsep.join(
        p for p in [prefix, env.get('AMENT_PREFIX_PATH', '')] if p
    )
    prefixes = [underlay] if underlay else []
    install = _package_install()
    if install:
        prefixes.append(install)
    env = _sourced(env, prefixes)
    env.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    env['PYTHONUNBUFFERED'] = '1'
    return tuple(sorted(env.items())), ''


def tools_env() -> dict:
    """Return the environment in which ``ros2`` runs with this package, or skip the test."""
    env, reason = _env()
    if env is None:
        pytest.skip(reason)
    return dict(env)


def available() -> bool:
    return _underlay()[0] is not None


def tools_env_or_exit() -> dict:
    """Return the environment of :func:`tools_env`, or exit with the reason (for bench/)."""
    env, reason = _env()
    if env is None:
        sys.exit(f'error: {reason}')
    return dict(env)
