# SPDX-FileCopyrightText: 2026 nt_event_control maintainers
# SPDX-License-Identifier: Apache-2.0

"""
DDS domain ids of the tests, split between the pytest-xdist workers.

The tests keep their DDS traffic apart by domain id, in three ranges:

* ``SESSION`` (1-99): ``ROS_DOMAIN_ID`` of the test process, inherited by every node, console
  script and simulated board it starts without choosing a domain;
* ``INSTALLED`` (100-200): the installed-process test (``test_installed_processes.py``);
* ``PRIVATE`` (201-232): a domain of its own for a test that must not meet anything left over
  from another (``fault_helpers.Domain``, the recorder tests).  232 is the highest id for which
  Fast DDS's port mapping (7400 + 250 * id + offsets) stays below 65536.

``scripts/run_tests.sh`` runs the traced pass on two pytest-xdist workers: each worker takes its
own slice of every range, so two tests running at the same time never share a domain, and each
worker hands out its private domains in turn (from a random start), so consecutive tests of one
worker do not share one either until the slice is used up.
"""

import os
import random


SESSION = (1, 99)
INSTALLED = (100, 200)
PRIVATE = (201, 232)


def worker() -> tuple:
    """Return (index, count) of this pytest-xdist worker; (0, 1) when not under xdist."""
    name = os.environ.get('PYTEST_XDIST_WORKER', '')  # 'gw0', 'gw1', ...
    count = int(os.environ.get('PYTEST_XDIST_WORKER_COUNT', '1'))
    if not name.startswith('gw') or count < 1:
        return 0, 1
    return int(name[2:]), count


def share(bounds: tuple) -> range:
    """Return this worker's slice of the inclusive domain id range ``bounds``."""
    lo, hi = bounds
    index, count = worker()
    size = (hi - lo + 1) // count
    if size < 1:
        raise RuntimeError(f'{count} xdist workers: more than the {hi - lo + 1} ids {lo}-{hi}')
    return range(lo + index * size, lo + (index + 1) * size)


class Turns:
    """The ids of one range in turn, from a random start (a process's own sequence)."""

    def __init__(self, bounds: tuple):
        self.ids = share(bounds)
        self.next_index = random.randrange(len(self.ids))

    def __call__(self) -> int:
        domain_id = self.ids[self.next_index % len(self.ids)]
        self.next_index += 1
        return domain_id


private = Turns(PRIVATE)
installed = Turns(INSTALLED)


def set_session_domain() -> None:
    """
    Set ``ROS_DOMAIN_ID`` of this test process, keeping the caller's when not under xdist.

    Under xdist an inherited ``ROS_DOMAIN_ID`` would be shared by the workers, so each worker
    takes one of its own slice.
    """
    ids = share(SESSION)
    if worker()[1] > 1 or 'ROS_DOMAIN_ID' not in os.environ:
        os.environ['ROS_DOMAIN_ID'] = str(random.choice(ids))
