# SPDX-FileCopyrightText: 2026 nt_event_control maintainers
# SPDX-License-Identifier: Apache-2.0
"""
Only the product in the product's files.

Every git-tracked text file is scanned for what describes how the package was made rather than
what it is: issue numbers of a tracker the user cannot see, words about who or where it was built,
paths of a build machine, links to files outside the repository and dated lab-log entries.
Upstream references stay allowed as full URLs or as ``owner/repo#N``.  A second test plants each
kind of hit in sample strings and checks that the checker finds it (and leaves look-alikes alone).
"""

import os
import re
import subprocess

import pytest


ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))

# (kind, pattern); every pattern is matched case-insensitively against one line
PATTERNS = [
    ('issue number', re.compile(r'\b(?:issues?|PR|pull request)\s*#?\d+', re.I)),
    # '#12' in prose; not 'owner/repo#12', 'MM#3' (a Commander command), '&#39;', '#define',
    # colour codes (#1f77b4, #000000) or a '#' inside a code span
    ('issue number', re.compile(r'(?<![\w/&#`\'"])#\d{1,4}(?![\w.])')),
    (
        'who built it',
        re.compile(
            r'\b(?:(?:another|other|four|three|two)\s+helpers?\b'
            r'|helpers?\'s?\s+(?:jobs?|branch|work|session)'
            r'|the lead\b|this branch|on the branch|this VM|this machine|this environment'
            r'|another session|other sessions?|the session|this session|here \(PyPI'
            r'|(?:no|without) ros2cli here|not tried here|on this host|measured here|run here'
            r'|here \(2 cores|installable here|(?:is|was|were) not installed here)',
            re.I,
        ),
    ),
    ('machine path', re.compile(r'(?<![\w.~])/(?:work|root)/')),
    ('machine path', re.compile(r'(?<![\w.~])/home/(?!me\b|user\b|USER\b)[a-z_][\w-]*/')),
    ('machine path', re.compile(r'(?<![\w.~])/tmp/(?!tty\w*\b)[\w.-]+')),
    ('outside the repository', re.compile(r'\.\.[/]shared\b')),
    ('dated entry', re.compile(r'\b202\d-[01]\d-[0-3]\d\b')),
]

# the changelog's version headings carry their release date (catkin_pkg's layout)
CHANGELOG_HEADING = re.compile(r'^\d+\.\d+\.\d+ \(20\d\d-[01]\d-[0-3]\d\)$')
# verbatim third-party copies and this file (its patterns and planted samples)
SKIP = ('test/sros2/', 'LICENSES/', 'LICENSE', 'test/test_product_text.py')
BINARY_EXT = ('.png', '.jpg', '.jpeg', '.gif', '.ico', '.pdf', '.mcap', '.npz', '.xcf')


def _strip_code_spans(line):
    """Blank inline code spans, so a Commander command such as `#3` is not read as prose."""
    line = re.sub(r'``.*?``', lambda m: ' ' * len(m.group(0)), line)
    return re.sub(r'`[^`]*`', lambda m: ' ' * len(m.group(0)), line)


def find_hits(text, path='README.md'):
    """Return ``[(line_no, kind, excerpt)]`` for each line of ``text`` that is not product text."""
    hits = []
    for no, line in enumerate(text.splitlines(), 1):
        prose = _strip_code_spans(line)
        for kind, pat in PATTERNS:
            hash_number = pat.pattern.startswith('(?<![\\w/&#')
            subject = prose if hash_number else line
            m = pat.search(subject)
            if m is None:
                continue
            if hash_number and 'simplefoc' in path:
                continue  # '#6', '#3': SimpleFOC Commander's decimals command, not an issue
            if (
                kind == 'dated entry'
                and path == 'CHANGELOG.rst'
                and CHANGELOG_HEADING.match(line.strip())
            ):
                continue
            hits.append((no, kind, line.strip()[:120]))
    return hits


def tracked_text_files():
    """Yield the repository-relative paths of the git-tracked text files."""
    out = subprocess.run(
        ['git', 'ls-files', '-z'], cwd=ROOT, capture_output=True, check=True
    ).stdout.decode()
    for path in sorted(p for p in out.split('\0') if p):
        if path.startswith(SKIP) or path.lower().endswith(BINARY_EXT):
            continue
        full = os.path.join(ROOT, path)
        if not os.path.isfile(full):
            continue  # deleted in the work tree, not yet committed
        with open(full, 'rb') as f:
            data = f.read()
        if b'\0' in data[:8192]:
            continue
        yield path, data.decode('utf-8', errors='replace')


def test_tracked_files_hold_only_product_text():
    if not os.path.isdir(os.path.join(ROOT, '.git')) and not os.path.isfile(
        os.path.join(ROOT, '.git')
    ):
        pytest.skip('not a git checkout: nothing tracked to scan')
    report = []
    scanned = 0
    for path, text in tracked_text_files():
        scanned += 1
        for no, kind, excerpt in find_hits(text, path):
            report.append(f'{path}:{no}: {kind}: {excerpt}')
    assert scanned > 50, f'only {scanned} tracked text files found'
    assert not report, 'not product text:\n' + '\n'.join(report)


@pytest.mark.parametrize(
    'sample, kind',
    [
        ('Fixed in iss' + 'ue 15, item 3.', 'issue number'),
        ('Iss' + 'ues 12 and 13 are done.', 'issue number'),
        ('the stall (see #' + '14) is gone', 'issue number'),
        ('The run took 3 s (2026-12-18, load 4).', 'dated entry'),
        ('Run it inside /wo' + 'rk/bin/isolated first.', 'machine path'),
        ('results in /ro' + 'ot/out/run1', 'machine path'),
        ('python bench/x.py --tree /t' + 'mp/before', 'machine path'),
        ('see /ho' + 'me/alice/nt/README.md', 'machine path'),
        ('the equations are in ' + '..' + '/shared/design/equations.md', 'outside the repository'),
        ('measured on this branch by another helper', 'who built it'),
        ('here (PyPI wheels, no ros2cli): build', 'who built it'),
        ('as the lead merges it', 'who built it'),
        ('not enforced on this VM', 'who built it'),
    ],
)
def test_the_checker_finds_a_planted_hit(sample, kind):
    text = 'A clean first line.\n' + sample + '\nA clean last line.\n'
    hits = find_hits(text, 'doc/page.md')
    assert [(no, k) for no, k, _ in hits] == [(2, kind)], hits


@pytest.mark.parametrize(
    'sample',
    [
        '#include <SimpleFOC.h>',
        'color: #1f77b4; background: #000000',
        'the board answers `MM#3` and `#6`',
        'fixed upstream (ros2/rclpy#1209, https://github.com/ros2/rclpy/pull/1319)',
        'ros2 run nt_event_control simplefoc_sim --link /tmp/ttyFOC',
        'error: parameters file not found (relative to /home/me)',
        'item 11 b of the firmware table',
        'a helper function that parses one line',
        '# 3 samples behind',
    ],
)
def test_the_checker_leaves_product_text_alone(sample):
    assert find_hits(sample + '\n', 'doc/page.md') == []


def test_the_changelog_may_date_its_versions_only():
    text = '0.5.1 (2026-12-24)\n------------------\n* measured 2026-12-24 on a quiet machine\n'
    assert [(no, k) for no, k, _ in find_hits(text, 'CHANGELOG.rst')] == [(3, 'dated entry')]
