# SPDX-FileCopyrightText: 2026 nt_event_control maintainers
# SPDX-License-Identifier: Apache-2.0

"""
The node runner: the one ``main`` of every executable (init, build, spin, exit).

Stopping.  SIGINT and SIGTERM only *request* a stop, however many arrive and whenever they
arrive (while the node is built, inside an executor callback, during ``on_exit`` or
``destroy_node``): the handler sets a flag and never raises.  The spin loop sees the flag
within 0.1 s, the node's ``on_exit`` runs once (its summary line, the bridge's safe stop), then
``destroy_node`` and ``rclpy`` shutdown; the exit status is ``on_exit``'s (0 unless the node
reports an error), and the process exits at once (:func:`exit_now`), ignoring any stop signal
still on its way.  A second signal therefore cannot abort a callback (which the executor would
report as a failed callback, and which aborts the process) nor cut a safe stop short, as it did
when ``ros2 launch`` without a terminal forwarded SIGINT to children that had already received
it through their process group.  A node whose callback never returns is not stopped by signals
at all: ``ros2 launch`` escalates to SIGKILL after its timeouts (SIGQUIT or SIGKILL by hand).
"""

from __future__ import annotations

import atexit
import faulthandler
import os
import signal
import sys
import threading

from . import stop as _stop
from .parameters import params_file_arguments
from .parameters import StartupError
from .stop import StopRequest


DEFAULT_PARAMS_FILE = 'pmsm.yaml'


def run_node(factory, args=None) -> int:
    """
    Run the standard main of an executable (:func:`_run`) and return its exit status.

    On the way out SIGINT and SIGTERM are ignored: the process only exits from here on.  Python's
    finalization would otherwise put their default action back (it restores every handler set
    from Python), and a stop signal still on its way, such as the SIGINT that ``ros2 launch``
    forwards to a node already stopped by its process group's, killed the process after its
    summary (status -2 instead of 0).
    """
    # before anything slow: a signal from now on is a request, never an exception (an entry
    # point of .entry installed it before the node's module was imported: its signals count)
    stop = (_stop.take_early() if args is None else None) or StopRequest()
    stop.install()
    try:
        status = _run(factory, args, stop)
    finally:
        for sig in (signal.SIGINT, signal.SIGTERM):
            signal.signal(sig, signal.SIG_IGN)
    if args is None:  # the process's own main (a console script, python -m)
        exit_now(status)
    return status


def exit_now(status: int) -> None:
    """
    End the process with ``status`` once its work is done, without the interpreter's teardown.

    The node has stopped (summary logged, the bridge's safe stop done, nodes destroyed, rclpy
    shut down); what remains of a normal exit is Python's finalization of every module (numba,
    llvmlite, rclpy's and Fast DDS's native objects): 2-3 s of CPU on a loaded 2-core machine,
    which pushed the exit of a node stopped by ``ros2 launch`` past its 5 s ``sigterm_timeout``
    (launch then escalated to SIGTERM).  So the ``atexit`` callbacks run (logging's flush,
    coverage's data file), the standard streams are flushed and the process exits with
    ``os._exit``.  A non-daemon thread still running is joined by the normal exit instead.
    """
    # the teardown is over: the native backstop (_exit_if_teardown_hangs) was for it alone, not
    # for the atexit callbacks (a coverage data file written on a loaded host)
    faulthandler.cancel_dump_traceback_later()
    main = threading.main_thread()
    if any(t is not main and not t.daemon and t.is_alive() for t in threading.enumerate()):
        return
    try:
        atexit._run_exitfuncs()  # what a normal exit runs first (CPython's atexit module)
    finally:
        for stream in (sys.stdout, sys.stderr):
            try:
                stream.flush()
            except (OSError, ValueError, AttributeError):
                pass
        os._exit(status)


def _run(factory, args, stop: StopRequest) -> int:
    """
    Run the standard main of an executable and return its exit status.

    Init (a missing ``--params-file`` -> one line, exit 2; none given -> the shipped default
    ``factory.DEFAULT_PARAMS_FILE``, else ``pmsm.yaml``, said on stderr), build (StartupError ->
    one line, exit 2), apply the nodes' real-time options to the process (:mod:`.realtime`),
    spin until the node is ``finished`` or a stop is requested, ``on_exit``, destroy, shutdown.
    """
    import rclpy
    from rclpy.executors import ExternalShutdownException
    from rclpy.signals import SignalHandlerOptions

    argv = list(sys.argv if args is None else args)
    try:
        argv, note = params_file_arguments(
            argv, getattr(factory, 'DEFAULT_PARAMS_FILE', DEFAULT_PARAMS_FILE)
        )
    except StartupError as err:
        print(f'error: {err}', file=sys.stderr, flush=True)
        return 2
    if note:
        print(note, file=sys.stderr, flush=True)
    # rclpy's own handlers would raise or shut the context down under the node's feet
    rclpy.init(args=argv, signal_handler_options=SignalHandlerOptions.NO)
    node = None
    try:
        try:
            node = factory()
        except StartupError as err:
            print(f'error: {err}', file=sys.stderr, flush=True)
            return 2
        if not stop.requested:
            from .realtime import apply_to_nodes

            nodes = list(getattr(node, 'nodes', (node,)))  # composed.Composed: several nodes
            apply_to_nodes(nodes)  # SCHED_FIFO, affinity, mlockall: a warning where not permitted
            executor = make_executor()
            for n in nodes:
                executor.add_node(n)
            try:
                while rclpy.ok() and not getattr(node, 'finished', False) and not stop.requested:
                    executor.spin_once(timeout_sec=0.1)
            except ExternalShutdownException:
                pass
            executor.shutdown()
        if len(stop.signals) > 1:
            node.get_logger().info(
                f'{len(stop.signals)} stop signals received; stopped once (on the first)'
            )
        on_exit = getattr(node, 'on_exit', None)
        status = int(on_exit() or 0) if on_exit else 0
        if args is None:  # the process's own main: the teardown below must not hang it
            _exit_if_teardown_hangs(status)
        return status
    finally:
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()


TEARDOWN_S = 3.0  # s: destroying the node and shutting rclpy down takes well under this
TEARDOWN_BACKSTOP_S = 1.0  # s after TEARDOWN_S: inside launch's 5 s sigterm_timeout


def _exit_if_teardown_hangs(status: int) -> None:
    """
    Exit with ``status`` if the teardown after the summary takes longer than ``TEARDOWN_S``.

    The summary is out and the node's own stop is done (the bridge's safe stop is in its
    ``on_exit``); what follows is destroying the node and shutting rclpy and Fast DDS down.  An
    observer stopped by ``ros2 launch`` once stood still there after its summary (its plant had
    just exited) until launch killed it 15 s later (-9), SIGINT and SIGTERM being ignored from
    then on by design.  If even this timer cannot run (the interpreter lock held by a blocked
    native call), faulthandler ends the process 1 s later with status 1 and every thread's
    stack on stderr.
    """

    def expire():
        print(
            f'teardown took more than {TEARDOWN_S:g} s after the summary; exiting',
            file=sys.stderr,
            flush=True,
        )
        os._exit(status)

    timer = threading.Timer(TEARDOWN_S, expire)
    timer.daemon = True
    timer.start()
    # the timer is a Python thread: it cannot run while the main thread holds the interpreter
    # lock inside a native call that blocks (a plant stopped by ros2 launch beside two busy loops
    # stood still after its summary, printed nothing, and was killed 15 s later). faulthandler's
    # watchdog is a native thread: it prints every thread's stack (where it hung) and exits 1
    try:
        faulthandler.dump_traceback_later(TEARDOWN_S + TEARDOWN_BACKSTOP_S, exit=True)
    except (AttributeError, ValueError, OSError):  # stderr without a file descriptor
        pass


def make_executor(context=None):
    """Return an EventsExecutor where it works (Jazzy), else a SingleThreadedExecutor."""
    try:
        from rclpy.experimental import EventsExecutor

        return EventsExecutor(context=context)
    except Exception:  # pragma: no cover - older rclpy
        from rclpy.executors import SingleThreadedExecutor

        return SingleThreadedExecutor(context=context)
