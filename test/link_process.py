# SPDX-FileCopyrightText: 2026 nt_event_control maintainers
# SPDX-License-Identifier: Apache-2.0

"""
The bridge's serial side as a process of its own, to be stopped, killed or held from outside.

    python test/link_process.py PARAMS_FILE PORT [NAME=VALUE ...]

Runs :func:`nt_event_control.simplefoc.config.make_link` (what the bridge node runs, no ROS) in
its reader thread, as the node does.  The main thread reads commands from stdin:

* ``target U``: ``send_target(U)``, answers ``ok``;
* ``gil S``: holds the interpreter lock for S seconds in a C call that does not release it
  (``ctypes.PyDLL(None).usleep``), then prints ``gil <time.monotonic() just before the call>``:
  the reader thread cannot run meanwhile;
* ``state``: one JSON line: the link's counters, its fault reason, and ``driven_in_fault`` (the
  samples published with u_q != 0 while the fault was latched: must stay 0);
* ``quit`` / EOF: stop the reader (its safe stop), print the state, exit.

Link events are printed as ``event <level> <text>`` lines (but the arrival-lag warnings).
"""

import ctypes
import json
import os
import sys
import threading
import time

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

from nt_event_control.core.params import parse_set  # noqa: E402
from nt_event_control.core.params import read_params_file  # noqa: E402
from nt_event_control.simplefoc import link as L  # noqa: E402
from nt_event_control.simplefoc.config import bridge_parameters  # noqa: E402
from nt_event_control.simplefoc.config import make_link  # noqa: E402


_print_lock = threading.Lock()


def say(text: str) -> None:
    with _print_lock:
        sys.stdout.write(text + '\n')
        sys.stdout.flush()


def main(argv) -> int:
    params_file, port, *sets = argv
    p = bridge_parameters(read_params_file(params_file))
    p.update({'port': port, **dict(parse_set(a) for a in sets)})
    counts = {'samples': 0, 'driven_in_fault': 0}
    link = None

    def on_sample(k, sample, arrival_ns, u_q):
        counts['samples'] += 1
        if link.state == L.FAULT and u_q != 0.0:
            counts['driven_in_fault'] += 1

    def on_event(level, text):
        if 'from its stamp' not in text:  # the lag warnings (one per late sample): not printed
            say(f'event {level} {text}')

    link = make_link(p, on_sample=on_sample, on_event=on_event)
    usleep = ctypes.PyDLL(None).usleep  # looked up now: nothing but the call itself later
    stop = threading.Event()
    reader = threading.Thread(target=link.run, args=(stop,), name='simplefoc-link')
    reader.start()

    def state():
        return json.dumps(
            {**link.counters(), 'fault_reason': link.fault_reason, **counts}, default=str
        )

    try:
        for line in sys.stdin:
            word, _, arg = line.strip().partition(' ')
            if word == 'target':
                say('ok' if link.send_target(float(arg)) else 'dropped')
            elif word == 'gil':
                us = int(float(arg) * 1e6)
                t = time.monotonic()
                usleep(us)  # the GIL stays held
                say(f'gil {t!r}')
            elif word == 'state':
                say('state ' + state())
            elif word == 'quit':
                break
    finally:
        stop.set()
        reader.join(30.0)
        say('state ' + state())
    return 0


if __name__ == '__main__':
    sys.exit(main(sys.argv[1:]))
