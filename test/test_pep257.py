# SPDX-FileCopyrightText: 2026 nt_event_control maintainers
# SPDX-License-Identifier: Apache-2.0

"""ament_pep257 (docstring style, ament convention), as the ament_python template runs it."""

import os

from ament_pep257.main import main
import pytest


ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
PYTHON_DIRS = ['nt_event_control', 'test', 'bench', 'doc', 'launch', 'setup.py']


@pytest.mark.linter
@pytest.mark.pep257
def test_pep257():
    rc = main(argv=[os.path.join(ROOT, p) for p in PYTHON_DIRS])
    assert rc == 0, 'Found code style errors / warnings (see the output above)'
