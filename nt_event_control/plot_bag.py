# SPDX-FileCopyrightText: 2026 nt_event_control maintainers
# SPDX-License-Identifier: Apache-2.0

r"""
Figures from a recording: the main job's PMSM figures (``plots.py``) drawn from a rosbag2 folder.

    python -m nt_event_control.plot_bag BAG [--out DIR] [--label TEXT] [--namespace NS]

Reads ``joint_states`` (speed, i_q, applied u_q), ``lockstep/decided`` (``[k, triggers]``: the
trigger instants), ``u_q_command`` (the held voltage) and, when recorded, the controller's
``controller/controller_state`` (the speed reference) with ``rosbags``, so it needs no ROS.
Writes ``bag_speed.png``, ``bag_iq.png``, ``bag_triggers.png`` and ``bag_uq.png`` (windows around
the first change of the recorded reference and, since the load is not recorded, around 10 s: the
Sec. 6 scenario's load step) and prints, as its last
stdout line, one JSON object: ``samples``, ``triggers``, ``commands``, ``messages_per_topic``,
``figures``.  The reference line comes from the state topic's ``reference_rpm`` (every
``state_every_samples`` samples, held in between); a bag without it has no reference line.
"""

from __future__ import annotations

import argparse
import json
import sys

import numpy as np

from .core.reference import rad_s_to_rpm
from .core.simulator import Trace


class BagError(RuntimeError):
    """The recording cannot be plotted; the message is one line."""


MEASUREMENT = 'joint_states'
DECIDED = 'lockstep/decided'
COMMAND = 'u_q_command'
STATE = 'controller/controller_state'


def _topic(connections, namespace, name):
    """Return the connection of ``<namespace>/<name>``; the namespace is found if unique."""
    if namespace is not None:
        wanted = namespace.rstrip('/') + '/' + name
        found = [c for c in connections if c.topic == wanted]
    else:
        found = [c for c in connections if c.topic == '/' + name or c.topic.endswith('/' + name)]
    if len(found) > 1:
        raise BagError(
            f"several {name} topics ({', '.join(c.topic for c in found)}): choose one with "
            f'--namespace'
        )
    return found[0] if found else None


def load_trace(bag: str, namespace: str | None = None):
    """Return (Trace, {topic: messages}) rebuilt from a recording of the loop."""
    from rosbags.rosbag2 import Reader

    from .recording import typestore

    store = typestore()
    try:
        reader = Reader(bag)
        reader.open()
    except Exception as err:
        raise BagError(f"'{bag}' is not a readable rosbag2 folder ({err})") from None
    try:
        counts = {c.topic: c.msgcount for c in reader.connections}
        js = _topic(reader.connections, namespace, MEASUREMENT)
        if js is None:
            raise BagError(f"'{bag}' has no {MEASUREMENT} topic")
        dec = _topic(reader.connections, namespace, DECIDED)
        cmd = _topic(reader.connections, namespace, COMMAND)
        state = _topic(reader.connections, namespace, STATE)
        stamps, speed, i_q, u_applied, decided, commands = [], [], [], [], [], []
        reference = []  # (stamp ns, reference rpm) from the controller's state
        reoffered = 0  # joint_states repeating the sample before (doc/ros_interface.md)
        index = None
        wanted = [c for c in (js, dec, cmd, state) if c is not None]
        for conn, _, raw in reader.messages(connections=wanted):
            msg = store.deserialize_cdr(raw, conn.msgtype)
            if conn is js:
                if index is None:  # entries found by name: [J, J + '_u_q']
                    names = list(msg.name)
                    index = (0, names.index(names[0] + '_u_q'))
                ns = msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec
                if stamps and ns == stamps[-1]:
                    reoffered += 1  # the lockstep handshake offered this sample again: once
                    continue
                stamps.append(ns)
                speed.append(msg.velocity[index[0]])
                i_q.append(msg.effort[index[0]])
                u_applied.append(msg.effort[index[1]])
            elif conn is dec:
                decided.append((int(msg.data[0]), int(msg.data[1])))
            elif conn is state:
                ns = msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec
                reference.append((ns, float(msg.position[list(msg.name).index('reference_rpm')])))
            else:
                commands.append(float(msg.data[0]) if len(msg.data) else float('nan'))
    except (ValueError, IndexError) as err:
        raise BagError(f"'{bag}': {MEASUREMENT} does not follow the topic contract ({err})")
    finally:
        reader.close()
    trace = build_trace(stamps, speed, i_q, u_applied, decided, commands, reference)
    trace.meta['reoffered_samples'] = reoffered  # recorded twice or more, plotted once
    return trace, counts


def build_trace(stamps, speed, i_q, u_applied, decided, commands, reference=()) -> Trace:
    """
    Return a Trace of the recorded samples (what ``plots.plot_pmsm_runs`` draws).

    Sample k of ``lockstep/decided`` is the k-th measurement after the first one recorded; a
    trigger is a sample at which the running trigger count rises, and the held u_q from there is
    the next ``u_q_command`` in order.  ``reference``: (stamp ns, rpm) pairs, each held until the
    next (NaN before the first).
    """
    ns = np.asarray(stamps, dtype=np.int64)
    n = len(ns)
    if n < 2:
        raise BagError('fewer than two joint_states samples: nothing to plot')
    dt_ns = float(np.median(np.diff(ns)))
    t = (ns - ns[0]) / 1e9
    k0 = int(round(ns[0] / dt_ns))
    fired = np.zeros(n, dtype=bool)
    u = np.full(n, np.nan)
    held, count = np.nan, 0
    for k, triggers in decided:
        i = k - k0
        if not 0 <= i < n:
            continue
        if triggers > count and triggers <= len(commands):
            fired[i] = True
            held = commands[triggers - 1]
        count = max(count, triggers)
        u[i] = held
    speed = np.asarray(speed, dtype=float)
    nan = np.full(n, np.nan)
    speed_ref = nan.copy()
    if len(reference):
        ref = sorted(reference)
        ref_ns = np.asarray([r[0] for r in ref], dtype=np.int64)
        ref_rpm = np.asarray([r[1] for r in ref], dtype=float)
        j = np.searchsorted(ref_ns, ns, side='right') - 1  # the latest state at or before
        speed_ref = np.where(j >= 0, ref_rpm[np.clip(j, 0, None)], np.nan)
    signals = {
        'speed_rpm': rad_s_to_rpm(speed),
        'speed_ref_rpm': speed_ref,  # from the controller's state topic, if recorded
        'i_q_a': np.asarray(i_q, dtype=float),
        'u_q_applied_v': np.asarray(u_applied, dtype=float),
    }
    meta = {'model': 'pmsm', 'dt': dt_ns / 1e9, 'actuation_unit': 'V', 'source': 'recording'}
    return Trace(
        t,
        nan,
        nan,
        np.full((n, 2), np.nan),
        np.full((n, 2), np.nan),
        np.zeros((n, 0)),
        nan,
        u,
        fired,
        np.zeros(n, dtype=bool),
        signals,
        meta,
    )


def main(argv=None) -> int:
    """Entry point: ``python -m nt_event_control.plot_bag BAG --out DIR``."""
    ap = argparse.ArgumentParser(prog='plot_bag', description=__doc__.split('\n\n')[1].strip())
    ap.add_argument('bag', help='a rosbag2 folder (metadata.yaml + .mcap), e.g. from sim --record')
    ap.add_argument('--out', default='out/bag', help='directory for the PNG figures')
    ap.add_argument('--label', default='recorded run', help='legend label of the run')
    ap.add_argument('--namespace', help='namespace of the loop topics when the bag has several')
    args = ap.parse_args(argv)
    try:
        trace, counts = load_trace(args.bag, args.namespace)
    except BagError as err:
        print(f'error: {err}', file=sys.stderr)
        return 2
    from .plots import plot_pmsm_runs

    paths = plot_pmsm_runs({args.label: trace}, args.out, prefix='bag')
    commands = [c for t, c in counts.items() if t == COMMAND or t.endswith('/' + COMMAND)]
    summary = {
        'samples': len(trace.t),
        'triggers': int(trace.fired.sum()),
        'commands': commands[0] if len(commands) == 1 else None,
        'reoffered_samples': trace.meta['reoffered_samples'],
        'messages_per_topic': counts,
        'figures': paths,
    }
    print('figures: ' + ', '.join(paths))
    print(json.dumps(summary))
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
