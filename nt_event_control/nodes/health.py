# SPDX-FileCopyrightText: 2026 nt_event_control maintainers
# SPDX-License-Identifier: Apache-2.0

"""
What the plant, observer, controller and bridge report on ``/diagnostics``.

One status per node through :class:`.diagnostics.DiagnosticsPublisher` (name ``"<node>: <what>"``,
period ``diagnostics_period_s`` of steady time).  Each provider here reads the counters the node
(or the bridge's :class:`..simplefoc.link.CommanderLink`) already keeps -- nothing is counted
twice, nothing is kept per sample -- and compares them with their values at the previous report
(:class:`Deltas`), so that a level says what happened *in the last period*: a fault that has
stopped goes back to OK at the next report, while lifetime totals stay in the values.

Levels (doc/operating.md, "Observing the loop", has the table of messages):

* STALE: no data yet (the loop has not started, the board was never reached);
* ERROR: the drive is off because of a fault: over-current trip (plant), board disconnected or a
  latched drive fault (bridge);
* WARN: the loop runs but something is wrong: rejected inputs, stale estimates, a lost controller
  (liveliness), clipped or saturated voltage, dropped serial lines, timeouts;
* OK otherwise, with a message that does not change while it stays OK (``tracking``,
  ``estimating``, ``running``, ``running (connection N)``): the numbers are in the values.
  Several reasons are joined with ``; ``, the worst first, and the level is the worst of them.

Keys carry their unit in brackets and values stay plain numbers (see :mod:`.diagnostics`).
"""

from __future__ import annotations

import math
import time

from .diagnostics import DiagnosticsPublisher
from .diagnostics import Level
from .diagnostics import Rate
from .diagnostics import Report
from .inputs import BAD_LAYOUT
from .inputs import CLOCK_RESET
from .inputs import NON_FINITE
from .inputs import OUT_OF_ORDER
from .latency import diagnostics_values as latency_values
from .writers import add_writer_verdict


REJECT_CAUSES = (NON_FINITE, BAD_LAYOUT, OUT_OF_ORDER, CLOCK_RESET)  # always listed, in this order
PLANT_HARDWARE_ID = 'simulated_pmsm'


class Changes(dict):
    """The increases :class:`Deltas` returns; ``d.name`` reads ``d['name']``."""

    __getattr__ = dict.__getitem__


class Deltas:
    """
    Increase of named counters since the previous call (a counter that went down restarted).

    Holds one number per name.
    """

    def __init__(self):
        self._last = {}

    def __call__(self, counts: dict) -> Changes:
        out = Changes()
        for name, value in counts.items():
            last = self._last.get(name)
            out[name] = value if last is None or value < last else value - last
            self._last[name] = value
        return out


class Verdict:
    """Collects (level, reason) pairs; the report's level is the worst, its message them all."""

    def __init__(self):
        self.level = Level.OK
        self.reasons = []

    def add(self, level: Level, reason: str) -> None:
        if level > self.level:
            self.level = level
        self.reasons.append((level, reason))

    def report(self, ok_text: str, values) -> Report:
        if not self.reasons:
            return Report(Level.OK, ok_text, values)
        worst_first = sorted(self.reasons, key=lambda lr: -lr[0])
        return Report(self.level, '; '.join(r for _, r in worst_first), values)


def reject_values(counts) -> list:
    """Return ``(rejected <cause>, n)`` for the known causes, then any other cause, sorted."""
    causes = list(REJECT_CAUSES) + sorted(c for c in counts if c not in REJECT_CAUSES)
    return [(f'rejected {cause}', counts.get(cause, 0)) for cause in causes]


def rejected_in(changes: dict) -> dict:
    """Return {cause: increase} from the ``rejected <cause>`` entries of ``changes``."""
    prefix = 'rejected '
    return {k.replace(prefix, '', 1): n for k, n in changes.items() if k.startswith(prefix)}


def rejected_text(delta: dict) -> str:
    parts = ', '.join(f'{c}={n}' for c, n in delta.items() if n)
    return f'rejected {sum(delta.values())} input message(s) in the last period ({parts})'


def _monotonic_s() -> float:
    return time.monotonic()


def add_latency_verdict(v, skipped: int, window: int) -> None:
    """WARN for samples the controller did not decide in the last period (module latency)."""
    if skipped:
        v.add(
            Level.WARN,
            f'{skipped} sample(s) found undecided in the last period (the controller skipped '
            f'them, was absent, or decided more than {window} samples late)',
        )


def lifetime_values(node) -> list:
    """Key/values of the node's life counters (``counters()``: they survive clock resets)."""
    return [
        (f'lifetime {key}', value)
        for key, value in node.counters().items()
        if key.endswith('_total') or key in ('timeline_restarts', 'resyncs', 'stale_episodes')
    ]


# ---- controller ---------------------------------------------------------------------------------
def controller_diagnostics(node) -> DiagnosticsPublisher:
    """Report ``controller: control``: triggers, updates saved, rejections, stale estimates."""
    deltas = Deltas()

    def report() -> Report:
        ctrl = node.ctrl
        sref = node.speed_ref
        triggers = ctrl.trigger_count
        first, last = node.first_k, node.last_k
        samples = last - first + 1 if first is not None and last >= first else 0
        d = deltas(
            {
                'samples': samples,
                'triggers': triggers,
                'saturated': ctrl.saturation_count,
                'non_finite': ctrl.non_finite_count,
                'stale': node.stale_samples,
                **{f'rejected {c}': n for c, n in node.rejects.counts.items()},
                'references rejected': sref.rejects.total if sref is not None else 0,
                'clock_contests': node.fault_counts['clock_contested'],
            }
        )
        rate = None
        if d['samples']:
            rate = d['triggers'] / d['samples'] * node.fs
        values = [
            ('samples in this timeline', samples),
            ('triggers', triggers),
            ('commands sent (since start)', node.totals['commands']),
            ('trigger rate', rate, 'Hz'),
            ('updates saved', None if not samples else 100.0 * (1.0 - triggers / samples), '%'),
            ('held u_q', ctrl.trigger.u, 'V'),
            ('m', node.params['m'], 'V'),
            ('saturated samples', ctrl.saturation_count),
            ('non-finite candidates', ctrl.non_finite_count),
            ('stale-estimate samples', node.stale_samples),
            ('estimates stale', node.estimates_stale),
            ('estimate loss policy', node.params['estimate_loss_policy']),
            ('schedule on ROS time', node.schedule.on_ros_time),
            ('measurements without a command subscriber', node.no_command_subscriber),
            ('re-offered samples', node.reoffers),
            ('active', node.active),
            ('samples while inactive', node.inactive_samples),
        ] + reject_values(node.rejects.counts)
        if sref is not None:  # the run-time speed reference (nodes/speed_reference.py)
            w = node.w_ref
            values += [
                ('speed reference', None if w is None else w * 30.0 / math.pi, 'rpm'),
                ('speed reference source', sref.source),
                ('speed references pending', sref.ref.pending),
            ] + [(f'reference rejected {c}', n) for c, n in sorted(sref.rejects.counts.items())]
        values += lifetime_values(node)
        values += [
            ('input fault', node.fault or 'none'),
            ('input faults (writers)', node.fault_counts['writer']),
            ('input faults (clock contested)', node.fault_counts['clock_contested']),
            ('samples during input faults', node.fault_samples),
        ]
        values += node.meas_writer.values('joint_states') + node.est_writer.values('estimates')
        if node.state is not None:
            values.append(('controller_state every', node.state.every, 'samples'))
        if first is None and not node.fault:
            if node.no_command_subscriber:  # measurements arrive, but nobody to command
                return Report(Level.STALE, 'waiting for a u_q_command subscriber', values)
            return Report(
                Level.STALE, 'waiting for joint_states and disturbance_estimates', values
            )
        if first is not None and last < first and not node.fault:  # no estimates yet
            if node.sub_est.get_publisher_count() < 1:
                why = 'no publisher matched (observer missing or not discovered)'
            else:
                why = 'none received for the samples taken'
            return Report(Level.STALE, f'waiting for disturbance_estimates: {why}', values)
        v = Verdict()
        add_writer_verdict(v, node.meas_writer, Level.ERROR)
        add_writer_verdict(v, node.est_writer, Level.ERROR)
        if node.fault:
            v.add(Level.ERROR, f'input fault (no command, no liveliness): {node.fault}')
        elif d['clock_contests']:
            v.add(Level.ERROR, f"sample clock contested {d['clock_contests']} time(s)")
        if not node.active:
            v.add(Level.WARN, 'not active: no commands sent (ros2 lifecycle set, activate)')
        rejected = rejected_in(d)
        if any(rejected.values()):
            v.add(Level.WARN, rejected_text(rejected))
        if d['references rejected']:
            v.add(
                Level.WARN,
                f"rejected {d['references rejected']} speed reference(s) in the last period "
                '(the reference in force stays)',
            )
        if node.estimates_stale:
            v.add(
                Level.WARN,
                'disturbance estimates stale: policy ' + node.params['estimate_loss_policy'],
            )
        elif d['stale']:
            v.add(Level.WARN, f'{d.stale} sample(s) without fresh estimates in the last period')
        if d['non_finite']:
            v.add(Level.WARN, f'{d.non_finite} non-finite candidate(s): the last command held')
        if d['saturated']:
            v.add(Level.WARN, f'command saturated at the voltage limit in {d.saturated} samples')
        return v.report('tracking', values)

    return DiagnosticsPublisher(node, 'control', report, node.diagnostics_period_s)


# ---- observer -----------------------------------------------------------------------------------
def observer_diagnostics(node) -> DiagnosticsPublisher:
    """Report ``observer: estimates``: samples, missed samples, rejections by cause, rate."""
    deltas = Deltas()
    rate = Rate()

    def report() -> Report:
        d = deltas(
            {
                'missed': node.missed_samples,
                **{f'rejected {c}': n for c, n in node.rejects.counts.items()},
            }
        )
        values = [
            ('samples', node.samples),
            ('sample rate', rate(node.samples, _monotonic_s()), 'samples/s'),
            ('missed samples', node.missed_samples),
        ] + reject_values(node.rejects.counts)
        values += lifetime_values(node)
        values += node.meas_writer.values('joint_states')
        w = node.meas_writer
        if node.samples == 0 and not node.rejects.total and not w.fault and not w.rejected:
            return Report(Level.STALE, 'waiting for joint_states', values)
        v = Verdict()
        add_writer_verdict(v, w, Level.ERROR)
        rejected = rejected_in(d)
        if any(rejected.values()):
            v.add(Level.WARN, rejected_text(rejected))
        if d['missed']:
            v.add(Level.WARN, f'{d.missed} sample(s) missed in the last period (held inputs)')
        return v.report('estimating', values)

    return DiagnosticsPublisher(node, 'estimates', report, node.diagnostics_period_s)


# ---- plant --------------------------------------------------------------------------------------
def plant_diagnostics(node) -> DiagnosticsPublisher:
    """Report ``plant: drive``: liveliness, clips, trip, RTF, paced decision latency."""
    deltas = Deltas()
    rtf = Rate()

    def report() -> Report:
        pl = node.plant
        d = deltas(
            {
                'clipped': pl.voltage_clipped,
                'lost': node.controller_lost,
                'commands_lost': node.commands_lost,
                'skipped': node.latency.skipped,
            }
        )
        sim_s = node.k / node.fs
        values = [
            ('time mode', node.params['time_mode']),
            ('sample', node.k),
            ('simulated time', sim_s, 's'),
            ('real-time factor', rtf(sim_s, _monotonic_s())),
            ('commands received', node.commands_received),
            ('controller triggers', node.decided_triggers),
            ('controller alive', node.controller_alive),
            ('liveliness losses', node.controller_lost),
            ('commands lost', node.commands_lost),
            ('voltage clipped samples', pl.voltage_clipped),
            ('over-current trip', pl.tripped),
            ('trip level', pl.trip_current, 'A'),
            ('u_q in force', node.u_q, 'V'),
        ]
        if pl.tripped:
            values += [('trip time', pl.trip_time_s, 's'), ('trip i_q', pl.trip_i_q_a, 'A')]
        if node.lag_last is not None:
            values.append(('controller lag', node.lag_last, 'samples'))
        if not node.lockstep:
            values += latency_values(node.latency)
        values += node.command_writer.values('command')
        v = Verdict()
        add_writer_verdict(v, node.command_writer, Level.ERROR)
        if pl.tripped:
            v.add(
                Level.ERROR,
                f'over-current trip at t = {pl.trip_time_s:.6f} s (|i_q| = '
                f'{abs(pl.trip_i_q_a):.2f} A > {pl.trip_current:.2f} A): '
                'latched off (drive disabled, coasting)',
            )
        if node.controller_lost and not node.controller_alive:
            v.add(
                Level.WARN,
                f'controller lost (liveliness, {node.controller_lost} loss(es)): '
                'drive disabled (coasting) until a command arrives',
            )
        elif d['lost']:
            v.add(Level.WARN, f'{d.lost} liveliness loss(es) in the last period')
        if d['commands_lost']:
            v.add(Level.WARN, f'{d.commands_lost} command(s) lost in transport')
        if d['clipped']:
            v.add(Level.WARN, f'u_q clipped to the drive limit in {d.clipped} samples')
        add_latency_verdict(v, d['skipped'], node.latency.window)
        if not node._started and not v.reasons:
            return Report(Level.STALE, 'waiting for observer and controller', values)
        return v.report('finished' if node.finished else 'running', values)

    diag = DiagnosticsPublisher(
        node, 'drive', report, node.diagnostics_period_s, hardware_id=PLANT_HARDWARE_ID
    )
    _force_on_lost(node.liveliness, diag)
    return diag


def _force_on_lost(liveliness, diag) -> None:
    """Publish the status at once when the controller is lost (the liveliness callback)."""
    on_lost = liveliness.on_lost

    def on_lost_and_report():
        on_lost()
        diag.force_update()

    liveliness.on_lost = on_lost_and_report


# ---- bridge -------------------------------------------------------------------------------------
def bridge_diagnostics(node) -> DiagnosticsPublisher:
    """Report ``bridge: serial link``: link state, drops, timeouts, line rate, lag, latency."""
    from .lifecycle import state_label
    from ..simplefoc import link as L
    from ..simplefoc.protocol import MALFORMED
    from ..simplefoc.protocol import OUT_OF_RANGE
    from ..simplefoc.protocol import PARTIAL

    link = node.link
    deltas = Deltas()
    line_rate = Rate()
    last_error = {'text': None}
    on_event = link.on_event

    def on_event_kept(level: str, text: str) -> None:  # the link's thread
        if level == 'error' or (level == 'warning' and link.state != L.RUNNING):
            last_error['text'] = text
        on_event(level, text)

    link.on_event = on_event_kept

    def report() -> Report:
        dropped = link.dropped
        d = deltas(
            {
                'partial': dropped[PARTIAL],
                'malformed': dropped[MALFORMED],
                'out_of_range': dropped[OUT_OF_RANGE],
                'echo': link.echo_timeouts,
                'status': link.status_timeouts,
                'sample': link.sample_timeouts,
                'targets_dropped': link.targets_dropped,
                'device_errors': link.device_errors,
                'lost': node.liveliness.lost,
                'lag_warnings': link.lag_warnings,
                'skipped': 0 if node.latency is None else node.latency.skipped,
            }
        )
        timeline = node.timeline
        lag_ms, max_lag_ms = timeline.take_lag_ms()
        lifecycle_state = state_label(node)
        values = [
            ('lifecycle state', lifecycle_state),
            ('link state', link.state),
            ('port', link.port),
            ('baud rate', link.baud_rate, 'bit/s'),
            ('connections', link.connections),
            ('connect failures', link.connect_failures),
            ('serial errors', link.serial_errors),
            ('reconfigurations', link.reconfigurations),
            ('samples', link.samples),
            ('line rate', line_rate(link.samples, _monotonic_s()), 'lines/s'),
            ('line rate at connection', link.measured_rate_hz, 'lines/s'),
            ('stamp lag', lag_ms, 'ms'),
            ('stamp lag max in period', max_lag_ms, 'ms'),
            ('lag warnings', link.lag_warnings),
            ('dropped partial', dropped[PARTIAL]),
            ('dropped malformed', dropped[MALFORMED]),
            ('dropped out_of_range', dropped[OUT_OF_RANGE]),
            ('echo timeouts', link.echo_timeouts),
            ('status timeouts', link.status_timeouts),
            ('sample timeouts', link.sample_timeouts),
            ('targets sent', link.targets_sent),
            ('target echoes', link.target_acks),
            ('targets dropped', link.targets_dropped),
            ('device errors', link.device_errors),
            ('safe stops', link.safe_stops),
            ('drive faults', link.drive_faults),
            ('board watchdog', link.board_watchdog_ms, 'ms'),
            ('keep-alives sent', link.keepalives_sent),
            ('board watchdog trips', link.watchdog_trips),
            ('motor enabled', link.motor_enabled),
            ('controller alive', node.liveliness.alive),
            ('liveliness losses', node.liveliness.lost),
            ('commands received', node.commands_received),
            ('commands rejected', node.commands_rejected),
            ('commands while inactive', node.commands_inactive),
            ('timeline connection', timeline.connection),
        ]
        if node.latency is not None:
            values += latency_values(node.latency)
        if link.fault_reason:
            values.append(('drive fault', link.fault_reason))
        values += node.command_writer.values('command')
        v = Verdict()
        add_writer_verdict(v, node.command_writer, Level.ERROR)
        state = link.state
        if state == L.FAULT:
            v.add(Level.ERROR, f'drive fault latched: {link.fault_reason}; restart the bridge')
        elif lifecycle_state in ('unconfigured', 'finalized'):  # the port is closed
            if node.configure_failure:
                v.add(Level.ERROR, f'configure failed: {node.configure_failure}; port closed')
            else:
                return Report(Level.STALE, f'{lifecycle_state}: port closed', values)
        elif state == L.DISCONNECTED:
            if link.connections == 0 and link.connect_failures == 0:
                return Report(Level.STALE, f'opening {link.port}', values)
            v.add(
                Level.ERROR,
                'board disconnected (' + (last_error['text'] or 'no port') + '); reconnecting',
            )
        elif state == L.CONFIGURING:
            v.add(Level.WARN, f'configuring the board (connection {link.connections + 1})')
        elif state == L.CLOSED:
            v.add(Level.WARN, 'link closed (the bridge is stopping)')
        elif state == L.CONFIGURED and not node.active:
            return Report(Level.OK, 'inactive: board configured, motor disabled', values)
        elif state == L.CONFIGURED:
            return Report(
                Level.STALE,
                'active: motor enabled once the observer and controller are there',
                values,
            )
        if link.watchdog_checked and link.board_watchdog_ms is None:
            v.add(
                Level.WARN,
                'the board has no command watchdog (require_board_watchdog: false): the motor '
                'keeps its last target if this host stops',
            )
        dropped_now = d['partial'] + d['malformed'] + d['out_of_range']
        if dropped_now:
            parts = ', '.join(
                f'{c}={d[c]}' for c in ('partial', 'malformed', 'out_of_range') if d[c]
            )
            v.add(Level.WARN, f'{dropped_now} monitoring line(s) dropped ({parts})')
        timeouts = d['echo'] + d['status'] + d['sample']
        if timeouts:
            v.add(
                Level.WARN,
                f'timeouts in the last period: echo={d.echo}, status={d.status}, '
                f'sample={d.sample} (the board was configured again)',
            )
        if node.liveliness.lost and not node.liveliness.alive:
            v.add(Level.WARN, 'controller lost (liveliness): motor disabled until a command')
        elif d['lost']:
            v.add(Level.WARN, f'{d.lost} liveliness loss(es) in the last period')
        if d['targets_dropped'] and state == L.RUNNING:
            v.add(Level.WARN, f'{d.targets_dropped} target(s) dropped')
        if d['device_errors']:
            v.add(Level.WARN, f"{d['device_errors']} 'err' repl(ies) from the board")
        if d['lag_warnings']:
            v.add(Level.WARN, f'{d.lag_warnings} sample(s) far from their stamps')
        if node.latency is not None:
            add_latency_verdict(v, d['skipped'], node.latency.window)
        return v.report(f'running (connection {link.connections})', values)

    diag = DiagnosticsPublisher(
        node, 'serial link', report, node.diagnostics_period_s, hardware_id=link.port
    )
    _force_on_lost(node.liveliness, diag)
    return diag
