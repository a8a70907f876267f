# SPDX-FileCopyrightText: 2026 nt_event_control maintainers
# SPDX-License-Identifier: Apache-2.0

"""
Checking what arrives on the loop's topics before any of it reaches the core.

Shared by the observer and controller nodes, written for a publisher that is broken or hostile:

* **parsing** of ``joint_states`` by joint name and of ``disturbance_estimates`` by label, from
  the bytes a raw subscription delivers (:func:`read_measurement`, :func:`read_estimates`: the
  contract's own layout through :mod:`.wire`, anything else through rclpy's deserializer and
  the same checks), with stamps checked (``nanosec < 1e9``, ``sec >= 0``) and values checked
  for finiteness *and* plausibility against the bounds of :mod:`..core.plausibility` (a finite
  1e308 is rejected, -0.0 becomes 0.0);
* **the sample clock** (:class:`SampleClock`): the rules of the topic contract
  (:mod:`.contract`): duplicates and reordering are rejected; a stamp more than
  ``max_gap_samples`` ahead of the last accepted sample, or far behind it (a restart), is
  rejected too, and becomes a timeline break (resync or restart) only when
  ``TIMELINE_CONFIRM_MESSAGES`` consecutive consistent messages confirm it; so one message can
  neither reset a node nor lock the real data out, and no message costs more than
  ``max_gap_samples`` observer steps;
* **pairing** of measurements and estimates in the controller (:class:`Pairing`), keyed by
  the measurement clock, in bounded stores;
* per-cause **rejection counters** with throttled warnings (:class:`RejectCounter`,
  :class:`ThrottledLog`); anything echoed from a message is cut to ``ECHO_CHARS``.

Nothing that fails a check is ever passed on, so it can never produce an actuation message.
"""

from __future__ import annotations

from collections import Counter
import math
import time

from .contract import AHEAD_OF_SAMPLE_CLOCK
from .contract import ESTIMATES_AHEAD_SAMPLES
from .contract import sample_index
from .contract import stamp_problem
from .contract import stamp_to_ns
from .contract import stamp_values_problem
from .contract import TIMELINE_CONFIRM_MESSAGES
from .wire import decode
from .wire import DecodeError
from ..core.errors import ParameterError


# rejection causes (the keys of RejectCounter.counts)
NON_FINITE = 'non_finite'
IMPLAUSIBLE = 'implausible'
BAD_LAYOUT = 'bad_layout'
BAD_STAMP = 'bad_stamp'
OUT_OF_ORDER = 'duplicate_or_out_of_order'
CLOCK_RESET = 'clock_jumped_back'
AHEAD = AHEAD_OF_SAMPLE_CLOCK

# at most this many characters of anything taken from a message go into a log line
ECHO_CHARS = 80


def echo(value) -> str:
    """Return ``value`` (repr of a non-string) cut to ECHO_CHARS characters for a log line."""
    text = value if isinstance(value, str) else repr(value)
    if len(text) <= ECHO_CHARS:
        return text
    return text[: ECHO_CHARS - 3] + '...'


def _echo_names(names) -> str:
    """Return the first names of a message, each cut (never the repr of all of them)."""
    shown = ', '.join(echo(repr(n[:ECHO_CHARS])) for n in list(names[:3]))
    more = f', ... {len(names)} names' if len(names) > 3 else ''
    return echo(f'[{shown}{more}]')


class Reject(Exception):
    """A message that must not be used; ``cause`` is one of the constants above."""

    def __init__(self, cause: str, detail: str = ''):
        super().__init__(detail or cause)
        self.cause = cause


def parse_sample(stamp, fs: float) -> int:
    """Return the sample index of a ``header.stamp``; Reject(BAD_STAMP) for a malformed one."""
    problem = stamp_problem(stamp)
    if problem:
        raise Reject(BAD_STAMP, problem)
    return sample_index(stamp_to_ns(stamp), fs)


def parse_stamp_values(sec: int, nanosec: int, fs: float) -> int:
    """:func:`parse_sample` of a stamp given as (sec, nanosec)."""
    problem = stamp_values_problem(sec, nanosec)
    if problem:
        raise Reject(BAD_STAMP, problem)
    return sample_index(sec * 1_000_000_000 + nanosec, fs)


def _checked(name: str, value: float, limit: float, unit: str) -> float:
    if not math.isfinite(value):
        raise Reject(NON_FINITE, f'non-finite {name} {value}')
    if abs(value) > limit:
        raise Reject(
            IMPLAUSIBLE, f'implausible {name} {value:.6g} {unit} (|{name}| <= {limit:.6g})'
        )
    return value + 0.0  # -0.0 -> 0.0


def parse_measurement(msg, joint: str, limits) -> tuple[float, float, float]:
    """
    (speed [rad/s], i_q [A], applied u_q [V]) from a contract ``joint_states`` message.

    Entries are found by name (``joint`` and ``joint + "_u_q"``), not by position.  Both nodes
    require both entries (the controller does not use u_q, but a message without it, or with a
    NaN there, is a broken publisher all the same, and both nodes must accept the same
    messages so that their sample clocks agree).  ``limits``: a
    :class:`..core.plausibility.MeasurementLimits`.
    """
    names = msg.name
    joint_u = joint + '_u_q'
    try:
        if len(names) >= 2 and names[0] == joint and names[1] == joint_u:
            i, j = 0, 1
        else:
            i = names.index(joint)
            j = names.index(joint_u)
        speed = msg.velocity[i]
        i_q = msg.effort[i]
        u_q = msg.effort[j]
    except (ValueError, IndexError):
        raise Reject(
            BAD_LAYOUT,
            f'joint_states lacks {echo(joint)}/{echo(joint_u)} entries with velocity/effort '
            f'(names {_echo_names(names)})',
        ) from None
    return (
        _checked('speed', speed, limits.speed_rad_s, 'rad/s'),
        _checked('i_q', i_q, limits.current_a, 'A'),
        _checked('u_q', u_q, limits.voltage_v, 'V'),
    )


def parse_estimates(msg, labels: list[str], limits: list[float]) -> list[float]:
    """
    Return the estimate values of a ``disturbance_estimates`` message.

    The layout is checked against ``labels``, each value against its bound in ``limits``
    (:func:`..core.plausibility.estimate_limits`).
    """
    values = msg.position
    if len(values) != len(labels) or (len(msg.name) and list(msg.name) != labels):
        raise Reject(
            BAD_LAYOUT,
            f'estimates {_echo_names(msg.name)} x {len(values)} values, expected {labels!r}',
        )
    return [_checked(n, v, lim, '') for n, v, lim in zip(labels, values, limits)]


def _decoded(layout, raw: bytes, topic: str):
    try:
        return decode(layout, raw)
    except DecodeError as err:
        raise Reject(BAD_LAYOUT, f'{topic}: {err}') from None


def read_measurement(raw: bytes, layout, joint: str, limits, fs: float) -> tuple:
    """
    Return (sec, nanosec, k, speed, i_q, u_q) of a ``joint_states`` message as received raw.

    ``layout``: :func:`.wire.measurement_layout` of ``joint``.  The same values and the same
    rejections as :func:`parse_sample` and :func:`parse_measurement` of the deserialized message
    (in the same order: stamp, layout, speed, i_q, u_q); bytes of the contract's layout (the
    names in order, two entries each) skip the deserializer.
    """
    v = layout.unpack(raw)
    if v is None:
        msg = _decoded(layout, raw, 'joint_states')
        sec, nanosec = msg.header.stamp.sec, msg.header.stamp.nanosec
        k = parse_sample(msg.header.stamp, fs)
        return (sec, nanosec, k) + parse_measurement(msg, joint, limits)
    sec, nanosec, _, _, speed, _, i_q, u_q = v
    return (
        sec,
        nanosec,
        parse_stamp_values(sec, nanosec, fs),
        _checked('speed', speed, limits.speed_rad_s, 'rad/s'),
        _checked('i_q', i_q, limits.current_a, 'A'),
        _checked('u_q', u_q, limits.voltage_v, 'V'),
    )


def read_estimates(raw: bytes, layout, labels: list[str], limits: list[float], fs: float):
    """
    Return (k, estimates) of a ``disturbance_estimates`` message as received raw.

    ``layout``: :func:`.wire.estimates_layout` of ``labels``.  The same values and rejections as
    :func:`parse_sample` and :func:`parse_estimates` of the deserialized message.
    """
    v = layout.unpack(raw)
    if v is None:
        msg = _decoded(layout, raw, 'disturbance_estimates')
        k = parse_sample(msg.header.stamp, fs)
        return k, parse_estimates(msg, labels, limits)
    k = parse_stamp_values(v[0], v[1], fs)
    return k, [_checked(n, x, lim, '') for n, x, lim in zip(labels, v[2:], limits)]


MAX_GAP_LIMIT = 10_000


def check_max_gap(value) -> int:
    """Check ``max_gap_samples``: an integer in 1..MAX_GAP_LIMIT (the work per message)."""
    if isinstance(value, bool) or not isinstance(value, int) or not 1 <= value <= MAX_GAP_LIMIT:
        raise ParameterError(
            'max_gap_samples',
            f'must be an integer in 1..{MAX_GAP_LIMIT} (the most observer steps one message may '
            f'cost), got {value!r}',
        )
    return value


# verdicts of SampleClock.admit
NEXT = 'next'  # the next sample of the timeline (possibly after a gap <= max_gap_samples)
START = 'start'  # the first sample of a timeline: the node's first, or a confirmed restart
RESYNC = 'resync'  # a confirmed break (ahead, or a little back): the timeline goes on from here


class SampleClock:
    """
    The sample clock of one topic: the last accepted sample index and the contract's rules.

    :meth:`admit` accepts a sample k (returning a verdict and the gap from the last one) or
    raises Reject.  Accepted at once: 1 <= k - last <= ``max_gap``.  Every other stamp is a
    possible timeline break, rejected and counted by what it is:

    * k <= last, at most ``reset_samples`` back: ``duplicate_or_out_of_order``;
    * more than ``reset_samples`` back: ``clock_jumped_back`` (a restarted simulation?);
    * more than ``max_gap`` ahead: ``ahead_of_sample_clock``;

    and adopted only when ``confirm`` consecutive consistent messages (each 0..``max_gap``
    samples after the one before, with no accepted message between) agree: the confirming
    message is then accepted as START (far back: a new timeline) or RESYNC (ahead, or a little
    back: the timeline goes on from there).  So a stream that pushed the clock away (a hostile
    timeline, confirmed or a step ahead within ``max_gap``) loses it again to the real stream
    after ``confirm`` of its messages, and interleaved streams never take turns: the accepted
    messages of the one keep ending the chains of the other.
    """

    def __init__(self, reset_samples: int, max_gap: int, confirm: int = TIMELINE_CONFIRM_MESSAGES):
        self.reset_samples = int(reset_samples)
        self.max_gap = int(max_gap)
        self.confirm = int(confirm)
        self.last = None
        self._chain = None  # [last sample of the candidate chain, messages in it]
        self.starts = 0  # timelines started (the first, then each confirmed restart)
        self.resyncs = 0  # confirmed breaks that did not restart the timeline

    def admit(self, k: int) -> tuple[str, int]:
        """Return (NEXT, gap), (START, 0) or (RESYNC, gap) for sample k, or raise Reject."""
        last = self.last
        if last is None:
            self.last, self._chain = k, None
            self.starts += 1
            return START, 0
        gap = k - last
        if 0 < gap <= self.max_gap:
            self.last, self._chain = k, None
            return NEXT, gap
        chain = self._chain
        # a repeat counts (0 samples after): a restarted lockstep plant sends its sample 0 once
        # and then only offers it again until it is decided
        if chain is not None and 0 <= k - chain[0] <= self.max_gap:
            chain[0] = k
            chain[1] += 1
        else:
            chain = self._chain = [k, 1]
        if chain[1] >= self.confirm:
            self.last, self._chain = k, None
            if gap < -self.reset_samples:
                self.starts += 1
                return START, 0
            self.resyncs += 1
            return RESYNC, gap
        if gap > 0:
            raise Reject(
                AHEAD,
                f'sample {k} is {gap} samples ahead of the sample clock (last {last}, '
                f'max_gap_samples {self.max_gap}); {self.confirm} consecutive messages make it a '
                f'resync',
            )
        if gap >= -self.reset_samples:
            raise Reject(OUT_OF_ORDER, f'sample {k} not after {last}')
        raise Reject(
            CLOCK_RESET,
            f'sample {k} is {-gap} samples before the last one ({last}); {self.confirm} '
            f'consecutive messages make it a restart',
        )

    def restart(self) -> None:
        """Forget the timeline: the next message starts one."""
        self.last, self._chain = None, None


CLOCK_CAUSES = (OUT_OF_ORDER, CLOCK_RESET, AHEAD)
# clock rejections that make the clock contested: more than two timeline breaks in a row cost
# (each break is rejected TIMELINE_CONFIRM_MESSAGES - 1 times before it is confirmed)
CONTEST_STRIKES = 2 * TIMELINE_CONFIRM_MESSAGES + 1
CONTEST_CLEAR_MESSAGES = 10  # consecutive accepted messages that end a contest


class ClockContest:
    """
    Whether the sample clock is contested: stamps of more than one stream (stamp capture).

    One stream keeps its stamps in order, so rejections of the clock (``CLOCK_CAUSES``: repeats
    and steps back, jumps far back, stamps ahead) are rare and isolated.  Stamps of two streams
    keep producing them: a writer running ahead of the real samples takes the clock and every
    real sample is rejected.  Contested: ``strikes`` clock rejections with fewer than ``clear``
    consecutive accepted messages between any two; it ends after ``clear`` consecutive accepted
    messages with no clock rejection between (one consistent stream, confirmed).
    """

    def __init__(self, strikes: int = CONTEST_STRIKES, clear: int = CONTEST_CLEAR_MESSAGES):
        self.strikes_needed, self.clear = int(strikes), int(clear)
        self.contested = False
        self.episodes = 0  # contests begun
        self._strikes = 0
        self._clean = 0

    def rejected(self, cause: str) -> bool:
        """Take a rejection; return True when it begins a contest."""
        if cause not in CLOCK_CAUSES:
            return False
        self._clean = 0
        self._strikes += 1
        if not self.contested and self._strikes >= self.strikes_needed:
            self.contested = True
            self.episodes += 1
            return True
        return False

    def accepted(self) -> bool:
        """Take an accepted message; return True when it ends a contest."""
        self._clean += 1
        if self._clean < self.clear:
            return False
        self._strikes = 0
        if self.contested:
            self.contested = False
            return True
        return False


# actions of Pairing.measurement
FRESH = 'fresh'  # decide now with the estimates returned
STALE = 'stale'  # decide now under estimate_loss_policy
WAIT = 'wait'  # kept until its estimates arrive (or the timeline moves on)


class Pairing:
    """
    The controller's pairing of each accepted measurement with the estimates of its sample.

    Everything is keyed by the *measurement* clock (``meas_last``, the last accepted
    measurement):

    * a measurement k is decided with the estimates of sample k when they are there (FRESH),
      without them when none newer than ``timeout`` samples have arrived (STALE), and waits
      otherwise; waiting ones are dropped once a later sample is decided (at most timeout + 1);
    * estimates of a sample not yet measured are kept if they are at most ``ahead`` samples
      ahead of the measurement clock (else ``ahead_of_sample_clock``; and before the first
      measurement only while the store has room), in a store of at most ``cap`` entries;
      estimates of a decided sample only say that the observer is alive (``last_est_k``);
    * estimates equal to those already held or paired for the same sample are a **repeat** (the
      observer answering a re-offer, doc/ros_interface.md): ignored and counted in
      ``repeats``, never rejected, never a second decision.

    An estimates message, whatever its stamp, can therefore neither reset the controller nor
    make it ignore the observer's next estimates.
    """

    def __init__(self, timeout: int, max_gap: int, ahead: int = ESTIMATES_AHEAD_SAMPLES):
        self.timeout = int(timeout)
        self.ahead = int(ahead)
        self.cap = self.ahead + self.timeout + int(max_gap) + 2
        self.repeats = 0  # estimates that repeated ones already held or paired (for the life)
        self.clear()

    def clear(self) -> None:
        """Forget everything tied to the sample clock (start, or a clock reset)."""
        self.meas = {}  # sample -> measurement, waiting for its estimates
        self.est = {}  # sample -> estimates, waiting for its measurement
        self.meas_last = None
        self.first_k = None
        self.last_k = -1  # last decided sample
        self.last_est_k = None  # newest estimates not ahead of the measurement clock
        self._paired = None  # (k, estimates) of the last pair completed

    def resync(self) -> None:
        """Start over after a resync of the clock, keeping estimates that may still pair."""
        est = self.est
        self.clear()
        self.est = est  # the next measurement purges those outside its window

    def measurement(self, k: int, value) -> tuple[str, object]:
        """Take accepted sample k: return (FRESH, estimates), (STALE, None) or (WAIT, None)."""
        self.meas_last = k
        if self.first_k is None:
            self.first_k = k
            self._purge()
        est = self.est.pop(k, None)
        if est is not None:
            self.last_est_k = k
            self._paired = (k, est)
            return FRESH, est
        newest = self.last_est_k if self.last_est_k is not None else self.first_k
        if k - newest > self.timeout:
            return STALE, None
        self.meas[k] = value
        return WAIT, None

    def estimates(self, k: int, est):
        """Take the estimates of sample k: return the measurement they complete (or None)."""
        if (k, est) == self._paired or (k in self.est and self.est[k] == est):
            self.repeats += 1
            return None
        if k <= self.last_k or (self.meas_last is not None and k <= self.meas_last):
            value = self.meas.pop(k, None)
            if value is None and self.last_est_k is not None and k <= self.last_est_k:
                raise Reject(OUT_OF_ORDER, f'estimates of sample {k} not after {self.last_est_k}')
            self.last_est_k = k if self.last_est_k is None else max(self.last_est_k, k)
            if value is not None:
                self._paired = (k, est)
            return value
        if self.meas_last is not None and k - self.meas_last > self.ahead:
            raise Reject(
                AHEAD,
                f'estimates of sample {k} are {k - self.meas_last} samples ahead of the '
                f'measurement clock ({self.meas_last}; at most {self.ahead})',
            )
        if k in self.est:
            raise Reject(OUT_OF_ORDER, f'estimates of sample {k} again')
        if len(self.est) >= self.cap:
            self._purge()
            if len(self.est) >= self.cap:
                raise Reject(
                    AHEAD, f'estimates of sample {k}: {self.cap} already wait for a measurement'
                )
        self.est[k] = est
        return None

    def decided(self, k: int) -> None:
        """Sample k was decided: drop what waits for older samples."""
        self.last_k = k
        if self.meas:
            self.meas = {j: v for j, v in self.meas.items() if j > k}
        self.est.pop(k, None)

    def _purge(self) -> None:
        """Drop estimates that can no longer pair (decided samples, beyond the window)."""
        lo = self.last_k
        hi = math.inf if self.meas_last is None else self.meas_last + self.ahead
        lo = max(lo, -1 if self.first_k is None else self.first_k - 1)
        self.est = {j: v for j, v in self.est.items() if lo < j <= hi}


class ThrottledLog:
    """
    Log lines at most once per ``period_s`` per cause; the next line says how many were held back.

    For everything a stream of messages can trigger over and over (clock resets, stale
    estimates), so that no input can flood the log.
    """

    def __init__(self, logger, period_s: float = 1.0):
        self.logger = logger
        self.period_s = period_s
        self._last: dict = {}
        self._held: Counter = Counter()

    def __call__(self, level: str, cause: str, text: str) -> None:
        now = time.monotonic()
        if now - self._last.get(cause, -math.inf) < self.period_s:
            self._held[cause] += 1
            return
        self._last[cause] = now
        held = self._held.pop(cause, 0)
        if held:
            text += f' ({held} more like this in the last {self.period_s:g} s not logged)'
        # one call site per severity: rclpy refuses a call site whose severity changes
        if level == 'error':
            self.logger.error(text)
        elif level == 'warning':
            self.logger.warning(text)
        else:
            self.logger.info(text)


class RejectCounter:
    """Counts rejections by cause and warns at most once per ``period_s`` per cause."""

    def __init__(self, logger, period_s: float = 1.0):
        self.counts: Counter = Counter()
        self.logger = logger
        self.period_s = period_s
        self._last_warned: dict = {}

    def __call__(self, err: Reject, topic: str) -> None:
        self.counts[err.cause] += 1
        now = time.monotonic()
        if now - self._last_warned.get(err.cause, -math.inf) >= self.period_s:
            self._last_warned[err.cause] = now
            self.logger.warning(
                f'rejected {topic}: {str(err)[: 4 * ECHO_CHARS]} ({err.cause}, '
                f'{self.counts[err.cause]} so far)'
            )

    @property
    def total(self) -> int:
        return sum(self.counts.values())

    def as_dict(self, prefix: str = 'rejected_') -> dict:
        """Return the counts as ``{prefix + cause: n}`` plus ``prefix + 'total'``."""
        out = {prefix + c: n for c, n in sorted(self.counts.items())}
        out[prefix + 'total'] = self.total
        return out

    def text(self) -> str:
        return ', '.join(f'{c}={n}' for c, n in sorted(self.counts.items())) or 'none'
