# SPDX-FileCopyrightText: 2026 nt_event_control maintainers
# SPDX-License-Identifier: Apache-2.0

r"""
Serial bandwidth of the SimpleFOC bridge, periodic vs event-triggered (prints figures; not a test).

    python bench/bench_serial.py [--params-file config/pmsm.yaml] [--duration-s 12] [--baud 115200]

For the scenario of the params file, the offline closed loop (the project's simulator, no ROS)
is run with m = 0 (periodic: fires every sample), 0.2, 0.4 and 0.8 V; everything else comes
from the file.  The bytes are then counted, not estimated, per run:

* host -> device: at every trigger instant the bridge writes ``cfg.target(u_k)`` (the exact
  command line for the commanded value); the sum of their lengths.
* device -> host: the firmware's machine-readable echo of each target (the same text ended by
  ``\r\n``: len(target) - len(eol) + 2 bytes) plus one monitoring line per sample, formatted
  with ``cfg.monitor_line`` from the run's own per-sample signals (speed [rad/s], i_q [mA],
  applied u_q [V], the held target; the angle and the d axis are not in the trace and are
  printed as 0.0, as the voltage_d / current_d of a drive that holds i_d = 0 would nearly be).
  A second count ("as measured") formats the lines from what the firmware would actually see
  and print: the plant's measured (noisy) speed and i_q and its integrated shaft angle, read
  from the plant object during the same simulation (the simulator does not record them).

* host -> device besides the targets (the table "event-triggered + keep-alive"): what the
  bridge's reader thread writes while running, replayed on the run's sample instants (it wakes
  at each monitoring line): the status poll ``ME`` every ``status_poll_s`` and the board
  watchdog's keep-alive ``W`` whenever no line was written for ``watchdog_keepalive_s``
  (targets and polls feed the watchdog too); their replies ``ME1`` and ``W`` go device -> host.
  Both periods from the file's bridge section, else the bridge's defaults.

Rates are per second of run (samples / sample_rate_hz).  UART 8N1: 10 bits per byte
(:func:`protocol.bits_per_second`).  The capacity is ``--baud`` (115200 bit/s unless told).
The CommanderConfig is ``CommanderConfig()`` unless the file has a ``bridge`` section, whose
motor_letter, line_ending, monitor_variables, monitor_downsample, monitor_decimals,
target_decimals, velocity_lpf_tf_s and current_lpf_tf_s then supply it.

Prints a markdown table per count and, as the last line, one JSON object with all figures.
Bad arguments end the program with exit status 2 and one line naming the problem.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import platform
import sys
import time

import numpy as np


ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, ROOT)

# I100: numpy is imported above the sys.path insert, and flake8-import-order checks this group
# in one sequence with it (nt_event_control sorts before numpy); numpy stays where it is
from nt_event_control.core.errors import ParameterError  # noqa: E402, I100
from nt_event_control.core.params import BRIDGE_SPECS  # noqa: E402
from nt_event_control.core.params import read_params_file  # noqa: E402
from nt_event_control.core.params import resolve  # noqa: E402
from nt_event_control.core.simulator import build_loop  # noqa: E402
from nt_event_control.core.simulator import simulate  # noqa: E402
from nt_event_control.simplefoc.config import bridge_parameters  # noqa: E402
from nt_event_control.simplefoc.config import (  # noqa: E402
    commander_config as bridge_commander_config,
)
from nt_event_control.simplefoc.protocol import bits_per_second  # noqa: E402
from nt_event_control.simplefoc.protocol import CommanderConfig  # noqa: E402


SWEEP_M = (0.0, 0.2, 0.4, 0.8)  # V; 0 = periodic
BITS_PER_BYTE = 10  # UART 8N1: start + 8 data + stop
STANDARD_BAUDS = (
    9600,
    19200,
    38400,
    57600,
    115200,
    230400,
    460800,
    921600,
    1000000,
    1500000,
    2000000,
    3000000,
    4000000,
)
PEAK_WINDOW_S = 0.1
# bridge-section name -> CommanderConfig field (the other bridge parameters are not the protocol's)


class _Parser(argparse.ArgumentParser):
    """Argument parser whose error() prints one line and exits with status 2."""

    def error(self, message):  # one line, exit 2
        print(f'error: {message}', file=sys.stderr)
        sys.exit(2)


def fail(message: str) -> int:
    print('error: ' + ' '.join(str(message).split()), file=sys.stderr)  # one line
    return 2


def commander_config(sections: dict) -> tuple[CommanderConfig, dict]:
    """
    Return the CommanderConfig from the file's bridge section, and that section.

    Defaults without one.
    """
    bridge = sections.get('bridge')
    if bridge is None:
        return CommanderConfig(), {}
    return bridge_commander_config(bridge_parameters(sections)), bridge


def record_plant(plant) -> dict:
    """
    Wrap the plant instance so that the same simulation also records, per sample, the following.

    The measured speed and i_q (what the firmware's sensors give) and the shaft angle at t_k.
    Only reads: the wrapped methods are called unchanged.
    """
    rec = {'speed_m': [], 'iq_m': [], 'theta': []}
    measure, advance = plant.measure, plant.advance

    def measure_rec():
        s, i = measure()
        rec['speed_m'].append(s)
        rec['iq_m'].append(i)
        return s, i

    def advance_rec(u_q, t):
        rec['theta'].append(plant.theta)  # angle at the sample instant, before the plant moves on
        return advance(u_q, t)

    plant.measure, plant.advance = measure_rec, advance_rec
    return rec


def monitor_lengths(
    cfg: CommanderConfig, target, voltage_q, current_q_ma, velocity, angle
) -> np.ndarray:
    """Length in bytes of every sample's monitoring line, each formatted with cfg.monitor_line."""
    n = len(velocity)
    zeros = [0.0] * n
    cols = {
        'target': target,
        'voltage_q': voltage_q,
        'voltage_d': zeros,
        'current_q': current_q_ma,
        'current_d': zeros,
        'velocity': velocity,
        'angle': angle,
    }
    names = cfg.monitor_variables
    line = cfg.monitor_line
    out = np.empty(n, dtype=np.int64)
    for k, vals in enumerate(zip(*(cols[v] for v in names))):
        out[k] = len(line(dict(zip(names, vals))))
    return out


def peak_rate(per_sample_bytes: np.ndarray, fs: float) -> float:
    """Highest byte rate [B/s] over any window of PEAK_WINDOW_S (whole run if shorter)."""
    w = max(1, min(per_sample_bytes.size, int(round(PEAK_WINDOW_S * fs))))
    c = np.concatenate(([0], np.cumsum(per_sample_bytes)))
    return float(np.max(c[w:] - c[:-w])) * fs / w


def min_standard_baud(bit_s: float):
    return next((b for b in STANDARD_BAUDS if b >= bit_s), None)


def link_figures(
    mon_len: np.ndarray, echo_per_sample: np.ndarray, span_s: float, fs: float, baud: int
) -> dict:
    """Device -> host figures from per-sample monitoring-line and echo lengths [B]."""
    mon_bytes = int(mon_len.sum())
    echo_bytes = int(echo_per_sample.sum())
    d2h_bytes = mon_bytes + echo_bytes
    mon_bit_s = bits_per_second(mon_bytes / span_s, BITS_PER_BYTE)
    echo_bit_s = bits_per_second(echo_bytes / span_s, BITS_PER_BYTE)
    d2h_bit_s = mon_bit_s + echo_bit_s
    mean_line_bits = BITS_PER_BYTE * mon_bytes / mon_len.size
    peak_d2h_bit_s = bits_per_second(peak_rate(mon_len + echo_per_sample, fs), BITS_PER_BYTE)
    return {
        'monitor_lines': int(mon_len.size),
        'monitor_bytes': mon_bytes,
        'monitor_line_bytes_mean': mon_bytes / mon_len.size,
        'monitor_line_bytes_min': int(mon_len.min()),
        'monitor_line_bytes_max': int(mon_len.max()),
        'echo_bytes': echo_bytes,
        'd2h_bytes': d2h_bytes,
        'd2h_echo_bit_s': echo_bit_s,
        'd2h_monitor_bit_s': mon_bit_s,
        'd2h_bit_s': d2h_bit_s,
        'd2h_echo_pct': 100.0 * echo_bit_s / baud,
        'd2h_monitor_pct': 100.0 * mon_bit_s / baud,
        'd2h_pct': 100.0 * d2h_bit_s / baud,
        'd2h_peak_bit_s_100ms': peak_d2h_bit_s,
        'max_monitor_lines_s_at_baud': baud / mean_line_bits,
        'min_baud_d2h_bit_s': d2h_bit_s,
        'min_standard_baud_d2h': min_standard_baud(d2h_bit_s),
        'min_standard_baud_d2h_peak_100ms': min_standard_baud(peak_d2h_bit_s),
    }


def housekeeping(fired, fs: float, cfg: CommanderConfig, poll_s: float, keepalive_s: float):
    """
    Replay the reader thread's writes besides the targets on the sample instants.

    Return (status polls, keep-alives): ``ME`` every ``poll_s``, ``W`` when nothing was written
    for ``keepalive_s`` (a target or a poll is a line to the board too: it feeds the watchdog).
    """
    polls = keepalives = 0
    next_poll = poll_s
    last_write = 0.0  # the enable (ME1) at t = 0 was the last line written
    for k in range(len(fired)):
        t = k / fs
        if fired[k]:
            last_write = t
        if t >= next_poll:
            polls += 1
            next_poll = t + poll_s
            last_write = t
        if t - last_write >= keepalive_s - 1e-12:
            keepalives += 1
            last_write = t
    return polls, keepalives


def measure_run(
    params: dict,
    cfg: CommanderConfig,
    m: float,
    baud: int,
    poll_s: float = 0.1,
    keepalive_s: float = 0.025,
) -> dict:
    loop = build_loop(params)
    fs = params['sample_rate_hz']
    rec = record_plant(loop.plant)
    t0 = time.perf_counter()
    trace = simulate(params, loop=loop)
    sim_wall = time.perf_counter() - t0

    t1 = time.perf_counter()
    n = trace.t.size
    span_s = n / fs
    fired = trace.fired
    idx = np.flatnonzero(fired)
    u = trace.u
    eol = len(cfg.eol)
    target_len = np.zeros(n, dtype=np.int64)
    for k in idx:
        target_len[k] = len(cfg.target(float(u[k])))
    echo_len = np.where(fired, target_len - eol + 2, 0)
    triggers = int(idx.size)
    h2d_bytes = int(target_len.sum())
    h2d_bytes_s = h2d_bytes / span_s
    h2d_bit_s = bits_per_second(h2d_bytes_s, BITS_PER_BYTE)
    h2d_peak_bit_s = bits_per_second(peak_rate(target_len, fs), BITS_PER_BYTE)
    polls, keepalives = housekeeping(fired.tolist(), fs, cfg, poll_s, keepalive_s)
    poll_bytes = polls * len(cfg.status_query())
    keepalive_bytes = keepalives * len(cfg.watchdog_keepalive())
    # replies: ME1 / W, ended by the firmware's \r\n
    reply_bytes = polls * (len(cfg.enable(True)) - len(cfg.eol) + 2) + keepalives * (
        len(cfg.watchdog_keepalive()) - len(cfg.eol) + 2
    )

    sig = trace.signals
    speed = (sig['speed_rpm'] * (2.0 * math.pi / 60.0)).tolist()
    iq_ma = (sig['i_q_a'] * 1000.0).tolist()
    uq = sig['u_q_applied_v'].tolist()
    held = [cfg.sent_value(v) for v in u.tolist()]
    angle_in_trace = next(
        (k for k in ('angle_rad', 'theta_rad', 'shaft_angle_rad') if k in sig), None
    )
    angle = sig[angle_in_trace].tolist() if angle_in_trace else [0.0] * n
    mon_len = monitor_lengths(cfg, held, uq, iq_ma, speed, angle)
    as_traced = link_figures(mon_len, echo_len, span_s, fs, baud)

    as_measured = None
    if all(len(v) == n for v in rec.values()):
        mon_len_m = monitor_lengths(
            cfg, held, uq, [1000.0 * i for i in rec['iq_m']], rec['speed_m'], rec['theta']
        )
        as_measured = link_figures(mon_len_m, echo_len, span_s, fs, baud)
        as_measured['final_angle_rad'] = rec['theta'][-1]
    count_wall = time.perf_counter() - t1

    return {
        'm_v': m,
        'samples': n,
        'span_s': span_s,
        'triggers': triggers,
        'trigger_count_meta': int(trace.meta['trigger_count']),
        'trigger_share_pct': 100.0 * triggers / n,
        'commands_s': triggers / span_s,
        'h2d_bytes': h2d_bytes,
        'h2d_bytes_s': h2d_bytes_s,
        'h2d_bit_s': h2d_bit_s,
        'h2d_pct': 100.0 * h2d_bit_s / baud,
        'h2d_peak_bit_s_100ms': h2d_peak_bit_s,
        'status_poll_s': poll_s,
        'watchdog_keepalive_s': keepalive_s,
        'status_polls': polls,
        'keepalives': keepalives,
        'h2d_with_poll_bit_s': bits_per_second((h2d_bytes + poll_bytes) / span_s, BITS_PER_BYTE),
        'h2d_with_keepalive_bit_s': bits_per_second(
            (h2d_bytes + poll_bytes + keepalive_bytes) / span_s, BITS_PER_BYTE
        ),
        'h2d_with_keepalive_bytes': h2d_bytes + poll_bytes + keepalive_bytes,
        'd2h_poll_keepalive_replies_bit_s': bits_per_second(reply_bytes / span_s, BITS_PER_BYTE),
        'target_line_bytes_mean': (h2d_bytes / triggers) if triggers else None,
        'min_standard_baud_h2d': min_standard_baud(h2d_bit_s),
        'angle_source': angle_in_trace or '0.0 (no angle in the trace)',
        **as_traced,
        'as_measured': as_measured,
        'wall_simulate_s': sim_wall,
        'wall_count_s': count_wall,
    }


def fmt_baud(b):
    return f'{b:,}' if b is not None else '> 4,000,000'


def table(runs: list[dict], baud: int, key: str | None) -> str:
    """
    Return the markdown table.

    key None: the trace-based count, else a nested count (e.g. 'as_measured').
    """
    cap = f'{baud:,}'
    head = [
        'm [V]',
        'triggers',
        'commands [1/s]',
        'host→dev [B/s]',
        'host→dev [bit/s]',
        f'host→dev [% of {cap}]',
        'dev→host echoes [bit/s]',
        'dev→host monitoring [bit/s]',
        f'dev→host [% of {cap}]',
        'monitor line [B, mean]',
        f'max monitoring at {cap} [lines/s]',
        'min baud dev→host [bit/s]',
        'smallest std baud dev→host',
        'periodic/ET host→dev bytes',
    ]
    rows = ['| ' + ' | '.join(head) + ' |', '|' + '---|' * len(head)]
    for r in runs:
        d = r if key is None else r[key]
        ratio = r['periodic_over_this_h2d']
        rows.append(
            '| '
            + ' | '.join(
                [
                    f"{r['m_v']:g}",
                    f"{r['triggers']:,}",
                    f"{r['commands_s']:,.1f}",
                    f"{r['h2d_bytes_s']:,.0f}",
                    f"{r['h2d_bit_s']:,.0f}",
                    f"{r['h2d_pct']:.2f}",
                    f"{d['d2h_echo_bit_s']:,.0f}",
                    f"{d['d2h_monitor_bit_s']:,.0f}",
                    f"{d['d2h_pct']:.1f}",
                    f"{d['monitor_line_bytes_mean']:.2f}",
                    f"{d['max_monitor_lines_s_at_baud']:,.1f}",
                    f"{d['min_baud_d2h_bit_s']:,.0f}",
                    fmt_baud(d['min_standard_baud_d2h']),
                    f'{ratio:,.1f}' if ratio is not None else 'n/a',
                ]
            )
            + ' |'
        )
    return '\n'.join(rows)


def keepalive_table(runs: list[dict], baud: int) -> str:
    """Return the host -> device table with the status poll and the watchdog's keep-alive."""
    cap = f'{baud:,}'
    periodic = runs[0]['h2d_with_keepalive_bytes']
    head = [
        'm [V]',
        'triggers',
        'targets only [bit/s]',
        '+ status poll [bit/s]',
        'keep-alives',
        'event-triggered + keep-alive [bit/s]',
        f'[% of {cap}]',
        'periodic / this (all host→dev bytes)',
        'dev→host replies to them [bit/s]',
    ]
    rows = ['| ' + ' | '.join(head) + ' |', '|' + '---|' * len(head)]
    for r in runs:
        b = r['h2d_with_keepalive_bytes']
        rows.append(
            '| '
            + ' | '.join(
                [
                    f"{r['m_v']:g}" + (' (periodic)' if r['m_v'] == 0 else ''),
                    f"{r['triggers']:,}",
                    f"{r['h2d_bit_s']:,.0f}",
                    f"{r['h2d_with_poll_bit_s']:,.0f}",
                    f"{r['keepalives']:,}",
                    f"{r['h2d_with_keepalive_bit_s']:,.0f}",
                    f"{100 * r['h2d_with_keepalive_bit_s'] / baud:.2f}",
                    f'{periodic / b:,.1f}' if b else 'n/a',
                    f"{r['d2h_poll_keepalive_replies_bit_s']:,.0f}",
                ]
            )
            + ' |'
        )
    return '\n'.join(rows)


def main(argv: list[str] | None = None) -> int:
    ap = _Parser(prog='bench/bench_serial.py', description=__doc__.split('\n\n')[0])
    ap.add_argument(
        '--params-file',
        default=os.path.join(ROOT, 'config', 'pmsm.yaml'),
        help='ROS-layout YAML (default config/pmsm.yaml); '
        'a bridge section supplies the CommanderConfig',
    )
    ap.add_argument(
        '--duration-s',
        type=float,
        default=None,
        metavar='SECONDS',
        help="simulated seconds per run (default: the file's duration_s)",
    )
    ap.add_argument(
        '--baud',
        type=int,
        default=115200,
        help='link capacity [bit/s] the figures are quoted against',
    )
    args = ap.parse_args(argv)

    if args.duration_s is not None and not (
        math.isfinite(args.duration_s) and args.duration_s > 0
    ):
        return fail(
            f'--duration-s must be a finite number of seconds > 0, got {args.duration_s!r}'
        )
    if args.baud <= 0:
        return fail(f'--baud must be a positive integer (bit/s), got {args.baud}')
    if not os.path.isfile(args.params_file):
        return fail(f'--params-file {args.params_file}: no such file')

    t_all = time.perf_counter()
    try:
        sections = read_params_file(args.params_file)
        cfg, bridge = commander_config(sections)
        overrides = {} if args.duration_s is None else {'duration_s': args.duration_s}
        base = resolve(sections, overrides)
        if base['model'] != 'pmsm':
            raise ParameterError(
                'model',
                f'the SimpleFOC bridge drives a PMSM; {args.params_file} has '
                f"model {base['model']!r}",
            )
        if not base['duration_s'] > 0:
            raise ParameterError('duration_s', f"must be > 0, got {base['duration_s']}")
        sweep = []
        for m in SWEEP_M:  # build (and so validate) every run before any runs
            p = resolve(sections, {**overrides, 'm': m})
            build_loop(p)
            sweep.append((m, p))
    except ParameterError as err:
        return fail(str(err))
    except TypeError as err:  # e.g. an unknown argument type in the bridge section
        return fail(f'bridge section of {args.params_file}: {err}')

    fs = base['sample_rate_hz']
    print(f'python {platform.python_version()} on {platform.machine()}, {os.cpu_count()} cores')
    print(
        f'params file: {os.path.relpath(args.params_file)}; '
        f"scenario {base['duration_s']:g} s at {fs:.0f} Hz "
        f"({int(round(base['duration_s'] * fs)) + 1} samples), m_bar = {base['m_bar']:g} V; "
        f'capacity {args.baud:,} bit/s, 8N1 = {BITS_PER_BYTE} bits/byte'
    )
    src = 'bridge section' if bridge else 'CommanderConfig() defaults'
    print(
        f'commander ({src}): motor letter {cfg.motor_letter!r}, eol {cfg.eol!r}, target decimals '
        f"{cfg.target_decimals}, monitored {', '.join(cfg.monitor_variables)} "
        '(one line per sample), '
        f'e.g. target {cfg.target(2.5)!r}'
    )

    bp = bridge_parameters(sections) if bridge else None
    poll_s = bp['status_poll_s'] if bp else BRIDGE_SPECS['status_poll_s'].default
    keepalive_s = (
        bp['watchdog_keepalive_s'] if bp else BRIDGE_SPECS['watchdog_keepalive_s'].default
    )
    runs = []
    for m, p in sweep:
        print(f'  running m = {m:g} V ...', file=sys.stderr, flush=True)
        r = measure_run(p, cfg, m, args.baud, poll_s, keepalive_s)
        print(
            f"  m = {m:g} V: {r['triggers']} triggers, simulate {r['wall_simulate_s']:.1f} s, "
            f"count {r['wall_count_s']:.1f} s",
            file=sys.stderr,
            flush=True,
        )
        runs.append(r)
    periodic = runs[0]
    for r in runs:
        r['periodic_over_this_h2d'] = (
            (periodic['h2d_bytes'] / r['h2d_bytes']) if r['h2d_bytes'] else None
        )
        if r['triggers'] != r['trigger_count_meta']:
            print(
                f"warning: m = {r['m_v']:g}: fired[] sums to {r['triggers']}, controller counted "
                f"{r['trigger_count_meta']}",
                file=sys.stderr,
            )
    wall = time.perf_counter() - t_all

    print()
    print(
        'Counted from the trace (monitoring: speed, i_q, applied u_q; '
        f"angle {runs[0]['angle_source']}):"
    )
    print()
    print(table(runs, args.baud, None))
    if all(r['as_measured'] is not None for r in runs):
        print()
        print(
            "As measured (monitoring from the plant's noisy sensor readings and its integrated "
            f"shaft angle, {runs[-1]['as_measured']['final_angle_rad']:.0f} rad at the end; "
            'host→dev and echoes as above):'
        )
        print()
        print(table(runs, args.baud, 'as_measured'))
    print()
    print(
        f'Host → board with what the reader thread writes besides the targets: the status poll '
        f'{cfg.status_query()!r} every {poll_s:g} s and the watchdog keep-alive '
        f'{cfg.watchdog_keepalive()!r} when nothing was written for {keepalive_s:g} s:'
    )
    print()
    print(keepalive_table(runs, args.baud))
    configured = bridge.get('baud_rate') if bridge else None
    print()
    for r in runs:
        am = r['as_measured']
        line = (
            f"m = {r['m_v']:g} V: peak over {PEAK_WINDOW_S * 1000:.0f} ms windows host→dev "
            f"{r['h2d_peak_bit_s_100ms']:,.0f} bit/s, "
            f"dev→host {r['d2h_peak_bit_s_100ms']:,.0f} bit/s"
            + (f" (as measured {am['d2h_peak_bit_s_100ms']:,.0f})" if am else '')
        )
        if isinstance(configured, (int, float)) and configured > 0:
            line += (
                f"; at the file's baud_rate {configured:,}: "
                f"host→dev {100 * r['h2d_bit_s'] / configured:.1f} %, "
                f"dev→host mean {100 * r['d2h_bit_s'] / configured:.1f} %"
                + (
                    f" (as measured {100 * am['d2h_bit_s'] / configured:.1f} %, peak "
                    f"{100 * am['d2h_peak_bit_s_100ms'] / configured:.1f} %)"
                    if am
                    else ''
                )
            )
        print(line)
    print(
        f"wall time {wall:.1f} s (simulate {sum(r['wall_simulate_s'] for r in runs):.1f} s, "
        f"count {sum(r['wall_count_s'] for r in runs):.1f} s)"
    )

    out = {
        'bench': 'serial',
        'params_file': os.path.relpath(args.params_file),
        'model': base['model'],
        'sample_rate_hz': fs,
        'duration_s': base['duration_s'],
        'm_bar_v': base['m_bar'],
        'baud': args.baud,
        'bits_per_byte': BITS_PER_BYTE,
        'configured_baud_rate': configured,
        'commander': {
            'source': src,
            'motor_letter': cfg.motor_letter,
            'eol': cfg.eol,
            'target_decimals': cfg.target_decimals,
            'monitor_variables': list(cfg.monitor_variables),
            'monitor_downsample': cfg.monitor_downsample,
        },
        'peak_window_s': PEAK_WINDOW_S,
        'runs': runs,
        'wall_s': wall,
    }
    print(json.dumps(out))
    return 0


if __name__ == '__main__':
    sys.exit(main())
