# SPDX-FileCopyrightText: 2026 nt_event_control maintainers
# SPDX-License-Identifier: Apache-2.0

"""
Start-ups of the lockstep loop, one after another, for the start-up stress test.

Every node of a start-up has its own rclpy Context, i.e. its own DDS participant, so the nodes
discover each other as separate processes do (within one participant Fast DDS matches endpoints
at once, and no start-up race could show).  Each start-up runs in its own namespace, so that it
never matches the endpoints of the one before.

Run as a script, this module is a plant process that serves many start-ups (one new participant
each) on commands read from stdin: ``start NS KIND`` -> ``done NS K COMMANDS TRIGGERS``.
"""

import gc
import math
import os
import sys
import tempfile
import time


HERE = os.path.dirname(os.path.abspath(__file__))
if HERE not in sys.path:
    sys.path.insert(0, HERE)

from nt_event_control.nodes.controller_node import ControllerNode  # noqa: E402
from nt_event_control.nodes.observer_node import ObserverNode  # noqa: E402
from nt_event_control.nodes.plant_node import PlantNode  # noqa: E402
import rclpy  # noqa: E402
from rclpy.executors import SingleThreadedExecutor  # noqa: E402
from ros_helpers import ros_args  # noqa: E402


FS = 20000.0
LAST_SAMPLE = 100  # a start-up succeeds when sample 100 is decided
# 101 samples: the project plant finishes when sample 100 is decided
LOOP = {'duration_s': LAST_SAMPLE / FS}
# A long liveliness lease: a process starved for 0.5 s on a loaded machine would otherwise count
# as a lost controller and switch the drive off, which is another test's subject
# (test_faults_plant.py).  A file, because `-p plant:...` names only a plant in the root
# namespace.
LEASE_YAML = os.path.join(tempfile.mkdtemp(prefix='nt_startup_'), 'lease.yaml')
with open(LEASE_YAML, 'w') as f:
    f.write('/**/plant:\n  ros__parameters:\n    command_lease_s: 3600.0\n')
    # the comparison with the offline simulator reads the whole (finite) record of a namespaced
    # plant and controller (nodes/history.py: nothing is kept by default)
    f.write('    record_samples: -1\n')
    f.write('/**/controller:\n  ros__parameters:\n    record_samples: -1\n')
GUARD_S = 60.0  # a hang guard only: a start-up that got going takes well under a second


def free_participants():
    """
    Free the DDS participants of destroyed nodes now, not at the next cyclic collection.

    A destroyed rclpy node stays in reference cycles (its callbacks are bound methods), and its
    participant lives until the garbage collector frees them.  Those that linger count against
    the 32 participants per host and domain that Fast DDS discovers with
    ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST (doc/ros_interface.md): start-ups made
    after them got participant IDs above 31, their observer and controller never discovered
    each other, and the loop stalled at sample 0 (12 of 57 start-ups once).
    """
    gc.collect()


def node_args(ns):
    """Return the rclpy arguments of a loop node in namespace ``ns``."""
    return ['startup'] + ros_args(LOOP) + ['--params-file', LEASE_YAML, '-r', f'__ns:={ns}']


def make_plant(kind, ctx):
    """Return the plant of a start-up: the project's (``project``) or the README-only one."""
    if kind == 'project':
        return PlantNode(context=ctx)
    from test_ros_plant_swap import StandInMotor

    return StandInMotor(ctx, n_samples=LAST_SAMPLE + 1, speed0_rad_s=500 * math.pi / 30)


def plant_reached(plant) -> int:
    """Return the last sample the plant saw decided (LAST_SAMPLE once it finished)."""
    if plant.finished:
        return LAST_SAMPLE
    return plant.k - 1 if plant.k else -1


def plant_commands(plant) -> tuple:
    """Return (commands received, triggers the controller reported) of either plant."""
    if isinstance(plant, PlantNode):
        return plant.commands_received, plant.decided_triggers
    return plant.received, plant.decided[1]


class Startup:
    """
    One start-up in namespace ``ns``: contexts and nodes made in ``order``, ``delay_s`` apart.

    ``order`` lists the roles made here (``plant``, ``observer``, ``controller``); a plant in
    another process is not among them.  ``ex``: an executor shared with other start-ups that
    run at the same time (their own one otherwise).  ``extra_args``: more ``--ros-args`` words.
    """

    def __init__(self, ns, order, plant_kind='project', delay_s=0.0, ex=None, extra_args=()):
        self.ns = ns
        self.contexts, self.nodes = [], {}
        self.ex, self._own_ex = ex, ex is None
        for role in order:
            ctx = rclpy.Context()
            rclpy.init(args=node_args(ns) + list(extra_args), context=ctx)
            self.contexts.append(ctx)
            if self.ex is None:
                self.ex = SingleThreadedExecutor(context=ctx)
            if role == 'plant':
                node = make_plant(plant_kind, ctx)
            elif role == 'observer':
                node = ObserverNode(context=ctx)
            else:
                node = ControllerNode(context=ctx)
            self.nodes[role] = node
            self.ex.add_node(node)
            self.spin_for(delay_s)

    def spin_for(self, seconds):
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            self.ex.spin_once(timeout_sec=0.005)

    def spin_until(self, cond, guard_s=GUARD_S):
        end = time.monotonic() + guard_s
        while not cond() and time.monotonic() < end:
            self.ex.spin_once(timeout_sec=0.01)
        return cond()

    def close(self):
        if self._own_ex:
            self.ex.shutdown()
        for node in self.nodes.values():
            if not self._own_ex:
                self.ex.remove_node(node)
            node.destroy_node()
        for ctx in self.contexts:
            rclpy.shutdown(context=ctx)
        free_participants()


def child_main() -> int:
    """
    Serve start-ups as the plant process, a batch at a time, one new participant per plant.

    ``start GUARD_S NS KIND [NS KIND ...]`` starts the plants together; one ``done NS K
    COMMANDS TRIGGERS REOFFERS`` line per plant follows when all finished (or at the guard).
    """
    print('ready', flush=True)
    runner = rclpy.Context()
    rclpy.init(args=['plant_process'], context=runner)
    ex = SingleThreadedExecutor(context=runner)
    for line in sys.stdin:
        words = line.split()
        if not words or words[0] != 'start':
            break
        guard_s, pairs = float(words[1]), list(zip(words[2::2], words[3::2]))
        batch = [Startup(ns, ['plant'], kind, ex=ex) for ns, kind in pairs]
        plants = [b.nodes['plant'] for b in batch]

        def done():
            # the last decision's commands may still be in flight when the plant finishes
            return all(p.finished and plant_commands(p)[0] >= plant_commands(p)[1] for p in plants)

        end = time.monotonic() + guard_s
        while not done() and time.monotonic() < end:
            ex.spin_once(timeout_sec=0.01)
        for b, p in zip(batch, plants):
            received, triggers = plant_commands(p)
            print(f'done {b.ns} {plant_reached(p)} {received} {triggers} {p.reoffers}', flush=True)
            b.close()
    ex.shutdown()
    rclpy.shutdown(context=runner)
    return 0


if __name__ == '__main__':
    raise SystemExit(child_main())
