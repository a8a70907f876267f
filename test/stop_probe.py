# SPDX-FileCopyrightText: 2026 nt_event_control maintainers
# SPDX-License-Identifier: Apache-2.0

"""
A node run by ``runner.run_node`` that stops in a chosen phase until told to go on.

``python test/stop_probe.py PHASE``: in PHASE (``build``, ``callback``, ``on_exit``,
``destroy`` or ``finalize``, after ``run_node`` has returned) it prints ``PHASE: blocked`` and
waits for one line on stdin, so that a test can
send signals while the node is in exactly that phase; then it prints whether anything was
raised into it.  Every other phase runs through and prints ``PHASE: done``.  Used by
``test_signals.py``.
"""

import os
import signal
import sys
import time


sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

from nt_event_control.nodes.runner import run_node  # noqa: E402
from rclpy.node import Node  # noqa: E402


PHASE = sys.argv[1]


def phase(name: str) -> None:
    """Block in ``name`` if it is the chosen phase; report what happened there."""
    if name != PHASE:
        print(f'{name}: done', flush=True)
        return
    print(f'{name}: blocked', flush=True)
    try:
        sys.stdin.readline()
        time.sleep(0.05)  # a pending Python-level signal handler runs here at the latest
    except BaseException as err:
        print(f'{name}: interrupted by {type(err).__name__}', flush=True)
        raise
    print(f'{name}: done', flush=True)


class ProbeNode(Node):
    """A node whose phases report themselves (see :func:`phase`)."""

    def __init__(self):
        super().__init__('stop_probe')
        phase('build')
        self.ticks = 0
        self.create_timer(0.01, self._tick)

    def _tick(self):
        self.ticks += 1
        if self.ticks == 1:
            phase('callback')

    def on_exit(self) -> int:
        phase('on_exit')
        print(f'stop_probe summary: ticks={self.ticks}', flush=True)
        return 0

    def destroy_node(self):
        phase('destroy')
        return super().destroy_node()


if __name__ == '__main__':
    status = run_node(ProbeNode, [sys.argv[0], '--ros-args', '-r', '__node:=stop_probe'])
    phase('finalize')
    ignored = all(signal.getsignal(s) == signal.SIG_IGN for s in (signal.SIGINT, signal.SIGTERM))
    print(f'finalize: stop signals ignored: {ignored}', flush=True)
    sys.exit(status)
