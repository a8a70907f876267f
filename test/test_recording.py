# SPDX-FileCopyrightText: 2026 nt_event_control maintainers
# SPDX-License-Identifier: Apache-2.0

"""
Recordings: the main job's ``--record`` and the ``recorder`` executable.

Every bag is read back with Foxglove's ``mcap-ros2-support`` (an independent reader) and
``rosbags``; the counts are compared with what the controller and the plant reported.
"""

import json
import os
import re
import signal
import subprocess
import sys
import time

from conftest import ROOT
from fault_helpers import private_domain
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory
from nt_event_control.nodes.contract import sample_ns
from nt_event_control.nodes.contract import stamp_to_ns
from nt_event_control.nodes.runner import make_executor
from nt_event_control.nodes.sim_main import build_nodes
from nt_event_control.recording import BagWriter
from nt_event_control.recording import check_new_bag_path
from nt_event_control.recording import RecordingError
import pytest
import rclpy
from ros_helpers import ros_args
from ros_helpers import SHORT
from rosbags.rosbag2 import Reader
import yaml


# re-offer period of these loops: short, so that re-offers (a busy host's) happen here also on a
# quiet one, and the recordings' counts are checked with them
REOFFER_S = 0.0005

LOOP_TOPICS = (
    '/joint_states',
    '/disturbance_estimates',
    '/u_q_command',
    '/lockstep/decided',
    '/clock',
    '/controller/controller_state',
    '/diagnostics',
)


def read_bag(path):
    """Return {topic: [(log_time_ns, publish_time_ns, decoded message)]} via mcap-ros2-support."""
    mcaps = [f for f in os.listdir(path) if f.endswith('.mcap')]
    assert len(mcaps) == 1, os.listdir(path)
    out = {}
    with open(os.path.join(path, mcaps[0]), 'rb') as fh:
        reader = make_reader(fh, decoder_factories=[DecoderFactory()])
        assert reader.get_header().profile == 'ros2'
        for _schema, channel, message, ros_msg in reader.iter_decoded_messages(
            log_time_order=False  # file order = the order the recorder received them
        ):
            out.setdefault(channel.topic, []).append(
                (message.log_time, message.publish_time, ros_msg)
            )
    return out


def metadata(path):
    with open(os.path.join(path, 'metadata.yaml')) as fh:
        return yaml.safe_load(fh)['rosbag2_bagfile_information']


def check_bag_is_complete(path, decoded):
    """metadata.yaml agrees with the MCAP file and rosbags opens it too."""
    info = metadata(path)
    assert info['version'] == 9
    assert info['storage_identifier'] == 'mcap'
    assert [os.path.isfile(os.path.join(path, f)) for f in info['relative_file_paths']] == [True]
    counts = {
        t['topic_metadata']['name']: t['message_count'] for t in info['topics_with_message_count']
    }
    assert counts == {topic: len(decoded.get(topic, [])) for topic in counts}
    assert info['message_count'] == sum(counts.values())
    with Reader(path) as bag:
        assert bag.message_count == info['message_count']
    return counts


def collapse_repeats(values):
    """Return ``values`` with each run of equal neighbours kept once, and how many were dropped."""
    out = []
    for v in values:
        if not out or v != out[-1]:
            out.append(v)
    return out, len(values) - len(out)


def assert_stamps_in_order_repeats_counted(messages, n_samples, repeats, fs=20000.0):
    """
    Every sample's stamp in order; a stamp twice only right after itself, ``repeats`` in all.

    The repeats are the lockstep handshake's re-offers (a sample undecided for a re-offer period
    is published again, and the observer answers it with its estimates again): on a busy host
    they happen, and the node that sent them counted each one.
    """
    stamps = [stamp_to_ns(m.header.stamp) for _, _, m in messages]
    once, repeated = collapse_repeats(stamps)
    assert once == [sample_ns(k, fs) for k in range(n_samples)]
    assert repeated == repeats


@pytest.fixture(scope='module')
def recorded_main_job(tmp_path_factory):
    """Run the main job on the short Sec. 6 scenario with --record, in its own process."""
    tmp = tmp_path_factory.mktemp('sim_record')
    bag = tmp / 'run'
    argv = [
        sys.executable,
        '-m',
        'nt_event_control.nodes.sim_main',
        '--out',
        str(tmp / 'out'),
        '--no-progress',
        '--record',
        str(bag),
    ] + ros_args(dict(SHORT, lockstep_reoffer_s=REOFFER_S))
    # a domain of its own: nothing left over from another test may join its lockstep
    env = dict(os.environ, ROS_DOMAIN_ID=str(private_domain()))
    t0 = time.time_ns()
    proc = subprocess.run(argv, cwd=ROOT, env=env, capture_output=True, text=True, timeout=600)
    t1 = time.time_ns()
    assert proc.returncode == 0, proc.stdout + proc.stderr
    summary = json.loads(proc.stdout.strip().splitlines()[-1])
    return {'bag': str(bag), 'summary': summary, 'decoded': read_bag(str(bag)), 'window': (t0, t1)}


def test_main_job_recording_counts_equal_triggers_and_commands_received(recorded_main_job):
    s, decoded = recorded_main_job['summary'], recorded_main_job['decoded']
    assert s['samples'] == 6001
    assert s['triggers'] > 100
    commands = decoded['/u_q_command']
    assert len(commands) == s['triggers'] == s['commands_received_by_plant']
    assert s['commands_in_recording'] == s['triggers']
    # the decided topic reports the running trigger count; it ends at the same number
    decided = [tuple(m.data) for _, _, m in decoded['/lockstep/decided']]
    once, again = collapse_repeats(decided)  # a re-offer of a decided sample: decided again
    assert [k for k, _ in once] == list(range(s['samples']))
    assert again == s['reoffers']['controller_decided_again']
    assert decided[-1][1] == s['triggers']
    assert all(len(m.data) == 1 and abs(m.data[0]) <= 13.9 for _, _, m in commands)


def test_main_job_recording_has_every_measurement_stamp_once_in_order(recorded_main_job):
    s, decoded = recorded_main_job['summary'], recorded_main_job['decoded']
    again = s['reoffers']
    print(f'\nre-offers in the recorded main job: {again}')
    assert_stamps_in_order_repeats_counted(decoded['/joint_states'], s['samples'], again['plant'])
    assert_stamps_in_order_repeats_counted(
        decoded['/disturbance_estimates'], s['samples'], again['observer']
    )
    # the controller's state: every 20th sample, in order, its trigger count that of the decided
    states = decoded['/controller/controller_state']
    stamps = [stamp_to_ns(m.header.stamp) for _, _, m in states]
    assert stamps == [sample_ns(k, 20000.0) for k in range(0, s['samples'], 20)]
    decided = dict(tuple(m.data) for _, _, m in decoded['/lockstep/decided'])  # repeats agree
    triggers = [m.position[list(m.name).index('triggers')] for _, _, m in states]
    assert triggers == [decided[k] for k in range(0, s['samples'], 20)]
    clock = [stamp_to_ns(m.clock) for _, _, m in decoded['/clock']]
    assert clock == sorted(set(clock)) and clock[0] == 0


def test_main_job_recording_is_a_complete_rosbag2_folder(recorded_main_job):
    bag, decoded = recorded_main_job['bag'], recorded_main_job['decoded']
    counts = check_bag_is_complete(bag, decoded)
    assert set(counts) == set(LOOP_TOPICS)
    assert counts == recorded_main_job['summary']['recording']['messages_per_topic']
    topics = {
        t['topic_metadata']['name']: t['topic_metadata']
        for t in metadata(bag)['topics_with_message_count']
    }
    assert topics['/joint_states']['type'] == 'sensor_msgs/msg/JointState'
    assert topics['/u_q_command']['type'] == 'std_msgs/msg/Float64MultiArray'
    # the offered QoS is kept for playback, liveliness of the command topic included
    qos = topics['/u_q_command']['offered_qos_profiles'][0]
    assert (qos['reliability'], qos['liveliness']) == ('reliable', 'manual_by_topic')
    assert qos['liveliness_lease_duration'] == {'sec': 0, 'nsec': 250_000_000}


def test_receive_times_are_the_system_clock_during_the_run(recorded_main_job):
    t0, t1 = recorded_main_job['window']
    for topic, messages in recorded_main_job['decoded'].items():
        log_times = [log for log, _, _ in messages]
        assert all(t0 <= t <= t1 for t in log_times), topic
        assert log_times == sorted(log_times), topic  # one thread receives them in turn
        assert all(pub == log for log, pub, _ in messages), topic  # no source timestamp here


def run_cli(module, args, timeout=120):
    return subprocess.run(
        [sys.executable, '-m', module] + args,
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=timeout,
    )


@pytest.fixture(params=['exists', 'parent_is_a_file'])
def bad_bag_path(request, tmp_path):
    if request.param == 'exists':
        path = tmp_path / 'old_run'
        path.mkdir()
        (path / 'keep.txt').write_text('an earlier recording')
        return path, 'exists already'
    blocker = tmp_path / 'file.txt'
    blocker.write_text('not a folder')
    return blocker / 'run', 'is not a folder'


def tree(path):
    return sorted(str(p.relative_to(path)) for p in path.rglob('*'))


def test_main_job_refuses_a_bad_recording_path_before_the_run(bad_bag_path, tmp_path):
    path, reason = bad_bag_path
    before = tree(tmp_path)
    out = tmp_path / 'out'
    proc = run_cli(
        'nt_event_control.nodes.sim_main',
        ['--out', str(out), '--no-progress', '--record', str(path)] + ros_args(SHORT),
    )
    assert proc.returncode == 2, proc.stdout + proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith('error: recording path') and reason in lines[0]
    assert proc.stdout == ''  # nothing ran
    assert tree(tmp_path) == before  # nothing written, the old folder untouched


def test_recorder_refuses_a_bad_recording_path(bad_bag_path, tmp_path):
    path, reason = bad_bag_path
    before = tree(tmp_path)
    proc = run_cli('nt_event_control.nodes.recorder', ['--ros-args', '-p', f'path:={path}'])
    assert proc.returncode == 2, proc.stdout + proc.stderr
    assert f"error: recording path '{path}'" in proc.stderr and reason in proc.stderr
    assert tree(tmp_path) == before


@pytest.mark.parametrize(
    'override, name',
    [
        ('topics:=["speed_ref:std_msgs/msg/NoSuchType"]', 'topics'),
        ('topics:=["speed_ref:notapackage"]', 'topics'),
        ('compression:=lz4', 'compression'),
        ('queue_depth:=0', 'queue_depth'),
        ('diagnostics_period_s:=0.0', 'diagnostics_period_s'),
    ],
)
def test_recorder_bad_parameter_is_named_and_nothing_is_written(override, name, tmp_path):
    bag = tmp_path / 'run'
    proc = run_cli(
        'nt_event_control.nodes.recorder', ['--ros-args', '-p', f'path:={bag}', '-p', override]
    )
    assert proc.returncode == 2, proc.stdout + proc.stderr
    assert f"error: parameter '{name}'" in proc.stderr
    assert not bag.exists()


def test_writer_checks_the_path_and_leaves_nothing_when_it_cannot_create(tmp_path):
    with pytest.raises(RecordingError, match='exists already'):
        check_new_bag_path(tmp_path)
    with pytest.raises(RecordingError, match='empty'):
        check_new_bag_path('  ')
    with pytest.raises(RecordingError, match='compression'):
        BagWriter(tmp_path / 'x', compression='lz4')
    # a nested new path is created with its parents, and closes into a valid empty bag
    bag = tmp_path / 'a' / 'b' / 'run'
    writer = BagWriter(bag).create()
    writer.add_topic('/u_q_command', 'std_msgs/msg/Float64MultiArray')
    with pytest.raises(RecordingError, match='not in the Jazzy typestore'):
        writer.add_topic('/x', 'no_pkg/msg/Nothing')
    summary = writer.close()
    assert summary['messages'] == 0 and writer.close() == summary  # idempotent
    assert metadata(bag)['message_count'] == 0


# ---- the recorder executable against a live loop in this process --------------------------
class RecorderProcess:
    """``python -m nt_event_control.nodes.recorder`` on this test's DDS domain."""

    def __init__(self, workdir, bag, domain_id, *params):
        self.err_path = os.path.join(str(workdir), 'recorder.err')
        args = ['--ros-args', '-p', f'path:={bag}']
        for p in params:
            args += ['-p', p]
        env = dict(
            os.environ,
            PYTHONUNBUFFERED='1',
            ROS_LOG_DIR=str(workdir / 'ros_log'),
            ROS_DOMAIN_ID=str(domain_id),
        )
        with open(self.err_path, 'wb') as err:
            self.popen = subprocess.Popen(
                [sys.executable, '-m', 'nt_event_control.nodes.recorder'] + args,
                cwd=ROOT,
                env=env,
                stdout=err,
                stderr=subprocess.STDOUT,
                stdin=subprocess.DEVNULL,
            )

    def output(self):
        with open(self.err_path, errors='replace') as fh:
            return fh.read()

    def stop(self, sig, timeout=30.0):
        self.popen.send_signal(sig)
        try:
            return self.popen.wait(timeout=timeout)
        except subprocess.TimeoutExpired:
            self.popen.kill()
            self.popen.wait(timeout=10)
            raise


def wait_for(cond, what, timeout_s=30.0):
    end = time.monotonic() + timeout_s
    while not cond():
        if time.monotonic() > end:
            pytest.fail(f'timed out waiting for {what}')
        time.sleep(0.05)


def spin(ex, seconds):
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        ex.spin_once(timeout_sec=0.05)


# the loop's writers whose messages the recorder's counts are compared with
LOOP_WRITERS = ('/joint_states', '/disturbance_estimates', '/u_q_command', '/lockstep/decided')


def recorder_matched(plant, observer, controller):
    """Tell whether every loop publisher has matched the recorder (one reader more each)."""
    return (
        plant.pub_meas.get_subscription_count() >= 3  # observer, controller, recorder
        and observer.pub.get_subscription_count() >= 2  # controller, recorder
        and controller.pub_decided.get_subscription_count() >= 2  # plant, recorder
        and controller.pub_cmd.get_subscription_count() >= 3  # plant, counter, recorder
    )


def run_loop_with_recorder(tmp_path, stop_at_sample, sig, extra_publishers=None):
    """Start the recorder first, then the loop in this process; stop both; return the results."""
    bag = tmp_path / 'live'
    domain_id = private_domain()  # of its own: nothing left over from another test joins
    recorder = RecorderProcess(
        tmp_path,
        bag,
        domain_id,
        'topics:=["speed_ref:std_msgs/msg/Float64", "note"]',
        'diagnostics_period_s:=0.2',
    )
    try:
        wait_for(lambda: bag.is_dir() or recorder.popen.poll() is not None, 'the recorder')
        assert recorder.popen.poll() is None, recorder.output()
        ctx = rclpy.Context()
        # the loop's nodes report every 0.2 s: their statuses are in the bag (the drain after
        # the run spins them for 1 s)
        loop_args = ros_args(dict(SHORT, lockstep_reoffer_s=REOFFER_S)) + [
            '-p',
            'diagnostics_period_s:=0.2',
        ]
        rclpy.init(args=['test'] + loop_args, context=ctx, domain_id=domain_id)
        try:
            plant, observer, controller, counter_node, counter = build_nodes(context=ctx)
            nodes = [plant, observer, controller, counter_node]
            if extra_publishers:
                nodes.append(extra_publishers(ctx))
            wait_for(lambda: recorder_matched(plant, observer, controller), 'the recorder match')
            status = RecorderStatus(ctx)
            # and matched from the recorder's side too (discovery is not symmetric: a reliable
            # volatile reader does not see what was sent before it knew the writer)
            status.wait_for_publishers(LOOP_WRITERS)
            ex = make_executor(context=ctx)
            for n in nodes:
                ex.add_node(n)
            end = time.monotonic() + 240
            while not plant.finished and plant.k < stop_at_sample and time.monotonic() < end:
                ex.spin_once(timeout_sec=0.5)
            if plant.finished:
                spin(ex, 1.0)  # the last estimates, decisions and commands are taken
            # else stop here: the plant has just published sample k, and every command
            # decided before it has reached it (lockstep), so triggers == received now.
            # The loop's publishers stay until the recorder reports that it has what they sent
            # (on a busy machine it lags behind; nothing may be lost meanwhile).
            status.wait_for_counts(
                {
                    '/joint_states': plant.k + 1 + plant.reoffers,
                    '/u_q_command': controller.trigger_count,
                }
            )
            status.node.destroy_node()
            result = {
                'samples': plant.k + 1,
                'triggers': controller.trigger_count,
                'received': plant.commands_received,
                'finished': plant.finished,
                'reoffers': plant.reoffers,
                'estimates_again': observer.reoffers,
            }
            ex.shutdown()
            for n in nodes:
                n.destroy_node()
        finally:
            rclpy.try_shutdown(context=ctx)
        rc = recorder.stop(sig)
    finally:
        if recorder.popen.poll() is None:
            recorder.popen.kill()
    result.update(rc=rc, output=recorder.output(), bag=str(bag))
    return result


class RecorderStatus:
    """The recorder's /diagnostics status, seen from this process on its own executor."""

    def __init__(self, ctx):
        from diagnostic_msgs.msg import DiagnosticArray

        self.node = rclpy.create_node('status_listener', context=ctx)
        self.values = {}
        self.node.create_subscription(DiagnosticArray, '/diagnostics', self._on_array, 10)
        self.ex = make_executor(context=ctx)
        self.ex.add_node(self.node)

    def _on_array(self, msg):
        for s in msg.status:
            if s.name == 'recorder: recording':
                self.values = {kv.key: kv.value for kv in s.values}

    def wait_for_publishers(self, topics, timeout_s=60.0):
        def done():
            return all(int(self.values.get(f'publishers on {t}', 0)) >= 1 for t in topics)

        end = time.monotonic() + timeout_s
        while not done() and time.monotonic() < end:
            self.ex.spin_once(timeout_sec=0.1)
        seen = {t: self.values.get(f'publishers on {t}') for t in topics}
        assert done(), f'the recorder has not matched the writers of {topics}: {seen}'

    def wait_for_counts(self, expected, timeout_s=180.0):
        def done():
            return all(self.values.get(f'messages on {t}') == str(n) for t, n in expected.items())

        end = time.monotonic() + timeout_s
        while not done() and time.monotonic() < end:
            self.ex.spin_once(timeout_sec=0.1)
        self.ex.shutdown()
        seen = {t: self.values.get(f'messages on {t}') for t in expected}
        lost = {t: self.values.get(f'lost in transport on {t}') for t in expected}
        assert done(), f'the recorder reports {seen} (lost in transport {lost}); sent {expected}'


def extra_topic_publishers(ctx):
    """Publish on the two extra topics: one given with its type, one to be discovered."""
    from std_msgs.msg import Float64
    from std_msgs.msg import String

    node = rclpy.create_node('extras', context=ctx)
    speed = node.create_publisher(Float64, 'speed_ref', 10)
    note = node.create_publisher(String, 'note', 10)
    state = {'n': 0}

    def tick():
        state['n'] += 1
        speed.publish(Float64(data=1500.0))
        note.publish(String(data=f"note {state['n']}"))

    node.create_timer(0.2, tick)
    return node


def test_recorder_started_before_the_loop_records_all_of_it_and_closes_on_sigint(tmp_path):
    r = run_loop_with_recorder(
        tmp_path, stop_at_sample=10**9, sig=signal.SIGINT, extra_publishers=extra_topic_publishers
    )
    assert r['finished'] and r['samples'] == 6001
    print(f"\nre-offers in the loop: plant {r['reoffers']}, observer {r['estimates_again']}")
    assert r['rc'] == 0, r['output']
    assert 'recorder summary:' in r['output'] and 'Traceback' not in r['output']
    # what DDS reported lost (the loop's own topics have none: their counts are equal); a topic
    # whose writers keep only their last 10 (/clock, /diagnostics) can lose on a loaded host
    print(re.search(r'lost_in_transport=.*', r['output']).group(0))
    decoded = read_bag(r['bag'])
    counts = check_bag_is_complete(r['bag'], decoded)
    assert len(decoded['/u_q_command']) == r['triggers'] == r['received']
    assert_stamps_in_order_repeats_counted(decoded['/joint_states'], r['samples'], r['reoffers'])
    assert_stamps_in_order_repeats_counted(
        decoded['/disturbance_estimates'], r['samples'], r['estimates_again']
    )
    # a figure's trace has every sample once, whatever was re-offered
    from nt_event_control.plot_bag import load_trace

    trace, _ = load_trace(r['bag'])
    assert len(trace.t) == r['samples'] and trace.meta['reoffered_samples'] == r['reoffers']
    assert int(trace.fired.sum()) == r['triggers']
    # the typed extra topic from the start, the untyped one once it was seen in the graph
    assert counts['/speed_ref'] >= 1 and all(m.data == 1500.0 for _, _, m in decoded['/speed_ref'])
    assert counts['/note'] >= 1 and decoded['/note'][0][2].data.startswith('note ')
    # the recorder's own status is in /diagnostics (and so in the bag)
    names = {s.name for _, _, m in decoded['/diagnostics'] for s in m.status}
    assert {
        'recorder: recording',
        'plant: drive',
        'observer: estimates',
        'controller: control',
    } <= names


def test_loop_stopping_mid_run_leaves_a_valid_bag_closed_on_sigterm(tmp_path):
    r = run_loop_with_recorder(tmp_path, stop_at_sample=2500, sig=signal.SIGTERM)
    assert not r['finished'] and 2500 <= r['samples'] < 6001
    assert r['rc'] == 0, r['output']
    decoded = read_bag(r['bag'])
    check_bag_is_complete(r['bag'], decoded)
    assert len(decoded['/u_q_command']) == r['triggers'] == r['received']
    assert_stamps_in_order_repeats_counted(decoded['/joint_states'], r['samples'], r['reoffers'])


# ---- a figure from a recording ----------------------------------------------------------------
def test_figures_from_a_recording_by_the_documented_command(recorded_main_job, tmp_path):
    s = recorded_main_job['summary']
    out = tmp_path / 'fig'
    proc = run_cli('nt_event_control.plot_bag', [recorded_main_job['bag'], '--out', str(out)])
    assert proc.returncode == 0, proc.stdout + proc.stderr
    result = json.loads(proc.stdout.strip().splitlines()[-1])
    assert result['samples'] == s['samples']  # a re-offered sample is drawn once
    assert result['reoffered_samples'] == s['reoffers']['plant']
    assert result['triggers'] == result['commands'] == s['triggers']
    names = sorted(os.path.basename(p) for p in result['figures'])
    assert names == ['bag_iq.png', 'bag_speed.png', 'bag_triggers.png', 'bag_uq.png']
    for p in result['figures']:
        with open(p, 'rb') as fh:
            assert fh.read(8) == b'\x89PNG\r\n\x1a\n'


def test_trace_from_a_recording_holds_what_the_loop_did(recorded_main_job):
    from nt_event_control.plot_bag import load_trace

    trace, _ = load_trace(recorded_main_job['bag'])
    decoded = recorded_main_job['decoded']
    samples = {}  # a re-offered sample once: the stamp decides
    for _, _, m in decoded['/joint_states']:
        samples.setdefault(stamp_to_ns(m.header.stamp), m.velocity[0])
    speeds = list(samples.values())
    assert trace.meta['reoffered_samples'] == recorded_main_job['summary']['reoffers']['plant']
    assert list(trace.signals['speed_rpm']) == pytest.approx(
        [v * 30 / 3.141592653589793 for v in speeds]
    )
    commands = [m.data[0] for _, _, m in decoded['/u_q_command']]
    assert list(trace.u[trace.fired]) == commands  # the held u_q changes exactly at triggers
    assert trace.t[1] == pytest.approx(1 / 20000.0)
    # the reference from the controller's state topic: the 500 -> 1500 rpm step at 50 ms, held
    # between two states (every 20 samples), so it shows at sample 1000 exactly
    ref = trace.signals['speed_ref_rpm']
    assert list(ref[:1000]) == pytest.approx([500.0] * 1000)
    assert list(ref[1000:]) == pytest.approx([1500.0] * (len(ref) - 1000))


def test_plot_bag_names_what_is_wrong(tmp_path):
    proc = run_cli('nt_event_control.plot_bag', [str(tmp_path / 'nothing')])
    assert proc.returncode == 2
    assert proc.stderr.startswith('error: ') and 'not a readable rosbag2 folder' in proc.stderr
    empty = tmp_path / 'empty'
    BagWriter(empty).create().close()
    proc = run_cli('nt_event_control.plot_bag', [str(empty)])
    assert proc.returncode == 2 and 'has no joint_states topic' in proc.stderr


def test_writer_keeps_a_bounded_buffer_not_the_messages(tmp_path):
    import tracemalloc

    from rclpy.serialization import serialize_message
    from sensor_msgs.msg import JointState

    msg = JointState(name=['motor', 'motor_u_q'], position=[0.0, 0.0], velocity=[1.0, 0.0])
    msg.effort = [2.0, 3.0]
    data = serialize_message(msg)
    writer = BagWriter(tmp_path / 'run').create()
    handle = writer.add_topic('/joint_states', 'sensor_msgs/msg/JointState')
    t = 1_700_000_000_000_000_000
    for k in range(20_000):  # past the first chunks
        writer.write(handle, t + k, data)
    tracemalloc.start()
    try:
        before = tracemalloc.take_snapshot()
        for k in range(20_000, 220_000):  # 200,000 messages more, about 25 MB of them
            writer.write(handle, t + k, data)
        after = tracemalloc.take_snapshot()
    finally:
        tracemalloc.stop()
    growth = sum(s.size_diff for s in after.compare_to(before, 'filename'))
    assert len(data) * 200_000 > 20e6
    assert growth < 4 * 2**20, f'{growth} bytes more after 200,000 messages'
    assert writer.close()['messages_per_topic'] == {'/joint_states': 220_000}


def test_recorder_status_goes_stale_ok_error_with_its_counts(tmp_path, monkeypatch):
    from nt_event_control.nodes.diagnostics import Level
    from nt_event_control.nodes.recorder import RecorderNode
    from sensor_msgs.msg import JointState

    def status_of(recorder):
        s = recorder.diagnostics.publish()
        return Level(s.level[0]), s.message, {kv.key: kv.value for kv in s.values}

    def spin_until(ex, cond):
        end = time.monotonic() + 10
        while not cond() and time.monotonic() < end:
            ex.spin_once(timeout_sec=0.05)
        assert cond()

    ctx = rclpy.Context()
    rclpy.init(args=['test'], context=ctx)
    try:
        recorder = RecorderNode(path=tmp_path / 'run', context=ctx)
        node = rclpy.create_node('source', context=ctx)
        pub = node.create_publisher(JointState, 'joint_states', 1000)
        ex = make_executor(context=ctx)
        ex.add_node(recorder)
        ex.add_node(node)
        level, message, values = status_of(recorder)
        assert level == Level.STALE and message.startswith('no message yet')
        wait_for(lambda: pub.get_subscription_count() >= 1, 'the recorder match')
        spin_until(ex, lambda: recorder._subs['/joint_states'].get_publisher_count() >= 1)
        pub.publish(JointState(name=['motor']))
        spin_until(ex, lambda: recorder.bag.message_counts()['/joint_states'] == 1)
        level, message, values = status_of(recorder)
        assert level == Level.OK and values['messages on /joint_states'] == '1'
        assert values['publishers on /joint_states'] == '1'
        assert values['publishers on /u_q_command'] == '0'
        assert values['lost in transport on /joint_states'] == '0'
        assert values['path'] == str(tmp_path / 'run')

        def disk_full(*args):
            raise OSError(28, 'No space left on device')

        monkeypatch.setattr(recorder.bag._writer, 'write', disk_full)
        for _ in range(3):
            pub.publish(JointState(name=['motor']))
        spin_until(ex, lambda: recorder.dropped == 3)
        level, message, values = status_of(recorder)
        assert level == Level.ERROR and 'No space left on device' in message
        assert values['dropped after a write error'] == '3'
        assert recorder.on_exit() == 1  # the bag is closed as it stands, the exit says it failed
        info = metadata(str(tmp_path / 'run'))
        counts = {
            t['topic_metadata']['name']: t['message_count']
            for t in info['topics_with_message_count']
        }
        assert counts['/joint_states'] == 1  # what was written before the failure is in the bag
        ex.shutdown()
        recorder.destroy_node()
        node.destroy_node()
    finally:
        rclpy.shutdown(context=ctx)
