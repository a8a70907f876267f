# SPDX-FileCopyrightText: 2026 nt_event_control maintainers
# SPDX-License-Identifier: Apache-2.0

"""The node runner: the one ``main`` of every executable (init, build, spin, exit)."""

from __future__ import annotations

import sys

from .parameters import StartupError


def run_node(factory, args=None) -> int:
    """Run the standard main: init, build (StartupError -> one line, exit 2), spin, shutdown."""
    import signal

    import rclpy
    from rclpy.executors import ExternalShutdownException
    from rclpy.signals import SignalHandlerOptions

    # Our own handlers, so that the node can log its summary before the context goes away.
    rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)

    state = {'spinning': False, 'stop': False}

    def _interrupt(signum, frame):
        # while spinning only a flag: raising here would land inside whatever callback runs (the
        # executor then logs it as a failed callback); the loop below checks it every 0.1 s at
        # most.
        # A second signal raises anyway (a callback that never returns).
        if not state['spinning'] or state['stop']:
            raise KeyboardInterrupt
        state['stop'] = True

    signal.signal(signal.SIGINT, _interrupt)
    signal.signal(signal.SIGTERM, _interrupt)
    node = None
    try:
        try:
            node = factory()
        except StartupError as err:
            print(f'error: {err}', file=sys.stderr, flush=True)
            return 2
        executor = make_executor()
        executor.add_node(node)
        state['spinning'] = True
        try:
            while rclpy.ok() and not getattr(node, 'finished', False) and not state['stop']:
                executor.spin_once(timeout_sec=0.1)
        except (KeyboardInterrupt, ExternalShutdownException):
            pass
        state['spinning'] = False
        on_exit = getattr(node, 'on_exit', None)
        return int(on_exit() or 0) if on_exit else 0
    finally:
        if node is not None:
            node.destroy_node()
        if rclpy.ok():
            rclpy.try_shutdown()


def make_executor(context=None):
    """Return an EventsExecutor where it works (Jazzy), else a SingleThreadedExecutor."""
    try:
        from rclpy.experimental import EventsExecutor

        return EventsExecutor(context=context)
    except Exception:  # pragma: no cover - older rclpy
        from rclpy.executors import SingleThreadedExecutor

        return SingleThreadedExecutor(context=context)
