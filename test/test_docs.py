# SPDX-FileCopyrightText: 2026 nt_event_control maintainers
# SPDX-License-Identifier: Apache-2.0
"""
The docs say what the package does: the generated parameter page and the README's commands.

* ``doc/parameters.md`` is regenerated from the nodes' declarations (``doc/generate_parameters.py``
  builds each node and asks it for its parameters) and must equal the committed page; a declared
  parameter missing from the page is named.
* Every ``ros2 run`` / ``ros2 launch`` command of the README and the docs names an executable the
  package installs, a launch file it ships and arguments that launch file declares; every
  ``scripts/...`` command, ``config/...`` file and ``python -m nt_event_control...`` module exists.
"""

import os
import re
import shlex
import subprocess
import sys

import pytest


ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
DOC = os.path.join(ROOT, 'doc')
PAGE = os.path.join(DOC, 'parameters.md')
ROW = re.compile(r'^\| `([^`]+)` \|')


def _rows(text):
    """Return {(node, parameter)} of a parameter page."""
    rows, node = set(), None
    for line in text.splitlines():
        if line.startswith('## '):
            node = line[3:].strip()
        m = ROW.match(line)
        if m and node:
            rows.add((node, m.group(1)))
    return rows


def test_rows_are_read_per_node():
    text = '## plant\n\n| name | x |\n|---|---|\n| `a` | 1 |\n## bridge\n| `port` | s |\n'
    assert _rows(text) == {('plant', 'a'), ('bridge', 'port')}


@pytest.fixture(scope='module')
def generated(tmp_path_factory):
    out = tmp_path_factory.mktemp('docs') / 'parameters.md'
    env = dict(os.environ)
    env.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    proc = subprocess.run(
        [sys.executable, os.path.join(DOC, 'generate_parameters.py'), '--out', str(out)],
        cwd=ROOT,
        env=env,
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert proc.returncode == 0, proc.stderr[-3000:]
    return out.read_text(encoding='utf-8')


def test_every_declared_parameter_is_on_the_page(generated):
    declared = _rows(generated)
    with open(PAGE, encoding='utf-8') as f:
        page = _rows(f.read())
    # every node and the parameters that every node or the bridge must have
    nodes = {n for n, _ in declared}
    assert nodes == {'plant', 'observer', 'controller', 'bridge', 'recorder'}
    for must in [('controller', 'm'), ('controller', 'm_bar'), ('bridge', 'port')] + [
        (n, 'diagnostics_period_s') for n in nodes
    ]:
        assert must in declared, must
    missing = sorted(declared - page)
    assert not missing, (
        f'declared but not on doc/parameters.md: {missing}; run python doc/generate_parameters.py'
    )
    extra = sorted(page - declared)
    assert not extra, f'on doc/parameters.md but declared by no node: {extra}'


def test_the_parameter_page_is_current(generated):
    with open(PAGE, encoding='utf-8') as f:
        page = f.read()
    assert page == generated, 'doc/parameters.md is stale: run python doc/generate_parameters.py'


# ---- the commands of the README and the docs -------------------------------------------------


def _console_scripts():
    with open(os.path.join(ROOT, 'setup.py'), encoding='utf-8') as f:
        return set(re.findall(r"'(\w+) = nt_event_control[\w.]*:\w+'", f.read()))


def _launch_arguments(path):
    """Return the argument names a launch file declares (its own and the shared bridge ones)."""
    with open(path, encoding='utf-8') as f:
        text = f.read()
    names = set(re.findall(r"DeclareLaunchArgument\(\s*'(\w+)'", text))
    if 'bridge_arguments(' in text:
        with open(os.path.join(ROOT, 'nt_event_control', 'launching.py'), encoding='utf-8') as f:
            shared = f.read()
        start = shared.index('def bridge_arguments')
        body = shared[start:]
        body = body[: body.index('\ndef ', 1)]
        names |= set(re.findall(r"DeclareLaunchArgument\(\s*'(\w+)'", body))
    return names


def _command_lines(path):
    """Yield (line number, command) of the shell code blocks of a Markdown file."""
    block, buf, start = False, '', 0
    with open(path, encoding='utf-8') as f:
        lines = f.read().splitlines()
    for no, line in enumerate(lines, 1):
        if line.strip().startswith('```'):
            block = not block and line.strip()[3:].strip() in ('bash', 'sh', 'shell', '')
            continue
        if not block:
            continue
        text = line.split(' #', 1)[0].rstrip() if not line.lstrip().startswith('#') else ''
        if not buf:
            start = no
        buf += text.rstrip('\\').strip() + ' '
        if not text.endswith('\\'):
            if buf.strip():
                yield start, buf.strip()
            buf = ''


def _doc_files():
    files = [os.path.join(ROOT, 'README.md')]
    files += sorted(
        os.path.join(DOC, f) for f in os.listdir(DOC) if f.endswith('.md') and f != 'results.md'
    )
    return files


# the source that parses the options of each command line tool the docs show
TOOLS = {
    'sim': 'nt_event_control/nodes/sim_main.py',
    'scripts/run_sim.sh': 'nt_event_control/nodes/sim_main.py',
    'nt_event_control.nodes.sim_main': 'nt_event_control/nodes/sim_main.py',
    'offline': 'nt_event_control/offline.py',
    'nt_event_control.offline': 'nt_event_control/offline.py',
    'sweep': 'nt_event_control/sweep.py',
    'nt_event_control.sweep': 'nt_event_control/sweep.py',
    'nt_event_control.plot_bag': 'nt_event_control/plot_bag.py',
    'simplefoc_sim': 'nt_event_control/simplefoc/sim_device.py',
    'nt_event_control.simplefoc.sim_device': 'nt_event_control/simplefoc/sim_device.py',
}


def _unknown_options(words, start, tool):
    """Return the --options after ``start`` (to --ros-args) that ``tool``'s source never names."""
    with open(os.path.join(ROOT, TOOLS[tool]), encoding='utf-8') as f:
        source = f.read()
    bad = []
    for w in words[start:]:
        if w == '--ros-args' or w in ('&', '|', ';', '&&'):
            break
        if w.startswith('--'):
            opt = w.split('=', 1)[0]
            if f"'{opt}'" not in source:
                bad.append(f'{tool} has no option {opt}')
    return bad


def _check_command(cmd, scripts, launch_dir):
    """Return a list of problems of one shell command line (empty: fine)."""
    problems = []
    try:
        words = shlex.split(cmd.replace('…', ''), posix=True)
    except ValueError:
        return []  # not a plain command (a heredoc fragment, a loop body)
    for i, w in enumerate(words):
        nxt = words[i + 1] if i + 1 < len(words) else ''
        if w == 'ros2' and nxt == 'run' and len(words) > i + 3:
            if words[i + 2] == 'nt_event_control' and words[i + 3] not in scripts:
                problems.append(f'no executable {words[i + 3]!r}')
        if w == 'ros2' and nxt == 'launch' and len(words) > i + 3:
            if words[i + 2] != 'nt_event_control':
                continue
            launch = os.path.join(launch_dir, words[i + 3])
            if not os.path.isfile(launch):
                problems.append(f'no launch file {words[i + 3]!r}')
                continue
            declared = _launch_arguments(launch)
            for arg in words[i + 4:]:
                if ':=' in arg and not arg.startswith('-'):
                    name = arg.split(':=', 1)[0]
                    if name not in declared:
                        problems.append(f'{words[i + 3]} declares no argument {name!r}')
        if re.fullmatch(r'scripts/\w+\.sh', w) and not os.path.isfile(os.path.join(ROOT, w)):
            problems.append(f'no script {w}')
        if w in TOOLS:
            before = words[max(0, i - 3):i]
            run = before[-2:] == ['run', 'nt_event_control'] or before[-1:] == ['-m']
            if w.startswith('scripts/') or run:
                problems += _unknown_options(words, i + 1, w)
        if re.fullmatch(r'(\$CFG/|config/)[\w.]+', w):
            name = w.split('/', 1)[1]
            if not os.path.isfile(os.path.join(ROOT, 'config', name)):
                problems.append(f'no config file {name}')
        if w == '-m' and i + 1 < len(words) and words[i + 1].startswith('nt_event_control'):
            mod = os.path.join(ROOT, *words[i + 1].split('.')) + '.py'
            if not os.path.isfile(mod):
                problems.append(f'no module {words[i + 1]}')
    return problems


def test_every_documented_command_names_what_the_package_ships():
    scripts = _console_scripts()
    assert {'plant', 'observer', 'controller', 'sim', 'bridge', 'recorder'} <= scripts
    launch_dir = os.path.join(ROOT, 'launch')
    seen, problems = 0, []
    for path in _doc_files():
        for no, cmd in _command_lines(path):
            if 'nt_event_control' in cmd or 'scripts/' in cmd or 'config/' in cmd:
                seen += 1
            for p in _check_command(cmd, scripts, launch_dir):
                problems.append(f'{os.path.relpath(path, ROOT)}:{no}: {p}: {cmd[:100]}')
    assert seen > 30, f'only {seen} commands found in the docs'
    assert not problems, '\n'.join(problems)


def test_the_command_checker_finds_a_wrong_command():
    scripts = _console_scripts()
    launch_dir = os.path.join(ROOT, 'launch')
    assert _check_command('ros2 run nt_event_control plant', scripts, launch_dir) == []
    good = (
        'ros2 launch nt_event_control simplefoc_bridge.launch.py port:=/dev/ttyACM0 activate:=true'
    )
    assert _check_command(good, scripts, launch_dir) == []
    assert _check_command('ros2 run nt_event_control planet', scripts, launch_dir)
    assert _check_command('ros2 launch nt_event_control nope.launch.py', scripts, launch_dir)
    bad_arg = 'ros2 launch nt_event_control nt_event_control.launch.py port:=/dev/ttyACM0'
    assert _check_command(bad_arg, scripts, launch_dir) == [
        "nt_event_control.launch.py declares no argument 'port'"
    ]
    assert _check_command('scripts/run_everything.sh', scripts, launch_dir)
    assert _check_command('x --params-file config/nope.yaml', scripts, launch_dir)
    assert _check_command('python -m nt_event_control.nope', scripts, launch_dir)
    assert _check_command('scripts/run_sim.sh --duration 1 --ros-args -p a:=1', scripts, '.') == []
    assert _check_command('scripts/run_sim.sh --durration 1', scripts, launch_dir) == [
        'scripts/run_sim.sh has no option --durration'
    ]


def test_the_readme_is_a_landing_page():
    with open(os.path.join(ROOT, 'README.md'), encoding='utf-8') as f:
        text = f.read()
    assert len(text.splitlines()) <= 250
    for must in (
        'rosdep install --from-paths src --ignore-src -y',
        'colcon build --packages-select nt_event_control',
        'source install/setup.bash',
        'ros2 launch nt_event_control nt_event_control.launch.py',
        'scripts/run_sim.sh',
        'scripts/run_tests.sh',
        '-m sphinx -W --keep-going',
    ):
        assert must in text, must


# ---- the quick start, end to end on a colcon install ------------------------------------------


def test_the_quick_starts_main_job_runs_from_any_directory_on_the_install(tmp_path):
    """
    The README's ``ros2 run nt_event_control sim --duration ... --out ...``, installed.

    Run from a directory that is not the checkout, with no ``--params-file`` (the shipped default
    is found in the install): it prints the summary and the triggers equal the commands the plant
    received and the commands an independent subscriber saw; the figures are written.
    """
    import json

    import domains
    from test_installed_processes import child_env
    from test_installed_processes import install_prefix

    prefix = install_prefix()
    pkg_prefix = os.path.join(prefix, 'nt_event_control')
    sim = os.path.join(pkg_prefix, 'lib', 'nt_event_control', 'sim')
    site = [
        os.path.join(pkg_prefix, 'lib', d, 'site-packages')
        for d in os.listdir(os.path.join(pkg_prefix, 'lib'))
        if d.startswith('python3')
    ]
    assert os.access(sim, os.X_OK) and site, (sim, site)
    elsewhere = tmp_path / 'elsewhere'
    elsewhere.mkdir()
    env = child_env(domains.installed(), site[0], pkg_prefix, str(tmp_path / 'ros_log'))
    proc = subprocess.run(
        [sim, '--duration', '0.05', '--out', str(tmp_path / 'nt_sim'), '--no-progress'],
        cwd=str(elsewhere),
        env=env,
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert proc.returncode == 0, proc.stdout[-2000:] + proc.stderr[-3000:]
    assert 'no --params-file given: using the shipped default' in proc.stdout + proc.stderr
    summary = json.loads(proc.stdout.strip().splitlines()[-1])
    assert summary['samples'] == 1001
    assert summary['triggers'] > 0
    assert (
        summary['triggers']
        == summary['commands_received_by_plant']
        == summary['commands_seen_by_counter']
    )
    figures = sorted(os.listdir(tmp_path / 'nt_sim'))
    assert {'sim_speed.png', 'sim_triggers.png'} <= set(figures), figures
