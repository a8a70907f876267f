# SPDX-FileCopyrightText: 2026 nt_event_control maintainers
# SPDX-License-Identifier: Apache-2.0

"""
Real-time options of a node process: SCHED_FIFO priority, CPU affinity, locked memory.

Three node parameters (read at start; every node declares them, :func:`declare_realtime`; the
runner applies them once the node is built, :func:`apply_to_nodes`):

* ``realtime_priority`` (integer, 0 = off, 1..99): run the process's threads under ``SCHED_FIFO``
  at this priority (Linux; a higher number runs first; the kernel's own threaded IRQs sit at 50);
* ``cpu_affinity`` (integer list, empty = off): the CPUs the threads may run on;
* ``lock_memory`` (bool): ``mlockall(MCL_CURRENT | MCL_FUTURE | MCL_ONFAULT)``: no page of the
  process is ever paged out; a page is locked when it is first touched, so a page the process has
  never used still faults once.  Without ``MCL_ONFAULT`` (kernels before 4.4: the fallback) every
  mapped page is made resident at once: measured, a 0.4 s stall of the node process after it
  became discoverable (the loop's first samples wait) and +420 MB resident per node process (thread
  stacks, heaps, library mappings), for no measured gain in steady state.

What is covered.  The call is made after the node is built, on **every thread the process has
then** (``/proc/self/task``): the executor's (main) thread, the threads Fast DDS created for the
node's participant (reception per transport, events, discovery, the shared-memory watchdog),
rclpy's, and the bridge's serial reader when ``autostart`` started it.  Threads created later
inherit policy, priority and affinity from the thread that creates them (Linux; glibc's threads
default to ``PTHREAD_INHERIT_SCHED``), so a serial reader started by a later ``configure`` and
the threads Fast DDS starts for a new transport are covered too, and ``MCL_FUTURE`` covers later
mappings.  Not covered: other processes (each node process applies its own parameters, so give
observer and controller theirs too), kernel work on the loop's behalf (network softirqs, the
USB-serial driver, its IRQ thread: ``chrt`` / ``irqbalance`` settings of the host), and a Fast
DDS thread whose XML profile sets its own ``<thread_settings>`` (it overrides what it inherited).

Where the system does not permit an option (no ``CAP_SYS_NICE`` and ``RLIMIT_RTPRIO`` below the
priority; a container without real-time budget; a CPU outside the process's cpuset; no
``CAP_IPC_LOCK`` and a finite ``RLIMIT_MEMLOCK``) the node logs one warning line naming the
parameter and what would permit it, and runs without that option: never a failure.  Memory is
not locked against a finite ``RLIMIT_MEMLOCK`` at all: with ``MCL_FUTURE`` every later
allocation beyond the limit would fail, so the node would die later rather than now.
"""

from __future__ import annotations

import ctypes
import errno
import os
import resource
from typing import Callable
from typing import NamedTuple

from rcl_interfaces.msg import IntegerRange
from rcl_interfaces.msg import ParameterDescriptor
from rcl_interfaces.msg import ParameterType
from rclpy.exceptions import ParameterUninitializedException
from rclpy.parameter import Parameter

from .parameters import declare_node_parameter
from .parameters import StartupError


PRIORITY = 'realtime_priority'
AFFINITY = 'cpu_affinity'
LOCK_MEMORY = 'lock_memory'
NAMES = (PRIORITY, AFFINITY, LOCK_MEMORY)
MAX_PRIORITY = 99  # SCHED_FIFO's range on Linux is 1..99
MAX_CPU = 1023  # CPU_SETSIZE - 1
MCL_CURRENT, MCL_FUTURE, MCL_ONFAULT = 1, 2, 4
CAP_IPC_LOCK, CAP_SYS_NICE = 14, 23  # bits of CapEff (linux/capability.h)


class RealtimeSettings(NamedTuple):
    """The three options, checked: 0 / () / False mean off."""

    priority: int = 0
    cpus: tuple = ()
    lock_memory: bool = False

    @property
    def off(self) -> bool:
        return not (self.priority or self.cpus or self.lock_memory)


OFF = RealtimeSettings()


def check(priority, cpus, lock_memory) -> RealtimeSettings:
    """Return the settings; StartupError naming the parameter for a value out of its rules."""
    if isinstance(priority, bool) or not isinstance(priority, int):
        raise StartupError(f"parameter '{PRIORITY}': must be an integer, got {priority!r}")
    if not 0 <= priority <= MAX_PRIORITY:
        raise StartupError(
            f"parameter '{PRIORITY}': must be 0 (off) or a SCHED_FIFO priority 1..{MAX_PRIORITY}, "
            f'got {priority}'
        )
    cpus = list(cpus or ())
    bad = [c for c in cpus if isinstance(c, bool) or not isinstance(c, int)]
    if bad:
        raise StartupError(f"parameter '{AFFINITY}': CPU numbers must be integers, got {bad!r}")
    bad = [c for c in cpus if not 0 <= c <= MAX_CPU]
    if bad:
        raise StartupError(
            f"parameter '{AFFINITY}': CPU numbers must be within 0..{MAX_CPU}, got {bad}"
        )
    if len(set(cpus)) != len(cpus):
        raise StartupError(f"parameter '{AFFINITY}': a CPU is listed twice in {cpus}")
    if not isinstance(lock_memory, bool):
        raise StartupError(
            f"parameter '{LOCK_MEMORY}': must be true or false, got {lock_memory!r}"
        )
    return RealtimeSettings(priority, tuple(sorted(cpus)), lock_memory)


def declare_realtime(node) -> RealtimeSettings:
    """Declare the three parameters (read at start) on ``node``; return them, checked."""
    ro = {'read_only': True}
    priority = declare_node_parameter(
        node,
        ParameterDescriptor(
            name=PRIORITY,
            type=ParameterType.PARAMETER_INTEGER,
            description='SCHED_FIFO priority of the process threads, 0 = off (normal policy) '
            f'[1..{MAX_PRIORITY}] (read at start; a warning, not a failure, where not permitted)',
            integer_range=[IntegerRange(from_value=0, to_value=MAX_PRIORITY, step=1)],
            **ro,
        ),
        0,
        f'must be 0 (off) or a SCHED_FIFO priority 1..{MAX_PRIORITY}',
    )
    cpus_descriptor = ParameterDescriptor(
        name=AFFINITY,
        type=ParameterType.PARAMETER_INTEGER_ARRAY,
        description='CPUs the process threads may run on, empty = off (any) (read at start)',
        **ro,
    )
    try:
        node.declare_parameter(AFFINITY, Parameter.Type.INTEGER_ARRAY, cpus_descriptor)
        try:
            cpus = list(node.get_parameter(AFFINITY).value)
        except ParameterUninitializedException:
            cpus = []
    except Exception as err:  # rclpy raises several types for a bad override
        text = str(err).splitlines()[0] if str(err) else type(err).__name__
        raise StartupError(f"parameter '{AFFINITY}': must be a list of CPU numbers ({text})")
    lock = declare_node_parameter(
        node,
        ParameterDescriptor(
            name=LOCK_MEMORY,
            type=ParameterType.PARAMETER_BOOL,
            description='lock the process memory (mlockall current and future) (read at start)',
            **ro,
        ),
        False,
        'must be true or false',
    )
    return check(priority, cpus, lock)


# ---- applying --------------------------------------------------------------------------------
def threads() -> list:
    """Return the thread ids of this process (Linux), else [0] (the calling thread)."""
    try:
        return sorted(int(t) for t in os.listdir('/proc/self/task'))
    except OSError:  # pragma: no cover - not Linux
        return [0]


def capabilities() -> int:
    """Return this process's effective capability bits (0 when they cannot be read)."""
    try:
        with open('/proc/self/status') as f:
            for line in f:
                if line.startswith('CapEff:'):
                    return int(line.split()[1], 16)
    except (OSError, ValueError, IndexError):  # pragma: no cover - not Linux
        pass
    return 0


def _has(cap: int) -> bool:
    return bool(capabilities() >> cap & 1)


def _limit_text(limit: int, scale: int = 1, unit: str = '') -> str:
    if limit == resource.RLIM_INFINITY:
        return 'unlimited'
    return f'{limit // scale}{unit}'


def set_priority(priority: int, tids) -> str | None:
    """SCHED_FIFO at ``priority`` on ``tids``; return None, or why it was refused."""
    if not hasattr(os, 'sched_setscheduler'):  # pragma: no cover - not Linux
        return 'SCHED_FIFO is not available on this platform'
    param = os.sched_param(priority)
    for tid in tids:
        try:
            os.sched_setscheduler(tid, os.SCHED_FIFO, param)
        except ProcessLookupError:  # the thread ended meanwhile
            continue
        except OSError as err:
            rtprio = resource.getrlimit(resource.RLIMIT_RTPRIO)[0]
            cause = (
                'EPERM: no CAP_SYS_NICE and RLIMIT_RTPRIO is '
                f'{_limit_text(rtprio)} (raise it: ulimit -r {priority}, limits.conf rtprio, '
                'or grant CAP_SYS_NICE; in a container also a real-time CPU budget)'
                if err.errno == errno.EPERM
                else f'{errno.errorcode.get(err.errno, err.errno)}: {err.strerror}'
            )
            return f'SCHED_FIFO priority {priority} not permitted ({cause})'
    return None


def set_affinity(cpus, tids) -> str | None:
    """Pin ``tids`` to ``cpus``; return None, or why it was refused."""
    if not hasattr(os, 'sched_setaffinity'):  # pragma: no cover - not Linux
        return 'CPU affinity is not available on this platform'
    allowed = os.sched_getaffinity(0)
    missing = sorted(set(cpus) - allowed)
    if missing:
        return (
            f'CPU(s) {missing} not available to this process (it may run on '
            f'{sorted(allowed)}); affinity left unchanged'
        )
    for tid in tids:
        try:
            os.sched_setaffinity(tid, cpus)
        except ProcessLookupError:
            continue
        except OSError as err:
            name = errno.errorcode.get(err.errno, err.errno)
            return f'affinity {list(cpus)} refused ({name}: {err.strerror})'
    return None


def lock_all_memory() -> str | None:
    """mlockall(MCL_CURRENT | MCL_FUTURE | MCL_ONFAULT); return None, or why it was not done."""
    limit = resource.getrlimit(resource.RLIMIT_MEMLOCK)[0]
    if not _has(CAP_IPC_LOCK) and limit != resource.RLIM_INFINITY:
        memlock = _limit_text(limit, 1024, ' KiB')
        return (
            f'not locked: no CAP_IPC_LOCK and RLIMIT_MEMLOCK is {memlock} '
            '(with future memory locked, allocations beyond it would fail later; '
            'ulimit -l unlimited, limits.conf memlock, or grant CAP_IPC_LOCK)'
        )
    try:
        libc = ctypes.CDLL(None, use_errno=True)
        mlockall = libc.mlockall
    except (OSError, AttributeError):  # pragma: no cover - no libc mlockall
        return 'mlockall is not available on this platform'
    if mlockall(MCL_CURRENT | MCL_FUTURE | MCL_ONFAULT) == 0:
        return None
    code = ctypes.get_errno()
    if code == errno.EINVAL and mlockall(MCL_CURRENT | MCL_FUTURE) == 0:  # no MCL_ONFAULT
        return None
    code = ctypes.get_errno() if code == errno.EINVAL else code
    return f'mlockall refused ({errno.errorcode.get(code, code)}: {os.strerror(code)})'


def memory_kib() -> int | None:
    """Return the process's resident and locked memory (VmRSS, VmLck) [KiB], or None."""
    out = {}
    try:
        with open('/proc/self/status') as f:
            for line in f:
                if line.startswith(('VmRSS:', 'VmLck:')):
                    out[line.split(':')[0]] = int(line.split()[1])
    except (OSError, ValueError):  # pragma: no cover - not Linux
        return None
    return out


def apply(
    settings: RealtimeSettings, warn: Callable[[str], None], info: Callable[[str], None]
) -> dict:
    """
    Apply ``settings`` to every thread of this process; return what took effect.

    A refusal is one ``warn`` line naming the parameter; what was applied is one ``info`` line.
    Returns ``{parameter: True (applied) / False (refused)}`` for the options that were set.
    """
    done = {}
    if settings.off:
        return done
    tids = threads()
    if settings.cpus:  # first: a FIFO thread that must migrate would run meanwhile elsewhere
        why = set_affinity(settings.cpus, tids)
        done[AFFINITY] = why is None
        if why:
            warn(f"parameter '{AFFINITY}': {why}")
    if settings.priority:
        why = set_priority(settings.priority, tids)
        done[PRIORITY] = why is None
        if why:
            warn(f"parameter '{PRIORITY}': {why}; running under the normal policy")
    if settings.lock_memory:
        why = lock_all_memory()
        done[LOCK_MEMORY] = why is None
        if why:
            warn(f"parameter '{LOCK_MEMORY}': {why}")
    applied = []
    if done.get(PRIORITY):
        applied.append(f'SCHED_FIFO priority {settings.priority}')
    if done.get(AFFINITY):
        applied.append(f'CPUs {list(settings.cpus)}')
    if done.get(LOCK_MEMORY):
        mem = memory_kib() or {}
        applied.append(
            f"memory locked (VmLck {mem.get('VmLck', 0) // 1024} MiB, "
            f"VmRSS {mem.get('VmRSS', 0) // 1024} MiB)"
        )
    if applied:
        options = ', '.join(applied)
        info(
            f'real-time options: {options} on the {len(tids)} threads of this process '
            '(threads created later inherit them)'
        )
    return done


def merged(settings) -> RealtimeSettings:
    """
    Return one process's settings from its nodes' (a composed process has several).

    The highest priority any node asks for, the CPUs of the first node that names some, memory
    locked if any node asks: the options are per process, not per node.
    """
    settings = [s for s in settings if s is not None]
    cpus = next((s.cpus for s in settings if s.cpus), ())
    return RealtimeSettings(
        max((s.priority for s in settings), default=0),
        cpus,
        any(s.lock_memory for s in settings),
    )


def apply_to_nodes(nodes) -> dict:
    """Apply the nodes' ``realtime`` settings (:func:`merged`) to the process; log on the first."""
    nodes = list(nodes)
    if not nodes:
        return {}
    settings = merged(getattr(n, 'realtime', None) for n in nodes)
    log = nodes[0].get_logger()
    return apply(settings, log.warning, log.info)
