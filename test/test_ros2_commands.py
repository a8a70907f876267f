# SPDX-FileCopyrightText: 2026 nt_event_control maintainers
# SPDX-License-Identifier: Apache-2.0

"""
Every ``ros2 ...`` command the documentation gives, run with the real ROS 2 tools.

:data:`TABLE` maps each documented command line (as written, comments dropped, whitespace
normalised, a line ending in a backslash joined with the next) to what running it must do;
:func:`documented_commands` extracts them from README.md and doc/**/*.md (code-block lines that
start with ``ros2 ``, ``$(ros2 ...)`` substitutions in code blocks, and inline code spans of four
words or more that start with ``ros2 ``).  ``test_every_documented_command_is_in_the_table``
fails when the docs and the table differ, in either direction: a command added to the docs needs
a row (and a test that runs it).

Placeholders are skipped: a command with ``…`` or a ``<word>`` in angle brackets in it
(``ros2 run nt_event_control …``, ``ros2 param describe /<node> <name>``) stands for others and
is not a command line; the concrete lines it stands for are in the table.

How a row's command runs: ``$CFG`` (and ``$(ros2 pkg prefix --share nt_event_control)/config``)
is the installed ``share/nt_event_control/config``, ``$POLICY`` the installed policy; ``~``,
``$HOME`` and ``runs/...`` are in the test's temporary directory; the board's device
(``/dev/ttyACM0``, ``/tmp/ttyFOC``, ``/tmp/ttyMOTOR``) is the pty of the simulated board
(``simplefoc_sim``).  Where a line is run with more arguments than documented (a parameters file
that lets a starved simulated board answer late), or where a row is covered by a run of the same
command shape, the row says so.  The tools come from test/ros_tools.py; without them these tests
skip, saying how to get them.

Cannot be run with these wheels: SROS2 enforcement (this Fast DDS has no DDS Security): the
keystore, the enclaves and their permissions are made and checked, and a node started with
``ROS_SECURITY_ENABLE=true ROS_SECURITY_STRATEGY=Enforce`` is checked to refuse to start.
"""

import glob
import json
import os
import re
import shlex
import signal
import subprocess
import sys
import time

from bridge_helpers import board_process
from bridge_helpers import NO_LOAD
from bridge_helpers import wait_for
from fault_helpers import private_domain
import pytest
import ros_tools
import yaml


ROOT = ros_tools.ROOT
PKG = 'nt_event_control'
HANG_S = 300.0  # a hang guard only

# command as documented -> (test that runs it, what it must do)
TABLE = {
    'ros2 pkg prefix --share nt_event_control': (
        'test_pkg_prefix',
        'prints the installed share directory (config/, launch/, security/ in it)',
    ),
    'ros2 run nt_event_control sim --duration 1 --out ~/nt_sim': (
        'test_sim_main_job',
        'exit 0; summary.json and the four figures in the --out directory',
    ),
    'ros2 run nt_event_control sim --duration 12 --out ~/nt_sim': (
        'test_sim_main_job',
        'exit 0; a 12 s run: summary.json and the four figures in the --out directory',
    ),
    'ros2 run nt_event_control sim --out ~/nt_sim': (
        'test_sim_main_job',
        "exit 0; the file's duration_s (12 s): the same as --duration 12",
    ),
    'ros2 run nt_event_control plant': (
        'test_the_loop_by_hand',
        "says 'no --params-file given: using the shipped default .../config/pmsm.yaml'; "
        'runs (given -p duration_s:=600.0); Ctrl-C: summary, exit 0',
    ),
    'ros2 run nt_event_control controller --ros-args --params-file $CFG/pmsm.yaml': (
        'test_the_loop_by_hand',
        'runs in the loop; Ctrl-C: summary, exit 0',
    ),
    'ros2 run nt_event_control controller --ros-args --params-file config/pmsm.yaml': (
        'test_the_loop_by_hand',
        'from the source checkout: the same as with $CFG/pmsm.yaml (run in the checkout)',
    ),
    'ros2 param list /plant': (
        'test_the_loop_by_hand',
        'lists every parameter doc/parameters.md gives for the plant',
    ),
    'ros2 param list /observer': (
        'test_the_loop_by_hand',
        'lists every parameter doc/parameters.md gives for the observer',
    ),
    'ros2 param list /controller': (
        'test_the_loop_by_hand',
        'lists every parameter doc/parameters.md gives for the controller',
    ),
    'ros2 param list /recorder': (
        'test_the_loop_by_hand',
        'lists every parameter doc/parameters.md gives for the recorder',
    ),
    'ros2 param list /bridge': (
        'test_the_bridge_lifecycle_by_hand',
        'lists every parameter doc/parameters.md gives for the bridge',
    ),
    'ros2 topic echo /controller/controller_state': (
        'test_the_loop_by_hand',
        'prints JointState messages with reference_rpm and speed_rpm; Ctrl-C ends it',
    ),
    'ros2 topic echo /diagnostics': (
        'test_the_loop_by_hand',
        "prints DiagnosticArray messages with the controller's status; Ctrl-C ends it",
    ),
    'ros2 param describe /controller m': (
        'test_the_loop_by_hand',
        'prints the type double, the description and the range Min 0.0 Max 1000.0',
    ),
    'ros2 topic pub --once /speed_reference sensor_msgs/msg/JointState "{velocity: [157.08]}"': (
        'test_the_loop_by_hand',
        "exit 0; the controller's next state messages show reference_rpm 1500.0",
    ),
    'ros2 lifecycle set /controller deactivate': (
        'test_the_loop_by_hand',
        "'Transitioning successful'; the controller is then inactive",
    ),
    'ros2 run nt_event_control recorder --ros-args -p path:=runs/motor1': (
        'test_the_loop_by_hand',
        'records the loop into runs/motor1; no warning about the shared /** entries; '
        'Ctrl-C: exit 0',
    ),
    'ros2 run nt_event_control recorder --ros-args -p path:=runs/large': (
        'test_the_loop_by_hand',
        'the same command shape as path:=runs/motor1 (another folder)',
    ),
    'ros2 run nt_event_control simplefoc_sim --params-file board.yaml --link /tmp/ttyMOTOR': (
        'test_identify_on_the_simulated_board',
        'a simulated board on a pty at --link, the motor of board.yaml (noise off); run with '
        'a 1 s board watchdog (a starved host)',
    ),
    'ros2 run nt_event_control simplefoc_sim --params-file board_loop.yaml '
    '--link /tmp/ttyMOTOR': (
        'test_identify_on_the_simulated_board',
        'the same command shape as with board.yaml',
    ),
    'ros2 run nt_event_control identify --params-file given.yaml --port /tmp/ttyMOTOR '
    '--board "simplefoc_sim (large motor)" --out motor.yaml': (
        'test_identify_on_the_simulated_board',
        'exit 0; motor.yaml written with the board name and the port; the motor disabled at '
        'the end',
    ),
    'ros2 run nt_event_control identify --params-file my_motor.yaml --port /dev/ttyACM0': (
        'test_identify_on_the_simulated_board',
        'the same command shape (without --board and --out: motor.yaml beside it)',
    ),
    'ros2 run nt_event_control simplefoc_sim --params-file $CFG/simplefoc.yaml '
    '--link /tmp/ttyFOC': (
        'test_the_bridge_lifecycle_by_hand',
        'a simulated board on a pty at --link',
    ),
    'ros2 run nt_event_control bridge --ros-args --params-file $CFG/simplefoc.yaml '
    '-p bridge:port:=/tmp/ttyFOC': (
        'test_the_bridge_lifecycle_by_hand',
        'starts unconfigured; nothing sent to the board (run with a patient-bridge params file '
        'after $CFG/simplefoc.yaml, the configure current-sense pulse off)',
    ),
    'ros2 run nt_event_control bridge --ros-args --params-file $CFG/simplefoc.yaml '
    '-p bridge:port:=/dev/ttyACM0': (
        'test_the_bridge_lifecycle_by_hand',
        'the same line as with /tmp/ttyFOC, on the device',
    ),
    'ros2 run nt_event_control observer --ros-args --params-file $CFG/simplefoc.yaml': (
        'test_the_bridge_lifecycle_by_hand',
        'runs beside the bridge; exit 0 at the end',
    ),
    'ros2 run nt_event_control controller --ros-args --params-file $CFG/simplefoc.yaml': (
        'test_the_bridge_lifecycle_by_hand',
        'runs beside the bridge; exit 0 at the end',
    ),
    'ros2 lifecycle get /bridge': ('test_the_bridge_lifecycle_by_hand', "'unconfigured [1]'"),
    'ros2 lifecycle set /bridge activate': (
        'test_the_bridge_lifecycle_by_hand',
        "from unconfigured: 'Unknown transition requested, available ones are:' (ros2cli "
        "refuses it, the board receives nothing); from inactive: 'Transitioning successful', "
        'the board receives ME1 and targets',
    ),
    'ros2 lifecycle set /bridge configure': (
        'test_the_bridge_lifecycle_by_hand',
        "'Transitioning successful'; the board is configured, motor disabled",
    ),
    'ros2 lifecycle set /bridge deactivate': (
        'test_the_bridge_lifecycle_by_hand',
        "'Transitioning successful'; the board receives M0.000 and ME0",
    ),
    'ros2 lifecycle set /bridge cleanup': (
        'test_the_bridge_lifecycle_by_hand',
        "'Transitioning successful'; unconfigured",
    ),
    'ros2 lifecycle set /bridge shutdown': (
        'test_the_bridge_lifecycle_by_hand',
        "'Transitioning successful'; the bridge process exits 0, the board disabled at 0 V",
    ),
    'ros2 param describe /bridge port': (
        'test_the_bridge_lifecycle_by_hand',
        'prints its type string and description',
    ),
    'ros2 run nt_event_control composed_bridge --ros-args --params-file $CFG/simplefoc.yaml '
    '-p bridge:port:=/dev/ttyACM0': (
        'test_composed_bridge_by_hand',
        'one process with bridge, observer and controller; the bridge unconfigured; Ctrl-C: '
        'three summaries, exit 0',
    ),
    'ros2 launch nt_event_control nt_event_control.launch.py': (
        'test_a_documented_launch_starts_and_stops',
        'three processes with the shipped pmsm.yaml; Ctrl-C: three summaries, launch exit 0',
    ),
    'ros2 launch nt_event_control nt_event_control.launch.py '
    'params_file:=$CFG/pmsm_paper_literal.yaml': (
        'test_a_documented_launch_starts_and_stops',
        "the same with the paper's file",
    ),
    'ros2 launch nt_event_control nt_event_control.launch.py params_file:=$(ros2 pkg prefix '
    '--share nt_event_control)/config/pmsm_paper_literal.yaml': (
        'test_a_documented_launch_starts_and_stops',
        'the same argv as with $CFG/pmsm_paper_literal.yaml (checked), run as that line',
    ),
    'ros2 run nt_event_control sim --params-file motor.yaml --out run_large_ros': (
        'test_identify_on_the_simulated_board',
        'the three nodes on the written motor.yaml (run with --duration 1): exit 0, the plant '
        "received every trigger, the figures' titles name the file's speed step",
    ),
    'ros2 run nt_event_control composed --ros-args --params-file motor.yaml '
    '-p observer:realtime_priority:=80 -p controller:realtime_priority:=80': (
        'test_identify_on_the_simulated_board',
        'observer + controller on motor.yaml beside the bridge; Ctrl-C: two summaries, exit 0',
    ),
    'ros2 run nt_event_control bridge --ros-args --params-file motor.yaml '
    '-p port:=/tmp/ttyMOTOR -p autostart:=true -p realtime_priority:=80': (
        'test_identify_on_the_simulated_board',
        'the live loop on the board: the motor enabled, targets written = controller triggers '
        '(the controller stopped first), Ctrl-C: exit 0, the board ends with ME0',
    ),
    'ros2 launch nt_event_control composed.launch.py bridge:=false params_file:=$CFG/pmsm.yaml': (
        'test_a_documented_launch_starts_and_stops',
        'one process, composed (observer + controller); Ctrl-C: exit 0, launch exit 0',
    ),
    'ros2 launch nt_event_control composed.launch.py port:=/dev/ttyACM0': (
        'test_launch.py::test_the_composed_launch_takes_port_activate_and_namespace_over_the_file',
        'composed_bridge opens the port given, whatever the file says (run with activate:=true, '
        'namespace:= and a params_file)',
    ),
    'ros2 launch nt_event_control simplefoc_bridge.launch.py port:=/dev/ttyACM0 activate:=true': (
        'test_launch.py::test_the_bridge_launch_takes_port_activate_and_namespace_over_the_file',
        'the bridge opens the port and activates: ME1 then targets; Ctrl-C: M0.000, ME0, exit 0 '
        '(run with namespace:= and a params_file)',
    ),
    'ros2 launch nt_event_control simplefoc_bridge.launch.py port:=/tmp/ttyFOC activate:=true': (
        'test_launch.py::test_the_bridge_launch_takes_port_activate_and_namespace_over_the_file',
        'the same line, the simulated board on its pty',
    ),
    'ros2 launch nt_event_control simplefoc_bridge.launch.py port:=/tmp/ttyFOC': (
        'test_launch.py::test_the_bridge_launch_takes_port_activate_and_namespace_over_the_file',
        'the same command shape (activate:=false, the default, leaves the bridge unconfigured: '
        'test_the_bridge_lifecycle_by_hand then runs the lifecycle commands)',
    ),
    'ros2 launch nt_event_control simplefoc_bridge.launch.py params_file:=$HOME/my_motor.yaml '
    'port:=/dev/serial/by-id/usb-YOUR-BOARD': (
        'test_launch.py::test_the_bridge_launch_takes_port_activate_and_namespace_over_the_file',
        'the same command shape: a params_file and port:= over it',
    ),
    'ros2 security create_keystore ~/nt_keystore': (
        'test_the_sros2_steps',
        'a keystore (public/, private/, enclaves/)',
    ),
    'ros2 security create_enclave ~/nt_keystore /nt_event_control/$e': (
        'test_the_sros2_steps',
        'for each enclave of the documented loop: its key and certificate',
    ),
    'ros2 security create_permission ~/nt_keystore /nt_event_control/$e "$POLICY"': (
        'test_the_sros2_steps',
        'for each enclave: permissions.xml (from the policy) and its signed permissions.p7s',
    ),
    'ros2 run nt_event_control controller --ros-args --enclave /nt_event_control/controller': (
        'test_the_sros2_steps',
        'with ROS_SECURITY_ENABLE=true, Enforce: this Fast DDS has no DDS Security, so the node '
        'refuses to start (exit not 0); the enclave path is the one the keystore has',
    ),
}


PLACEHOLDER = re.compile(r'…|<[\w -]+>')


def _commands_in(text: str) -> list:
    found = []
    fence = False
    prose = []
    lines = iter(text.splitlines())
    for line in lines:
        if line.lstrip().startswith('```'):
            fence = not fence
            continue
        if not fence:
            prose.append(line)
            continue
        body = line.strip()
        while body.endswith('\\'):  # a continued line: one command
            body = body[:-1] + ' ' + next(lines, '').strip()
        if body.startswith('$ '):
            body = body[2:]
        found += [' '.join(s.split()) for s in re.findall(r'\$\((ros2 [^)]*)\)', body)]
        if body.startswith('ros2 '):
            # a trailing '# comment', '  (note)' or '&' is not part of the command
            body = re.split(r'\s#|\s{2,}\(', body)[0].strip()
            found.append(' '.join(re.sub(r'\s*&$', '', body).split()))
    for span in re.findall(r'`(ros2 [^`]+)`', '\n'.join(prose)):
        span = ' '.join(span.split())
        if len(span.split()) >= 4:
            found.append(span)
    return [c for c in found if not PLACEHOLDER.search(c)]


def documented_commands() -> set:
    pages = [os.path.join(ROOT, 'README.md')]
    pages += sorted(glob.glob(os.path.join(ROOT, 'doc', '**', '*.md'), recursive=True))
    found = set()
    for page in pages:
        if os.path.isfile(page):
            with open(page) as fh:
                found.update(_commands_in(fh.read()))
    return found


def test_every_documented_command_is_in_the_table():
    documented = documented_commands()
    assert documented, 'no ros2 command found in README.md or doc/'
    missing = sorted(documented - set(TABLE))
    stale = sorted(set(TABLE) - documented)
    assert not missing, 'documented but not in TABLE (add a row and run it):\n' + '\n'.join(
        missing
    )
    assert not stale, 'in TABLE but no longer documented (remove or update):\n' + '\n'.join(stale)
    here = {n for n in dir(sys.modules[__name__]) if n.startswith('test_')}
    for command, (test, _) in TABLE.items():
        if '::' in test:
            path, name = test.split('::')
            with open(os.path.join(ROOT, 'test', path)) as fh:
                assert f'def {name}(' in fh.read(), (command, test)
        else:
            assert test in here, (command, test)


def test_the_extraction_finds_commands_in_code_blocks_and_spans():
    text = (
        'Run `ros2 param describe /controller m` or `ros2 topic echo`.\n'
        '```bash\nCFG=$(ros2 pkg prefix --share nt_event_control)/config\n'
        'ros2 run nt_event_control plant   # a comment\n'
        '$ ros2 lifecycle set /bridge cleanup          (after a second activate)\n'
        '    ros2 security create_enclave ~/k /x/$e &\n'
        'ros2 launch p a.launch.py x:=1 \\\n    y:=2\n'
        'ros2 run nt_event_control …\nros2 param describe /<node> <name>\n'
        '```\nros2 run outside a block, `ros2 run nt_event_control sweep …` a placeholder\n'
    )
    assert _commands_in(text) == [
        'ros2 pkg prefix --share nt_event_control',
        'ros2 run nt_event_control plant',
        'ros2 lifecycle set /bridge cleanup',
        'ros2 security create_enclave ~/k /x/$e',
        'ros2 launch p a.launch.py x:=1 y:=2',
        'ros2 param describe /controller m',
    ]


# --- running them -----------------------------------------------------------------------------


class Shell:
    """Run documented commands as a user's shell would: the tools' env, $CFG, $POLICY."""

    def __init__(self, env, tmp_path, cwd=None, board=None):
        self.tmp = str(tmp_path)
        self.cwd = cwd or self.tmp
        self.env = dict(
            env,
            ROS_DOMAIN_ID=str(private_domain()),
            ROS_LOG_DIR=os.path.join(self.tmp, 'ros_log'),
            HOME=self.tmp,
        )
        share = subprocess.run(
            ['ros2', 'pkg', 'prefix', '--share', PKG],
            env=self.env,
            capture_output=True,
            text=True,
            check=True,
        ).stdout.strip()
        self.share = share
        self.vars = {
            '$CFG': os.path.join(share, 'config'),
            '$POLICY': os.path.join(share, 'security', 'nt_event_control.policy.xml'),
            '"$POLICY"': os.path.join(share, 'security', 'nt_event_control.policy.xml'),
            '~/': self.tmp + '/',
            '$(ros2 pkg prefix --share nt_event_control)': share,
            '$HOME/': self.tmp + '/',
        }
        if board:
            self.vars['/dev/ttyACM0'] = board
            self.vars['/tmp/ttyFOC'] = board
            self.vars['/tmp/ttyMOTOR'] = board
        self.procs = []

    def argv(self, command: str, extra=()) -> list:
        assert command in TABLE, command
        sub = '$(ros2 pkg prefix --share nt_event_control)'
        words = shlex.split(command.replace(sub, self.vars[sub]))
        out = []
        for w in words:
            for k, v in self.vars.items():
                w = w.replace(k, v) if k != '~/' or w.startswith(k) else w
            out.append(w)
        return out + list(extra)

    def run(self, command: str, extra=(), timeout=HANG_S, env=None) -> subprocess.CompletedProcess:
        return subprocess.run(
            self.argv(command, extra),
            cwd=self.cwd,
            env=env or self.env,
            capture_output=True,
            text=True,
            timeout=timeout,
            stdin=subprocess.DEVNULL,
        )

    def start(
        self, command: str, extra=(), cwd=None, name=None, env=None, stdin=subprocess.DEVNULL
    ) -> subprocess.Popen:
        log = open(os.path.join(self.tmp, (name or str(len(self.procs))) + '.log'), 'w+')
        proc = subprocess.Popen(
            self.argv(command, extra) if command in TABLE else shlex.split(command) + list(extra),
            cwd=cwd or self.cwd,
            env=env or self.env,
            stdout=log,
            stderr=subprocess.STDOUT,
            stdin=stdin,
            start_new_session=True,
        )
        proc.log = log
        self.procs.append(proc)
        return proc

    @staticmethod
    def output(proc) -> str:
        proc.log.flush()
        with open(proc.log.name) as fh:
            return fh.read()

    def stop(self, proc) -> tuple:
        """Ctrl-C (SIGINT to its process group); return (exit code, output)."""
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGINT)
        try:
            proc.wait(HANG_S)
        except subprocess.TimeoutExpired:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()
        return proc.returncode, self.output(proc)

    def close(self):
        for proc in self.procs:
            if proc.poll() is None:
                os.killpg(proc.pid, signal.SIGKILL)
                proc.wait()
            proc.log.close()
        # the ros2 CLI may have spawned its daemon for this domain: end it
        subprocess.run(['ros2', 'daemon', 'stop'], env=self.env, capture_output=True, timeout=60)


@pytest.fixture
def shell_env():
    return ros_tools.tools_env()


def test_pkg_prefix(shell_env, tmp_path):
    sh = Shell(shell_env, tmp_path)
    try:
        out = sh.run('ros2 pkg prefix --share nt_event_control')
        assert out.returncode == 0, out.stderr
        share = out.stdout.strip()
        for sub in (
            'config/pmsm.yaml',
            'launch/nt_event_control.launch.py',
            'security/nt_event_control.policy.xml',
        ):
            assert os.path.isfile(os.path.join(share, sub)), (share, sub)
    finally:
        sh.close()


def test_sim_main_job(shell_env, tmp_path):
    sh = Shell(shell_env, tmp_path)
    try:
        # the 12 s lines differ from the 1 s one in the duration only (a 12 s run through the
        # three nodes takes minutes on a loaded host): run the short one
        short = sh.argv('ros2 run nt_event_control sim --duration 1 --out ~/nt_sim')
        assert sh.argv('ros2 run nt_event_control sim --duration 12 --out ~/nt_sim') == [
            w.replace('1', '12') if w == '1' else w for w in short
        ]
        assert sh.argv('ros2 run nt_event_control sim --out ~/nt_sim') == [
            w for w in short if w not in ('--duration', '1')
        ]
        out = sh.run('ros2 run nt_event_control sim --duration 1 --out ~/nt_sim')
        assert out.returncode == 0, out.stdout + out.stderr
        written = set(os.listdir(os.path.join(sh.tmp, 'nt_sim')))
    finally:
        sh.close()
    figures = {'sim_speed.png', 'sim_iq.png', 'sim_uq.png', 'sim_triggers.png'}
    assert {'summary.json'} | figures <= written, sorted(written)


def _state_reference(sh, timeout=HANG_S) -> dict:
    """Return {label: value} of the next controller_state message (``ros2 topic echo``)."""
    out = subprocess.run(
        [
            'ros2',
            'topic',
            'echo',
            '--once',
            '--no-daemon',
            '/controller/controller_state',
            'sensor_msgs/msg/JointState',
        ],
        env=sh.env,
        capture_output=True,
        text=True,
        timeout=timeout,
    )
    msg = yaml.safe_load(out.stdout.split('\n---')[0]) or {}
    return dict(zip(msg.get('name', []), msg.get('position', [])))


def _documented_parameters(node: str) -> set:
    """Return the parameter names doc/parameters.md gives in the section of ``node``."""
    with open(os.path.join(ROOT, 'doc', 'parameters.md')) as fh:
        text = fh.read()
    section = re.search(rf'^## {node}\n(.*?)(?=^## |\Z)', text, re.M | re.S)
    assert section, f'no "## {node}" section in doc/parameters.md'
    return set(re.findall(r'^\| `([^`]+)` \|', section.group(1), re.M))


def _check_param_list(sh, node):
    """Run ``ros2 param list /<node>``: every parameter the docs give for it is listed."""
    documented = _documented_parameters(node)
    assert documented, node
    listed = set()
    for _ in range(30):
        out = sh.run(f'ros2 param list /{node}', timeout=120)
        listed = set(out.stdout.split())
        if out.returncode == 0 and documented <= listed:
            break
        time.sleep(2.0)
    assert documented <= listed, (node, sorted(documented - listed), out.stderr)


def _echo(sh, command, until, name):
    """Start a documented ``ros2 topic echo``, wait for ``until`` in its output, Ctrl-C it."""
    proc = sh.start(command, name=name)
    seen = wait_for(lambda: until in sh.output(proc) or proc.poll() is not None, HANG_S)
    code, out = sh.stop(proc)
    assert seen and until in out, (command, out[-3000:])
    return code, out


def test_the_loop_by_hand(shell_env, tmp_path):
    """Run plant, observer, controller (shipped pmsm.yaml), then the operator's commands."""
    sh = Shell(shell_env, tmp_path)
    try:
        # the fallback: no --params-file -> the shipped pmsm.yaml (12 s, enough for this test)
        plant = sh.start(
            'ros2 run nt_event_control plant',
            extra=['--ros-args', '-p', 'duration_s:=600.0'],
            name='plant',
        )
        observer = sh.start(
            f'ros2 run nt_event_control observer --ros-args --params-file '
            f"{sh.vars['$CFG']}/pmsm.yaml -p duration_s:=600.0",
            name='observer',
        )
        controller = sh.start(
            'ros2 run nt_event_control controller --ros-args --params-file $CFG/pmsm.yaml',
            extra=['-p', 'duration_s:=600.0'],
            name='controller',
        )
        # the same controller line from the source checkout, where config/pmsm.yaml is: in a
        # domain of its own (a second /controller), up to its first log line, then stopped
        from_checkout = sh.start(
            'ros2 run nt_event_control controller --ros-args --params-file config/pmsm.yaml',
            cwd=ROOT,
            name='checkout',
            env=dict(sh.env, ROS_DOMAIN_ID=str(private_domain())),
        )
        recorder = sh.start(
            'ros2 run nt_event_control recorder --ros-args -p path:=runs/motor1', name='recorder'
        )
        described = None
        for _ in range(30):
            described = sh.run('ros2 param describe /controller m', timeout=120)
            if described.returncode == 0 and 'Min value' in described.stdout:
                break
            time.sleep(2.0)
        assert 'Type: double' in described.stdout, described.stdout + described.stderr
        assert re.search(r'Min value:\s*0\.0', described.stdout), described.stdout
        assert re.search(r'Max value:\s*1000\.0', described.stdout), described.stdout
        for node in ('plant', 'observer', 'controller', 'recorder'):
            _check_param_list(sh, node)
        _, echoed = _echo(
            sh, 'ros2 topic echo /controller/controller_state', 'reference_rpm', 'echo_state'
        )
        assert 'speed_rpm' in echoed and 'name:' in echoed, echoed[-3000:]
        _, echoed = _echo(sh, 'ros2 topic echo /diagnostics', 'controller: ', 'echo_diag')
        assert 'status:' in echoed and 'level:' in echoed, echoed[-3000:]
        # runs/large is the same command shape as runs/motor1
        assert sh.argv('ros2 run nt_event_control recorder --ros-args -p path:=runs/large') == [
            w.replace('motor1', 'large')
            for w in sh.argv('ros2 run nt_event_control recorder --ros-args -p path:=runs/motor1')
        ]
        state = _state_reference(sh)
        assert state['reference_rpm'] != pytest.approx(1500.0, abs=0.1), state  # not yet
        pub = sh.run(
            'ros2 topic pub --once /speed_reference sensor_msgs/msg/JointState '
            '"{velocity: [157.08]}"',
            timeout=120,
        )
        assert pub.returncode == 0, pub.stdout + pub.stderr
        assert wait_for(
            lambda: _state_reference(sh)['reference_rpm'] == pytest.approx(1500.0, abs=0.1),
            timeout_s=120,
        ), _state_reference(sh)
        deact = sh.run('ros2 lifecycle set /controller deactivate', timeout=120)
        assert 'Transitioning successful' in deact.stdout, deact.stdout + deact.stderr
        get = subprocess.run(
            ['ros2', 'lifecycle', 'get', '/controller'],
            env=sh.env,
            capture_output=True,
            text=True,
            timeout=120,
        )
        assert get.stdout.startswith('inactive'), get.stdout + get.stderr
        assert wait_for(lambda: 'P (lyapunov)' in sh.output(from_checkout), timeout_s=HANG_S)
        results = {
            p: sh.stop(proc)
            for p, proc in [
                ('recorder', recorder),
                ('checkout', from_checkout),
                ('controller', controller),
                ('observer', observer),
                ('plant', plant),
            ]
        }
    finally:
        sh.close()
    for name, (code, out) in results.items():
        assert code == 0, (name, out)
    assert 'no --params-file given: using the shipped default' in results['plant'][1]
    assert os.path.join(sh.vars['$CFG'], 'pmsm.yaml') in results['plant'][1]
    for name in ('plant', 'observer', 'controller'):
        assert f'{name} summary:' in results[name][1], results[name][1]
    assert 'is not a parameter of node' not in results['recorder'][1], results['recorder'][1]
    assert glob.glob(os.path.join(sh.tmp, 'runs', 'motor1', '*.mcap')) or glob.glob(
        os.path.join(sh.tmp, 'runs', 'motor1*')
    ), os.listdir(sh.tmp)


def _patient_bridge(tmp_path) -> str:
    """Return a params file that lets a starved simulated board answer late (no pulse)."""
    path = tmp_path / 'patient.yaml'
    path.write_text(
        yaml.safe_dump(
            {
                '/**/bridge': {
                    'ros__parameters': {
                        'reply_timeout_s': 5.0,
                        'sample_timeout_s': 30.0,
                        'configure_attempts': 100,
                        'wait_for_subscribers': 0,
                        'rate_tolerance': 0.5,
                        # no current-sense pulse at configure: no ME1 before activate
                        'current_sense_test_a': 0.0,
                    }
                }
            }
        )
    )
    return str(path)


def _received(wire):
    try:
        with open(wire) as fh:
            return [json.loads(r)['rx'] for r in fh if '"rx"' in r]
    except (OSError, ValueError):
        return []


def test_the_bridge_lifecycle_by_hand(shell_env, tmp_path):
    sh = Shell(shell_env, tmp_path)
    link = str(tmp_path / 'ttyFOC')
    sh.vars['/dev/ttyACM0'] = sh.vars['/tmp/ttyFOC'] = link
    wire = str(tmp_path / 'wire.jsonl')
    patient = ['--params-file', _patient_bridge(tmp_path)]
    try:
        board = sh.start(
            'ros2 run nt_event_control simplefoc_sim --params-file $CFG/simplefoc.yaml '
            '--link /tmp/ttyFOC',
            extra=['--log', wire, '--set', 'initial_speed_rpm=0.0'],
            name='board',
            stdin=subprocess.PIPE,  # the board quits at the end of its stdin
        )
        assert wait_for(lambda: os.path.exists(link) or board.poll() is not None, 60.0)
        assert board.poll() is None, sh.output(board)
        bridge = sh.start(
            'ros2 run nt_event_control bridge --ros-args --params-file $CFG/simplefoc.yaml '
            '-p bridge:port:=/tmp/ttyFOC',
            extra=patient,
            name='bridge',
        )
        observer = sh.start(
            'ros2 run nt_event_control observer --ros-args --params-file $CFG/simplefoc.yaml',
            name='observer',
        )
        controller = sh.start(
            'ros2 run nt_event_control controller --ros-args --params-file $CFG/simplefoc.yaml',
            name='controller',
        )
        get = None
        for _ in range(60):
            get = sh.run('ros2 lifecycle get /bridge', timeout=120)
            if get.returncode == 0:
                break
            time.sleep(2.0)
        assert get.stdout.startswith('unconfigured [1]'), get.stdout + get.stderr
        assert _received(wire) == []  # nothing sent while unconfigured

        def lifecycle(transition):
            # each ros2 call is a new participant: until it has discovered the bridge it answers
            # 'Node not found' (seen once on a loaded host right after a successful 'get')
            for _ in range(30):
                done = sh.run(f'ros2 lifecycle set /bridge {transition}', timeout=HANG_S)
                if done.stderr.strip() != 'Node not found':
                    return done
                time.sleep(1.0)
            return done

        early = lifecycle('activate')
        assert early.returncode == 1, early
        assert 'Unknown transition requested, available ones are:' in early.stderr, early
        assert '- configure [1]' in early.stderr, early
        assert _received(wire) == []
        out = lifecycle('configure')
        assert 'Transitioning successful' in out.stdout, (
            out.stdout + out.stderr + sh.output(bridge)
        )
        assert _received(wire) and 'ME1' not in _received(wire)
        described = sh.run('ros2 param describe /bridge port', timeout=120)
        assert 'Type: string' in described.stdout, described.stdout + described.stderr
        assert 'Description:' in described.stdout, described.stdout
        _check_param_list(sh, 'bridge')
        out = lifecycle('activate')
        assert 'Transitioning successful' in out.stdout, out.stdout + out.stderr
        assert wait_for(lambda: 'ME1' in _received(wire), timeout_s=HANG_S)
        n = len(_received(wire))
        out = lifecycle('deactivate')
        assert 'Transitioning successful' in out.stdout, out.stdout + out.stderr
        assert wait_for(lambda: 'ME0' in _received(wire)[n:], timeout_s=HANG_S)
        assert 'M0.000' in _received(wire)[n:]
        out = lifecycle('cleanup')
        assert 'Transitioning successful' in out.stdout, out.stdout + out.stderr
        out = lifecycle('configure')
        assert 'Transitioning successful' in out.stdout, out.stdout + out.stderr
        out = lifecycle('shutdown')
        assert 'Transitioning successful' in out.stdout, out.stdout + out.stderr
        bridge.wait(HANG_S)
        codes = {'bridge': (bridge.returncode, sh.output(bridge))}
        codes.update(
            {n: sh.stop(p) for n, p in [('controller', controller), ('observer', observer)]}
        )
        rx = [ln for ln in _received(wire) if ln != 'ME']
        sh.stop(board)
    finally:
        sh.close()
    for name, (code, out) in codes.items():
        assert code == 0, (name, out)
    assert rx[-2:] == ['M0.000', 'ME0'] or rx[-1] == 'ME0', rx[-10:]
    enables = [ln for ln in rx if ln in ('ME0', 'ME1')]
    assert enables.count('ME1') == 1, enables  # only the one activate enabled the motor


def test_composed_bridge_by_hand(shell_env, tmp_path):
    sh = Shell(shell_env, tmp_path)
    link = str(tmp_path / 'ttyFOC')
    sh.vars['/dev/ttyACM0'] = link
    try:
        board = board_process(
            link, str(tmp_path / 'wire.jsonl'), '--set', 'initial_speed_rpm=0.0', *NO_LOAD
        )
        proc = sh.start(
            'ros2 run nt_event_control composed_bridge --ros-args --params-file '
            '$CFG/simplefoc.yaml -p bridge:port:=/dev/ttyACM0',
            name='composed_bridge',
        )
        get = None
        for _ in range(60):
            get = subprocess.run(
                ['ros2', 'lifecycle', 'get', '/bridge'],
                env=sh.env,
                capture_output=True,
                text=True,
                timeout=120,
            )
            if get.returncode == 0:
                break
            time.sleep(2.0)
        assert get.stdout.startswith('unconfigured'), get.stdout + get.stderr
        nodes = []
        for _ in range(10):
            nodes = subprocess.run(
                ['ros2', 'node', 'list', '--no-daemon', '--spin-time', '5'],
                env=sh.env,
                capture_output=True,
                text=True,
                timeout=120,
            ).stdout.split()
            if {'/bridge', '/observer', '/controller'} <= set(nodes):
                break
        assert {'/bridge', '/observer', '/controller'} <= set(nodes), nodes
        code, out = sh.stop(proc)
        board.communicate('quit\n', timeout=HANG_S)
    finally:
        sh.close()
    assert code == 0, out
    for name in ('bridge', 'observer', 'controller'):
        assert f'{name} summary:' in out, out


def test_identify_on_the_simulated_board(shell_env, tmp_path):
    """The identification walk-through: a board from board.yaml, identify from given.yaml."""
    sh = Shell(shell_env, tmp_path)
    link = str(tmp_path / 'ttyMOTOR')
    sh.vars['/tmp/ttyMOTOR'] = sh.vars['/dev/ttyACM0'] = link
    wire = str(tmp_path / 'wire.jsonl')
    with open(os.path.join(sh.vars['$CFG'], 'simplefoc.yaml')) as fh:
        shipped = yaml.safe_load(fh)
    (tmp_path / 'given.yaml').write_text(yaml.safe_dump(shipped))
    board = dict(shipped)
    # the plant at rest without load; noise off but 0.1 mA of current noise (a current column
    # exactly 0 at rest reads as no current sense)
    board['/**/plant'] = {
        'ros__parameters': dict(
            shipped['/**/plant']['ros__parameters'],
            initial_speed_rpm=0.0,
            load_torque_nm=[0.0, 0.0],
            speed_noise_rpm=0.0,
            current_noise_a=1e-4,
        )
    }
    (tmp_path / 'board.yaml').write_text(yaml.safe_dump(board))
    command = (
        'ros2 run nt_event_control identify --params-file given.yaml --port /tmp/ttyMOTOR '
        '--board "simplefoc_sim (large motor)" --out motor.yaml'
    )
    # the other documented lines are the same command shapes
    assert sh.argv(
        'ros2 run nt_event_control identify --params-file my_motor.yaml --port /dev/ttyACM0'
    ) == [w.replace('given', 'my_motor') for w in sh.argv(command)[:8]]
    assert sh.argv(
        'ros2 run nt_event_control simplefoc_sim --params-file board_loop.yaml '
        '--link /tmp/ttyMOTOR'
    ) == [
        w.replace('board.yaml', 'board_loop.yaml')
        for w in sh.argv(
            'ros2 run nt_event_control simplefoc_sim --params-file board.yaml '
            '--link /tmp/ttyMOTOR'
        )
    ]
    try:
        sim = sh.start(
            'ros2 run nt_event_control simplefoc_sim --params-file board.yaml '
            '--link /tmp/ttyMOTOR',
            # a starved host may leave the board 100 ms without a line: a 1 s watchdog
            extra=['--log', wire, '--sketch', 'watchdog_timeout_ms=1000'],
            name='board',
            stdin=subprocess.PIPE,  # the board quits at the end of its stdin
        )
        assert wait_for(lambda: os.path.exists(link) or sim.poll() is not None, 60.0)
        assert sim.poll() is None, sh.output(sim)
        done = sh.run(command, timeout=HANG_S * 2)
        rx = [ln for ln in _received(wire) if ln != 'ME']
        sh.stop(sim)
        sim_run = sh.run(
            'ros2 run nt_event_control sim --params-file motor.yaml --out run_large_ros',
            extra=['--duration', '1'],
        )
        # live: a fresh board at rest (identify leaves the motor coasting from its last level,
        # and the bridge's configure refuses a turning motor) with the scenario's load step
        loop = dict(board)
        loop['/**/plant'] = {
            'ros__parameters': dict(
                board['/**/plant']['ros__parameters'],
                load_times_s=[0.0, 10.0],
                load_torque_nm=[0.0, 0.09],
            )
        }
        (tmp_path / 'board_loop.yaml').write_text(yaml.safe_dump(loop))
        os.unlink(wire)
        assert wait_for(lambda: not os.path.lexists(link), 60.0)  # the first board's link gone
        sim = sh.start(
            'ros2 run nt_event_control simplefoc_sim --params-file board_loop.yaml '
            '--link /tmp/ttyMOTOR',
            extra=['--log', wire, '--sketch', 'watchdog_timeout_ms=1000'],
            name='board_loop',
            stdin=subprocess.PIPE,
        )
        assert wait_for(lambda: os.path.exists(link) or sim.poll() is not None, 60.0)
        assert sim.poll() is None, sh.output(sim)
        composed = sh.start(
            'ros2 run nt_event_control composed --ros-args --params-file motor.yaml '
            '-p observer:realtime_priority:=80 -p controller:realtime_priority:=80',
            name='composed',
        )
        bridge = sh.start(
            'ros2 run nt_event_control bridge --ros-args --params-file motor.yaml '
            '-p port:=/tmp/ttyMOTOR -p autostart:=true -p realtime_priority:=80',
            name='bridge',
        )
        assert wait_for(lambda: 'motor enabled' in sh.output(bridge), HANG_S), sh.output(bridge)
        time.sleep(2.0)
        # the controller first, so that every command it decided reaches the bridge
        c_code, c_out = sh.stop(composed)
        b_code, b_out = sh.stop(bridge)
        live_codes, live_out = (c_code, b_code), c_out + b_out
        live_rx = [ln for ln in _received(wire) if ln != 'ME']
        sh.stop(sim)
    finally:
        sh.close()
    assert done.returncode == 0, done.stdout[-3000:] + done.stderr[-3000:]
    written = (tmp_path / 'motor.yaml').read_text()
    assert 'simplefoc_sim (large motor)' in written, written[:2000]
    assert f'port: {link}' in written, written[:2000]
    assert 'ME1' in rx and rx[-1] == 'ME0', rx[-10:]  # enabled for the experiment, disabled after
    # the loop on the written file: through the three nodes, then live on the board
    assert sim_run.returncode == 0, sim_run.stdout[-3000:] + sim_run.stderr[-3000:]
    summary = json.loads(sim_run.stdout.strip().splitlines()[-1])
    assert summary['triggers'] == summary['commands_received_by_plant'] > 0, summary
    assert live_codes == (0, 0), live_out
    triggers = int(re.search(r'controller summary: .*?triggers_total=(\d+)', live_out).group(1))
    sent = int(re.search(r'bridge summary: .*?targets_sent=(\d+)', live_out).group(1))
    assert 'motor enabled' in live_out and triggers == sent > 0, live_out[-3000:]
    assert live_rx[-1] == 'ME0', live_rx[-10:]


@pytest.mark.parametrize(
    'command',
    [
        'ros2 launch nt_event_control nt_event_control.launch.py',
        'ros2 launch nt_event_control nt_event_control.launch.py params_file:=$(ros2 pkg prefix '
        '--share nt_event_control)/config/pmsm_paper_literal.yaml',
        'ros2 launch nt_event_control composed.launch.py bridge:=false '
        'params_file:=$CFG/pmsm.yaml',
    ],
)
def test_a_documented_launch_starts_and_stops(shell_env, tmp_path, command):
    sh = Shell(shell_env, tmp_path)
    if 'pkg prefix' in command:  # the $CFG line is the same argv
        assert sh.argv(command) == sh.argv(
            'ros2 launch nt_event_control nt_event_control.launch.py '
            'params_file:=$CFG/pmsm_paper_literal.yaml'
        )
    try:
        proc = sh.start(command, name='launch')
        assert wait_for(
            lambda: ': P (' in sh.output(proc) or proc.poll() is not None, timeout_s=HANG_S
        ), sh.output(proc)
        code, out = sh.stop(proc)
    finally:
        sh.close()
    assert code == 0, out
    names = (
        ('observer', 'controller')
        if 'composed' in command
        else ('plant', 'observer', 'controller')
    )
    for name in names:
        assert out.count(f'{name} summary:') == 1, out
    assert 'process has died' not in out and "sending signal 'SIGTERM'" not in out, out


def _documented_enclaves() -> list:
    """Return the enclave list of the SROS2 steps' ``for e in ...`` loop in the docs."""
    pages = [os.path.join(ROOT, 'README.md')]
    pages += sorted(glob.glob(os.path.join(ROOT, 'doc', '**', '*.md'), recursive=True))
    for page in pages:
        if os.path.isfile(page):
            with open(page) as fh:
                text = fh.read()
            found = re.search(r'for e in ([\w ]+); do\s*\n\s*ros2 security create_enclave', text)
            if found:
                return found.group(1).split()
    return []


def _policy_enclaves(sh) -> list:
    with open(sh.vars['$POLICY']) as fh:
        return [p.rsplit('/', 1)[1] for p in re.findall(r'<enclave path="([^"]+)"', fh.read())]


def test_the_sros2_steps(shell_env, tmp_path):
    sh = Shell(shell_env, tmp_path)
    try:
        out = sh.run('ros2 security create_keystore ~/nt_keystore')
        assert out.returncode == 0, out.stdout + out.stderr
        keystore = os.path.join(sh.tmp, 'nt_keystore')
        for sub in ('public', 'private', 'enclaves'):
            assert os.path.isdir(os.path.join(keystore, sub)), os.listdir(keystore)
        enclaves = _documented_enclaves()
        assert enclaves, 'no "for e in ...; do ros2 security create_enclave" loop in the docs'
        for e in enclaves:
            for command in (
                'ros2 security create_enclave ~/nt_keystore /nt_event_control/$e',
                'ros2 security create_permission ~/nt_keystore /nt_event_control/$e "$POLICY"',
            ):
                argv = [w.replace('$e', e) for w in sh.argv(command)]
                done = subprocess.run(
                    argv, env=sh.env, capture_output=True, text=True, timeout=HANG_S, cwd=sh.tmp
                )
                assert done.returncode == 0, (argv, done.stdout + done.stderr)
            enclave = os.path.join(keystore, 'enclaves', 'nt_event_control', e)
            for f in (
                'cert.pem',
                'key.pem',
                'permissions.xml',
                'permissions.p7s',
                'governance.p7s',
            ):
                assert os.path.isfile(os.path.join(enclave, f)), (e, os.listdir(enclave))
        # Enforce: this Fast DDS has no DDS Security, so the node must refuse to start
        secure = dict(
            sh.env,
            ROS_SECURITY_KEYSTORE=keystore,
            ROS_SECURITY_ENABLE='true',
            ROS_SECURITY_STRATEGY='Enforce',
        )
        run = sh.run(
            'ros2 run nt_event_control controller --ros-args --enclave '
            '/nt_event_control/controller',
            env=secure,
            timeout=HANG_S,
        )
        assert run.returncode != 0, run.stdout + run.stderr
        assert 'summary' not in run.stdout + run.stderr
        documented, policy = set(enclaves), set(_policy_enclaves(sh))
    finally:
        sh.close()
    # every enclave a launch file or executable uses must get its keys from the documented loop
    missing = sorted(policy - documented)
    assert not missing, missing
