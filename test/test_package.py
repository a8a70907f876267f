# SPDX-FileCopyrightText: 2026 nt_event_control maintainers
# SPDX-License-Identifier: Apache-2.0

"""Packaging: one version (package.xml) seen by setup.py and CHANGELOG.rst, dependencies."""

import ast
import os
import re
import subprocess
import sys
import xml.etree.ElementTree as ET

from conftest import ROOT


SEMVER = re.compile(r'^(0|[1-9]\d*)\.(0|[1-9]\d*)\.(0|[1-9]\d*)$')


def package_xml():
    return ET.parse(os.path.join(ROOT, 'package.xml')).getroot()


def test_one_version_in_package_xml_setup_py_and_the_changelog():
    version = package_xml().findtext('version')
    assert SEMVER.match(version), version
    out = subprocess.run(
        [sys.executable, 'setup.py', '--version'],
        cwd=ROOT,
        capture_output=True,
        text=True,
        check=True,
    ).stdout
    assert out.strip().splitlines()[-1] == version
    with open(os.path.join(ROOT, 'CHANGELOG.rst'), encoding='utf-8') as fh:
        text = fh.read()
    # catkin_generate_changelog layout: title, then "X.Y.Z (YYYY-MM-DD)" over a dash line
    headings = re.findall(r'^(\d+\.\d+\.\d+) \((\d{4}-\d{2}-\d{2})\)\n-+$', text, re.M)
    assert headings and headings[0][0] == version, headings
    assert 'Changelog for package nt_event_control' in text
    versions = [tuple(map(int, v.split('.'))) for v, _ in headings]
    assert versions == sorted(versions, reverse=True) and len(set(versions)) == len(versions)


def test_launch_files_dependencies_are_declared():
    deps = {e.text for e in package_xml().iter('exec_depend')}
    assert {'launch', 'launch_ros', 'ros2launch', 'ament_index_python'} <= deps


def test_test_dependencies_are_declared_where_setuptools_reads_them():
    # tests_require alone is ignored by setuptools >= 72: extras_require['test'] is read
    with open(os.path.join(ROOT, 'setup.py'), encoding='utf-8') as fh:
        tree = ast.parse(fh.read())
    setup_call = next(
        n
        for n in ast.walk(tree)
        if isinstance(n, ast.Call) and getattr(n.func, 'id', None) == 'setup'
    )
    extras = next(k.value for k in setup_call.keywords if k.arg == 'extras_require')
    test_value = next(v for k, v in zip(extras.keys, extras.values) if k.value == 'test')
    assert isinstance(test_value, ast.Name) and test_value.id == 'test_requires'
    tests = {e.text for e in package_xml().iter('test_depend')}
    assert {'python3-pytest', 'python3-hypothesis', 'python3-coverage', 'python3-lxml'} <= tests
