# SPDX-FileCopyrightText: 2026 nt_event_control maintainers
# SPDX-License-Identifier: Apache-2.0

"""
Host faults against the board's command watchdog: fault -> board disabled, per fault (figures).

    python bench/bench_watchdog_faults.py [--board simulated|real] [--trials 20]
        [--faults sigstop,sigkill,gil,pty]

``--trials``: trials per fault that got to their fault (a trial in which the host stood still
past the timeout before it is counted apart and run again, at most 3 x ``--trials`` attempts).

Each trial (``test/watchdog_faults.py``, shared with ``test/test_board_watchdog_faults.py``): the
bridge's serial side as a process of its own (SCHED_FIFO 20 where allowed, as a deployed bridge
with ``realtime_priority``) configures the board, enables it at 1.5 V, and then is SIGSTOPped
(0.5 s, then SIGCONT), SIGKILLed, held with the interpreter lock in a C call (0.5 s), or its cable
is pulled (0.5 s, then plugged back).  The time is from the fault (the host's monotonic clock
just before it; for the lock, the process's own stamp as it enters the call) to the board's
watchdog trip on the board's own clock (the simulated board's loop steps placed on the host's
monotonic clock: a starved simulated board runs its loop late, an MCU would not; the time at
which the loop ran the trip is in the JSON as ``fault_to_trip_run_s``).  The
goal for these board-side faults: <= the watchdog timeout + 2 sample periods (100 + 1 ms).

``--board real`` runs them against the real Arduino-FOC 2.4.0 firmware built for the host
(``test/firmware_board.py``; the sketch with its alignment known, a 2 s boot); without the vendor
tarballs or a C++ compiler the program says so and exits 2.  Prints one markdown table
and, last, one JSON line.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import sys
import tempfile
import time

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, os.path.join(ROOT, 'test'))  # the trial is shared with the test
sys.path.insert(0, ROOT)

import watchdog_faults as W  # noqa: E402


SAMPLE_PERIOD_S = 1.0 / 2000.0  # config/simplefoc.yaml


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog='bench/bench_watchdog_faults.py')
    ap.add_argument('--board', choices=('simulated', 'real'), default='simulated')
    ap.add_argument('--trials', type=int, default=20)
    ap.add_argument('--faults', default=','.join(W.FAULTS))
    args = ap.parse_args(argv)
    faults = [f for f in args.faults.split(',') if f]
    bad = [f for f in faults if f not in W.FAULTS]
    if bad or args.trials < 1:
        known = ', '.join(W.FAULTS)
        print(f'error: unknown fault(s) {bad} (known: {known})', file=sys.stderr)
        return 2
    if args.board == 'real':
        why = W.real_board_unavailable()
        if why:
            print(f'error: --board real: {why}', file=sys.stderr)
            return 2
    load0 = os.getloadavg()
    t0 = time.monotonic()
    results = {f: [] for f in faults}
    with tempfile.TemporaryDirectory() as d:
        board = W.start_board(args.board, d)
        try:
            timeout_ms = board.summary()['watchdog_timeout_ms']
            # --trials counts the trials that got to their fault: a trial in which the host
            # stood still past the timeout first is counted apart and run again (at most
            # 3 x --trials attempts per fault)

            def valid(f):
                return sum(not r['tripped_before_fault'] for r in results[f])

            for i in range(3 * args.trials):
                todo = [f for f in faults if valid(f) < args.trials]
                if not todo:
                    break
                for f in todo:
                    try:
                        r = W.fault_trial(board, f)
                    except AssertionError as err:  # the trial did not get to its fault
                        r = {'fault': f, 'tripped_before_fault': True, 'error': str(err)[-300:]}
                    results[f].append(r)
                    print(
                        f'  trial {i + 1} {f}: '
                        + (
                            'the host stalled past the timeout before the fault'
                            if r['tripped_before_fault']
                            else f"{1e3 * (r['fault_to_disabled_s'] or float('nan')):.1f} ms"
                        ),
                        file=sys.stderr,
                        flush=True,
                    )
        finally:
            board.stop()
    load1 = os.getloadavg()
    goal_ms = timeout_ms + 2e3 * SAMPLE_PERIOD_S
    print(
        f'board {args.board}, watchdog {timeout_ms} ms, {args.trials} trials per fault '
        '(that got to it), '
        f'load average {load0[0]:.1f} -> {load1[0]:.1f} (2 cores), '
        f'wall {time.monotonic() - t0:.0f} s'
    )
    print()
    head = (
        '| fault | trials run | board tripped | fault → disabled median / max [ms] | goal '
        f'≤ {goal_ms:g} ms | bridge reported it (latched fault) | samples published as driven '
        'after it | re-enabled | host stalled past the timeout before the fault |'
    )
    print(head)
    print('|' + '---|' * 9)
    summary = {}
    for f in faults:
        rs = results[f]
        run = [r for r in rs if not r['tripped_before_fault']]
        times = [1e3 * r['fault_to_disabled_s'] for r in run if r['tripped']]
        rep = [r for r in run if r.get('bridge') is not None]
        reported = sum(1 for r in rep if r['bridge']['state'] == 'fault' and r['reported'])
        driven = sum(r['bridge']['driven_in_fault'] for r in rep)
        reenabled = sum(r['enables_after'] for r in run)
        tripped = sum(1 for r in run if r['tripped'])
        med = statistics.median(times) if times else float('nan')
        mx = max(times) if times else float('nan')
        summary[f] = {
            'trials_run': len(run),
            'tripped': tripped,
            'median_ms': med,
            'max_ms': mx,
            'reported': reported,
            'reported_of': len(rep),
            'driven_in_fault': driven,
            're_enabled': reenabled,
            'host_stalled_before_fault': len(rs) - len(run),
        }
        print(
            f'| {f} | {len(run)} | {tripped} of {len(run)} | {med:.1f} / {mx:.1f} | '
            + ('met' if times and mx <= goal_ms and tripped == len(run) else 'MISSED')
            + f" | {reported} of {len(rep)}{' (killed: n/a)' if f == 'sigkill' else ''} | "
            f'{driven} | {reenabled} | {len(rs) - len(run)} |'
        )
    print(
        json.dumps(
            {
                'bench': 'watchdog_faults',
                'board': args.board,
                'watchdog_timeout_ms': timeout_ms,
                'trials': args.trials,
                'load_average': [load0[0], load1[0]],
                'summary': summary,
                'trials_raw': results,
            }
        )
    )
    return 0


if __name__ == '__main__':
    sys.exit(main())
