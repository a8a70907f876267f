# SPDX-FileCopyrightText: 2026 nt_event_control maintainers
# SPDX-License-Identifier: Apache-2.0

"""
How often the bridge's safe stop survives repeated signals: many stop trials, counted.

Prints figures.

    python bench/bench_bridge_stop.py [--trials 20] [--gap-ms 5] [--patterns 2xSIGINT ...]

Each trial (``test/bridge_helpers.py``): the simulated board and the bridge as processes,
the board driven at 1.5 V, then the pattern's signals ``--gap-ms`` apart.  A trial ended safe
when the board is disabled with a zero target and received exactly one zero target and one
``ME0`` after the last command; it also counts the bridge's exit code 0 and tracebacks.  Run it
in a private network namespace (DDS traffic).  Prints a markdown table and, as the last line, one
JSON object.  Not a test.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import tempfile
import time


ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, os.path.join(ROOT, 'test'))  # the trial is shared with the test
sys.path.insert(0, ROOT)

from bridge_helpers import stop_trial  # noqa: E402


PATTERNS = {
    '2xSIGINT': ('SIGINT', 'SIGINT'),
    'SIGTERM+SIGINT': ('SIGTERM', 'SIGINT'),
    '3xSIGINT': ('SIGINT', 'SIGINT', 'SIGINT'),
    'SIGINT': ('SIGINT',),
}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    ap.add_argument('--trials', type=int, default=20, help='trials per pattern (default 20)')
    ap.add_argument('--gap-ms', type=float, default=5.0, help='between signals (default 5 ms)')
    ap.add_argument(
        '--patterns', nargs='+', default=['2xSIGINT', 'SIGTERM+SIGINT'], choices=list(PATTERNS)
    )
    args = ap.parse_args(argv)
    results = {}
    with tempfile.TemporaryDirectory() as tmp:
        for name in args.patterns:
            rows = []
            for i in range(args.trials):
                t0 = time.monotonic()
                r = stop_trial(os.path.join(tmp, f'{name}-{i}'), PATTERNS[name], args.gap_ms / 1e3)
                r['wall_s'] = time.monotonic() - t0
                rows.append(r)
                print(
                    f"{name} #{i + 1}: safe={r['safe']} exit={r['exit_code']} "
                    f"traceback={r['traceback']} after last target={r['after_last_target']} "
                    f"signals during stop={r['summary'].get('signals_during_stop')}",
                    flush=True,
                )
            results[name] = {
                'trials': len(rows),
                'safe': sum(r['safe'] for r in rows),
                'exit_0': sum(r['exit_code'] == 0 for r in rows),
                'tracebacks': sum(r['traceback'] for r in rows),
                'acknowledged': sum(
                    r['summary'].get('disable_acknowledged') == 'True' for r in rows
                ),
                'median_trial_s': sorted(r['wall_s'] for r in rows)[len(rows) // 2],
            }
    print('\n| signals (gap %g ms) | trials | ended safe | exit 0 | tracebacks |' % args.gap_ms)
    print('|---|---|---|---|---|')
    for name, r in results.items():
        print(f"| {name} | {r['trials']} | {r['safe']} | {r['exit_0']} | {r['tracebacks']} |")
    print(json.dumps({'gap_ms': args.gap_ms, 'load_avg': os.getloadavg(), 'results': results}))
    return 0


if __name__ == '__main__':
    sys.exit(main())
