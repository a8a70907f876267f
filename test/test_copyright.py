# SPDX-FileCopyrightText: 2026 nt_event_control maintainers
# SPDX-License-Identifier: Apache-2.0

"""
License hygiene (REP-2004): a LICENSE file and an SPDX header in every tracked source file.

Two checks: ``reuse lint`` (the REUSE specification: every file has copyright and license
information, from its own header or REUSE.toml, and every license used is in LICENSES/), and
a direct look at the first lines of every tracked source file, so that a header cannot be
replaced by a REUSE.toml entry without this test noticing.
"""

import os
import subprocess
import sys

import pytest


ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
LICENSE_ID = 'Apache-2.0'
# spelled in two parts so that reuse does not read this file's checks as its header
LICENSE_TAG = 'SPDX-' + 'License-Identifier: ' + LICENSE_ID
COPYRIGHT_TAG = 'SPDX-' + 'FileCopyrightText:'
# files that cannot carry a comment (REUSE.toml covers them); everything else must
NO_COMMENT = ('doc/figures/', 'doc/results.json', 'resource/', 'LICENSE', 'LICENSES/')


def _tracked_files():
    try:
        out = subprocess.run(
            ['git', 'ls-files'], cwd=ROOT, capture_output=True, text=True, check=True
        ).stdout
    except (OSError, subprocess.CalledProcessError):
        pytest.skip('not a git checkout: the tracked files cannot be listed')
    return [f for f in out.splitlines() if os.path.isfile(os.path.join(ROOT, f))]


@pytest.mark.copyright
@pytest.mark.linter
def test_every_tracked_source_file_has_an_spdx_header():
    missing = []
    for rel in _tracked_files():
        if rel.startswith(NO_COMMENT):
            continue
        with open(os.path.join(ROOT, rel), encoding='utf-8', errors='replace') as fh:
            head = ''.join(fh.readline() for _ in range(5))
        if LICENSE_TAG not in head or COPYRIGHT_TAG not in head:
            missing.append(rel)
    assert not missing, 'no SPDX header in the first 5 lines of: ' + ', '.join(missing)


@pytest.mark.copyright
@pytest.mark.linter
def test_license_file_matches_package_xml():
    with open(os.path.join(ROOT, 'package.xml'), encoding='utf-8') as fh:
        assert f'<license>{LICENSE_ID}</license>' in fh.read()
    with open(os.path.join(ROOT, 'LICENSE'), encoding='utf-8') as fh:
        text = fh.read()
    assert 'Apache License' in text and 'Version 2.0, January 2004' in text


@pytest.mark.copyright
@pytest.mark.linter
def test_reuse_lint_passes():
    proc = subprocess.run(
        [sys.executable, '-m', 'reuse', '--root', ROOT, 'lint'],
        cwd=ROOT,
        capture_output=True,
        text=True,
    )
    assert proc.returncode == 0, proc.stdout[-4000:] + proc.stderr[-2000:]
