# SPDX-FileCopyrightText: 2026 nt_event_control maintainers
# SPDX-License-Identifier: Apache-2.0

"""
Nothing a node keeps per sample or per command grows beyond its bound (``record_samples``).

The three nodes run in lockstep in this process for more samples than the bound, with m = 0
(every sample fires, so the per-command containers fill as fast as the per-sample ones).  The
containers must hold exactly the bound, the newest entries, while the counters count the run.
The paced plant's per-sample latency statistics (nodes/latency.py) keep a fixed window and fixed
histograms: a paced run of more samples than its window leaves their sizes unchanged.
"""

from nt_event_control.histogram import LogHistogram
from nt_event_control.nodes.controller_node import ControllerNode
from nt_event_control.nodes.history import RECORD_PARAMETER
from nt_event_control.nodes.latency import DecisionLatency
from nt_event_control.nodes.observer_node import ObserverNode
from nt_event_control.nodes.parameters import StartupError
from nt_event_control.nodes.plant_node import PlantNode
from nt_event_control.nodes.sim_main import build_nodes
from nt_event_control.nodes.sim_main import CommandCounter
from nt_event_control.nodes.sim_main import run_lockstep
import pytest
import rclpy
from ros_helpers import ros_args


SCENARIO = {'duration_s': 0.02, 'm': 0.0}  # 401 samples at 20 kHz, every one fires
SAMPLES = 401


def latency_sizes(t: DecisionLatency) -> tuple:
    return (t.window, len(t._k), len(t._origin), len(t._seq), len(t.run), len(t.period))


FRESH_SIZES = latency_sizes(DecisionLatency())


def run(record):
    """Run the loop with record_samples = record on plant and controller (None: the default)."""
    extra = []
    if record is not None:  # given after ros_args' whole-run setting: the last -p wins
        extra = ['-p', f'plant:{RECORD_PARAMETER}:={record}']
        extra += ['-p', f'controller:{RECORD_PARAMETER}:={record}']
    else:
        args = ros_args(SCENARIO)
        i = args.index(f'plant:{RECORD_PARAMETER}:=-1')  # drop the tests' whole-run setting
        start, end = i - 1, i + 3  # the two '-p', value pairs
        del args[start:end]
    ctx = rclpy.Context()
    rclpy.init(args=['test'] + (ros_args(SCENARIO) + extra if extra else args), context=ctx)
    try:
        plant = PlantNode(context=ctx)
        observer = ObserverNode(context=ctx)
        controller = ControllerNode(context=ctx)
        counter_node = rclpy.create_node('counter', context=ctx)
        counter = CommandCounter(counter_node)
        nodes = [plant, observer, controller, counter_node]
        run_lockstep(
            plant, nodes, timeout_s=240, settled=lambda: counter.count >= controller.trigger_count
        )
        out = {
            'samples': plant.k + 1,
            'record_samples': (plant.record_samples, controller.record_samples),
            'record': {k: list(v) for k, v in plant.record.items()},
            'command_log': list(plant.command_log),
            'safe_log_maxlen': getattr(plant.safe_log, 'maxlen', 'unbounded'),
            'latency_sizes': latency_sizes(plant.latency),
            'decisions': list(controller.decisions),
            'triggers': controller.trigger_count,
            'commands_total': controller.counters()['commands_total'],
            'received': plant.commands_received,
            'counter': counter.count,
        }
        for n in nodes:
            n.destroy_node()
        return out
    finally:
        rclpy.try_shutdown(context=ctx)


def test_per_sample_and_per_command_containers_stay_within_the_bound():
    bound = 50
    r = run(bound)
    assert r['record_samples'] == (bound, bound)
    assert r['samples'] == SAMPLES > bound
    # every sample fired: far more commands than the bound, all counted
    assert r['triggers'] == r['commands_total'] == r['received'] == r['counter'] == SAMPLES
    assert len(r['decisions']) == bound
    assert [k for k, _ in r['decisions']] == list(range(SAMPLES - bound, SAMPLES))  # the newest
    assert len(r['command_log']) == bound
    for name, values in r['record'].items():
        assert len(values) == bound, name
    assert r['safe_log_maxlen'] == bound
    assert r['latency_sizes'] == FRESH_SIZES


def test_default_keeps_nothing_per_sample():
    r = run(None)
    assert r['record_samples'] == (0, 0)
    assert r['samples'] == SAMPLES
    assert r['triggers'] == r['commands_total'] == r['received'] == r['counter'] == SAMPLES
    assert r['decisions'] == [] and r['command_log'] == []
    assert all(v == [] for v in r['record'].values())
    assert r['safe_log_maxlen'] == 0


@pytest.mark.parametrize('node_cls', [PlantNode, ControllerNode])
def test_bad_record_samples_names_the_parameter(node_cls):
    name = node_cls.__name__.replace('Node', '').lower()
    ctx = rclpy.Context()
    rclpy.init(
        args=['test'] + ros_args(SCENARIO) + ['-p', f'{name}:{RECORD_PARAMETER}:=-2'], context=ctx
    )
    try:
        with pytest.raises(StartupError, match=f"parameter '{RECORD_PARAMETER}'"):
            node_cls(context=ctx)
    finally:
        rclpy.try_shutdown(context=ctx)


def test_paced_latency_statistics_stay_fixed_beyond_their_window():
    window = 64  # far fewer than the run's samples: the ring wraps 15 times
    ctx = rclpy.Context()
    paced = dict(SCENARIO, duration_s=0.05, time_mode='paced', real_time_factor=0.05)
    rclpy.init(args=['test'] + ros_args(paced), context=ctx)
    try:
        plant, observer, controller, counter_node, counter = build_nodes(context=ctx)
        plant.latency = DecisionLatency(window=window)  # before the loop starts (nothing spun)
        hist_bins = len(plant.lag)
        nodes = [plant, observer, controller, counter_node]
        run_lockstep(
            plant,
            nodes,
            timeout_s=240,
            settled=lambda: (
                plant.decided_k >= plant.k and counter.count >= controller.trigger_count
            ),
        )
        t = plant.latency
        assert t.offered == plant.k + 1 == 1001 > 15 * window
        assert (len(t._k), len(t._origin), len(t._seq)) == (window,) * 3
        assert len(t.run) == len(t.period) == len(LogHistogram()) and len(plant.lag) == hist_bins
        assert t.run.count == t.decided and t.decided + t.undecided == t.offered
        assert plant.lag.count == t.decided + t.unmatched  # one lag per decision received
        for n in nodes:
            n.destroy_node()
    finally:
        rclpy.try_shutdown(context=ctx)
