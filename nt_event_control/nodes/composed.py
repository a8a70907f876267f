# SPDX-FileCopyrightText: 2026 nt_event_control maintainers
# SPDX-License-Identifier: Apache-2.0

"""
Observer and controller (and the bridge) as one process on one executor.

    composed         [--ros-args --params-file FILE ...]   observer + controller
    composed_bridge  [--ros-args --params-file FILE ...]   bridge + observer + controller

The nodes are the very ``observer``, ``controller`` and ``bridge`` nodes, with their names,
parameters (the same file sections ``/**/observer:``, ...) and topics: the loop's shape and
its topic contract do not change, only where the nodes run.  In one process their messages to
each other (estimates; with the bridge also the measurement and the command) are delivered in
process by the DDS layer, and one executor serves all of them, so a sample costs neither a
process switch nor a wake-up per hop (doc/ros_interface.md, "Composed process", has the figures).

``composed`` reads the shipped ``pmsm.yaml`` without a ``--params-file``, ``composed_bridge``
the shipped ``simplefoc.yaml``.  Stopping is the runner's (:mod:`.runner`): the process stops
when a stop is requested or one node is ``finished`` (the bridge after a stop signal, the
controller after its lifecycle shutdown); then each node's summary, the bridge's first (its
safe stop: zero target, ME0, port closed), and every node is destroyed.  The exit status is the
highest of the nodes' ``on_exit`` statuses.
"""

from __future__ import annotations

import functools

from .runner import run_node


class Composed:
    """
    Nodes that :func:`.runner.run_node` runs as one: built in order, one executor, one exit.

    ``factories`` build the nodes in this order (a failure destroys those already built and
    raises); ``nodes`` is what the runner adds to its executor.
    """

    def __init__(self, factories):
        self.nodes = []
        try:
            for factory in factories:
                self.nodes.append(factory())
        except BaseException:
            self.destroy_node()
            raise

    @property
    def finished(self) -> bool:
        """Return whether some node is done (then the process stops)."""
        return any(getattr(n, 'finished', False) for n in self.nodes)

    def get_logger(self):
        return self.nodes[0].get_logger()

    def on_exit(self) -> int:
        """Run each node's ``on_exit``, the last built first; return the highest status."""
        status = 0
        for node in reversed(self.nodes):
            on_exit = getattr(node, 'on_exit', None)
            if on_exit is not None:
                status = max(status, int(on_exit() or 0))
        return status

    def destroy_node(self) -> None:
        """Destroy the nodes, the last built first."""
        while self.nodes:
            self.nodes.pop().destroy_node()


def loop_factory(with_bridge: bool):
    """
    Return run_node's factory: observer, controller and (``with_bridge``) the bridge.

    The factory passes its keyword arguments (a ``context``) to every node.
    """

    def factory(**kwargs):
        from .controller_node import ControllerNode
        from .observer_node import ObserverNode

        classes = [ObserverNode, ControllerNode]
        if with_bridge:
            from .bridge_node import BridgeNode

            classes.append(BridgeNode)  # last: matched by the others when it enables
        return Composed([functools.partial(cls, **kwargs) for cls in classes])

    factory.DEFAULT_PARAMS_FILE = 'simplefoc.yaml' if with_bridge else 'pmsm.yaml'
    return factory


def main(args=None) -> int:
    return run_node(loop_factory(False), args)


def main_bridge(args=None) -> int:
    return run_node(loop_factory(True), args)


if __name__ == '__main__':
    raise SystemExit(main())
