# SPDX-FileCopyrightText: 2026 nt_event_control maintainers
# SPDX-License-Identifier: Apache-2.0

"""
What a node keeps per sample or per command, bounded by ``record_samples``.

A node deployed on a motor runs for days: nothing it keeps per sample (the plant's record, the
controller's decisions) or per command may grow without bound.  The node-only parameter
``record_samples`` (plant and controller, read at start) says how much is kept in memory:

* ``0`` (the default): nothing; the nodes' counters and summaries do not need it;
* ``N > 0``: the last N entries, in fixed-size rings (``collections.deque(maxlen=N)``);
* ``-1``: the whole run, in plain lists, for in-process users of a finite run only: the main job
  (``sim``, which draws its figures from the plant's record) and the tests.

Statistics over a run that never ends (the paced plant's and the bridge's decision latency and
controller lag) are kept in fixed-size histograms and a fixed window instead (:mod:`.latency`).
"""

from __future__ import annotations

from collections import deque

from rcl_interfaces.msg import IntegerRange
from rcl_interfaces.msg import ParameterDescriptor
from rcl_interfaces.msg import ParameterType

from .parameters import declare_node_parameter


RECORD_PARAMETER = 'record_samples'
RECORD_ALL = -1
MAX_RECORD = 100_000_000  # entries; a ring this long is ~3 GB: the range's upper end
DEFAULT_RECORD = 0
# -p arguments that make plant and controller keep the whole run (the main job, tests, benches);
# per node, so that the observer does not warn about a parameter it does not have
RECORD_ALL_ARGS = (
    '-p',
    f'plant:{RECORD_PARAMETER}:={RECORD_ALL}',
    '-p',
    f'controller:{RECORD_PARAMETER}:={RECORD_ALL}',
)


def declare_record(node) -> int:
    """Declare ``record_samples`` (read at start) on ``node`` and return it."""
    descriptor = ParameterDescriptor(
        name=RECORD_PARAMETER,
        type=ParameterType.PARAMETER_INTEGER,
        description='per-sample / per-command records kept in memory: 0 none, N the last N '
        f'(a ring), {RECORD_ALL} the whole run (in-process jobs of a finite run only) '
        '[entries] (read at start)',
        read_only=True,
        integer_range=[IntegerRange(from_value=RECORD_ALL, to_value=MAX_RECORD, step=1)],
    )
    rule = f'must be an integer within [{RECORD_ALL}, {MAX_RECORD}] entries ({RECORD_ALL}: all)'
    return declare_node_parameter(node, descriptor, DEFAULT_RECORD, rule)


def history(limit: int):
    """Return an empty container for ``limit`` (see the module): a list for -1, else a ring."""
    if limit == RECORD_ALL:
        return []
    return deque(maxlen=max(0, int(limit)))
