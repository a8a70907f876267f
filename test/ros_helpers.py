# SPDX-FileCopyrightText: 2026 nt_event_control maintainers
# SPDX-License-Identifier: Apache-2.0

"""In-process rclpy helpers for the node tests (no launch_testing)."""

import gc
import os
import sys

from conftest import CONFIG
from nt_event_control.core.params import SHARED
from nt_event_control.core.params import specs_for
from nt_event_control.nodes.history import RECORD_ALL_ARGS
import rclpy


PMSM_YAML = os.path.join(CONFIG, 'pmsm.yaml')
# ROS_DOMAIN_ID: set by conftest (domains.py)
os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
# Fast DDS over UDP on 127.0.0.1 only, no shared memory (doc/faults_and_safety.md, "A stalled
# writer")
UDP_ONLY_PROFILE = os.path.join(CONFIG, 'fastdds_udp_localhost.xml')


def udp_only_env(env: dict) -> dict:
    """
    Return ``env`` for a process of the loop without Fast DDS's shared-memory transport.

    Under LOCALHOST rmw_fastrtps (Jazzy) adds shared memory itself and ignores
    FASTDDS_BUILTIN_TRANSPORTS, so the range is SYSTEM_DEFAULT and the profile gives the reach of
    LOCALHOST over UDP.  A peer of a process killed or frozen in a test then never pushes into its
    shared-memory port: such a push held the publishing process 1-3 s (GIL held).
    """
    return dict(
        env,
        ROS_AUTOMATIC_DISCOVERY_RANGE='SYSTEM_DEFAULT',
        FASTRTPS_DEFAULT_PROFILES_FILE=UDP_ONLY_PROFILE,
    )


def uses_shared_memory(pid: int) -> bool:
    """Return whether process ``pid`` has a Fast DDS shared-memory segment or port mapped."""
    with open(f'/proc/{pid}/maps') as fh:
        return any('/dev/shm/fastrtps' in line for line in fh)


# A short scenario with both events of Sec. 6: reference step at 50 ms, load step at 150 ms.
SHORT = {
    'duration_s': 0.3,
    'reference_times_s': [0.0, 0.05],
    'reference_speed_rpm': [500.0, 1500.0],
    'load_times_s': [0.0, 0.15],
    'load_torque_nm': [0.0, 0.5],
}


def ros_args(overrides=None, params_file=PMSM_YAML):
    """
    Return --ros-args with overrides.

    A node-specific entry of the params file outranks a global ``-p name:=v``, so parameters of
    a node's section are overridden as ``-p node:name:=v``.
    """
    specs = specs_for('pmsm')
    # the tests read the plant's record and the controller's decisions: keep the whole (finite)
    # run; test_memory_bounds.py checks the bounded default
    args = ['--ros-args', '--params-file', params_file] + list(RECORD_ALL_ARGS)
    for name, value in (overrides or {}).items():
        section = specs[name].section if name in specs else SHARED
        if isinstance(value, list):
            text = '[' + ','.join(repr(float(v)) for v in value) + ']'
        elif isinstance(value, str):
            text = value
        else:
            text = repr(value)
        prefix = '' if section == SHARED else f'{section}:'
        args += ['-p', f'{prefix}{name}:={text}']
    return args


def destroy_nodes_of(context) -> int:
    """
    Destroy every node of ``context`` still alive in this process; return how many.

    Its executors are shut down first: an executor holds every entity it waits on "in use" (the
    EventsExecutor in C++, the Python executors in the generator of their last wait), and rclpy
    defers the destruction of an entity in use, so a node destroyed under a live executor kept
    its writers in the graph.
    """
    from rclpy.node import Node

    nodes = [o for o in gc.get_objects() if isinstance(o, Node) and o.context is context]
    # each node knows its executor (rclpy's EventsExecutor is a C++ object the garbage collector
    # does not track: found through its nodes)
    executors = {}
    for node in nodes:
        try:
            ex = node.executor
        except Exception:  # noqa: B902 - a node half torn down: no executor to find
            ex = None
        if ex is not None:
            executors[id(ex)] = ex
    for ex in executors.values():
        try:
            ex.shutdown(timeout_sec=0)
        except Exception:  # noqa: B902 - half torn down already: nothing more to release
            pass
    for node in nodes:
        try:
            node.destroy_node()
        except Exception:  # noqa: B902 - a node half torn down already: nothing more to free
            pass
        # rclpy's LifecycleNode.destroy_node leaves its state machine, which holds the rcl node
        # (and its lifecycle services): the node stays in the graph until the Python object is
        # freed, and a node in a reference cycle through rclpy's C++ callbacks never is
        machine = getattr(node, '_state_machine', None)
        if machine is not None:
            try:
                machine.destroy_when_not_in_use()
            except Exception:  # noqa: B902 - destroyed already
                pass
    return len(nodes)


def free_shut_down_contexts() -> int:
    """
    Destroy every rclpy Context of this process already shut down, its nodes first.

    A shut-down context whose Python object is still referenced (by a failed test's traceback,
    which pytest keeps for its report, by a reference cycle, by a test's local variable until the
    test returns) keeps its DDS participant, and with it its writers and readers, in the domain:
    a later test on the same domain id meets them as second writers or as a graph not its own,
    and its discovery traffic slows that test's participants.  Run after each test (conftest).
    Return how many were destroyed.
    """
    rclpy_context = sys.modules.get('rclpy.context')
    if rclpy_context is None:
        return 0
    from rclpy._rclpy_pybind11 import InvalidHandle

    from rclpy.utilities import get_default_context

    default = get_default_context()
    freed = 0
    for ctx in [o for o in gc.get_objects() if isinstance(o, rclpy_context.Context)]:
        if ctx is default or ctx.handle is None:
            continue  # rclpy's global one (rclpy.init() may come again), or never initialised
        try:
            if ctx.ok():
                continue  # in use (a module's fixture, say)
        except InvalidHandle:
            continue  # destroyed already
        destroy_nodes_of(ctx)
        ctx.destroy()
        freed += 1
    return freed


class RosContext:
    """
    A private rclpy Context initialised with the given --ros-args; use as a context manager.

    ``domain_id``: None for the test process's ROS_DOMAIN_ID (shared with the other tests of
    this xdist worker); a test that asserts what the whole graph holds (no publisher of a topic,
    say) takes one of its own (``domains.private()``): a process another test killed stays in
    the graph until its DDS participant's lease runs out.
    """

    def __init__(self, overrides=None, params_file=PMSM_YAML, domain_id=None):
        self.args = ros_args(overrides, params_file)
        self.domain_id = domain_id

    def __enter__(self):
        # nodes of an earlier test that are garbage now (a node is in reference cycles) go with
        # their participant before this one joins the domain: alive, each of their u_q_command,
        # joint_states or disturbance_estimates writers is a second writer (doc/one_writer.md)
        gc.collect()
        self.context = rclpy.Context()
        kw = {} if self.domain_id is None else {'domain_id': self.domain_id}
        rclpy.init(args=['test'] + self.args, context=self.context, **kw)
        return self.context

    def __exit__(self, exc_type, *exc):
        # every node of the context goes, the test's own and any it left: a node still alive
        # (held by a failed test's traceback, which pytest keeps for its report, or by a
        # reference cycle) keeps the context's participant and its writers in the domain, where
        # the tests after it meet them as second writers or as a graph that is not theirs
        destroy_nodes_of(self.context)
        rclpy.try_shutdown(context=self.context)
        # the participant goes with the context (free_shut_down_contexts, after the test):
        # lingering ones count against Fast DDS's 32 participants per host and domain under
        # LOCALHOST discovery (startup_helpers.free_participants)
        gc.collect()
        return False
