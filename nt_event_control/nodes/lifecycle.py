# SPDX-FileCopyrightText: 2026 nt_event_control maintainers
# SPDX-License-Identifier: Apache-2.0

"""
Managed-node plumbing shared by the bridge and the controller (``rclpy.lifecycle``).

* :func:`declare_autostart`: the ``autostart`` parameter (bool; the bridge defaults to false,
  the controller to true) -- whether the node takes itself to ``active`` when it is built, as if
  ``ros2 lifecycle set <node> configure`` and ``activate`` had been called;
* :func:`guard_transitions`: a transition that is not possible from the current state (activate
  while unconfigured, configure twice, an unknown label) is refused with ``success = False`` and an
  error line naming the state and the transitions that are possible.  rclpy 7.1 (Jazzy) instead
  lets rcl's error escape from the ``change_state`` service callback, which ends the executor's
  spin -- the node dies (ros2/rclpy#1209, fixed upstream by ros2/rclpy#1319);
* :func:`start` (autostart), :func:`request` (one transition from code, refused like a service
  request when impossible), :func:`shut_down` (``finalized`` from any primary state, on every exit
  path of the runner), :func:`state_label`.

The node's ``on_*`` callbacks are its own; nothing here knows about motors.
"""

from __future__ import annotations

from lifecycle_msgs.msg import Transition
from rcl_interfaces.msg import IntegerRange
from rcl_interfaces.msg import ParameterDescriptor
from rcl_interfaces.msg import ParameterType
from rclpy.lifecycle import TransitionCallbackReturn

from .parameters import declare_node_parameter


SUCCESS = TransitionCallbackReturn.SUCCESS
FAILURE = TransitionCallbackReturn.FAILURE
ERROR = TransitionCallbackReturn.ERROR

PRIMARY_STATES = ('unconfigured', 'inactive', 'active', 'finalized')


def declare_autostart(node, default: bool) -> bool:
    """Declare ``autostart`` (read-only bool) and return it; a non-bool: one StartupError."""
    descriptor = ParameterDescriptor(
        name='autostart',
        type=ParameterType.PARAMETER_BOOL,
        description=(
            'take the node to active when it starts (configure, then activate); false: it waits '
            'unconfigured for ros2 lifecycle set'
        ),
        read_only=True,
    )
    return declare_node_parameter(node, descriptor, bool(default), 'must be true or false')


def declare_configure_attempts(node, default: int = 3) -> int:
    """
    Declare ``configure_attempts`` (read-only int in [1, 100]) and return it.

    How many failed configurations of a device in a row make ``configure`` fail.
    """
    descriptor = ParameterDescriptor(
        name='configure_attempts',
        type=ParameterType.PARAMETER_INTEGER,
        description=(
            'configure fails after this many failed configurations of the board in a row '
            '(a port that cannot be opened fails at once)'
        ),
        read_only=True,
        integer_range=[IntegerRange(from_value=1, to_value=100, step=1)],
    )
    return declare_node_parameter(node, descriptor, int(default), 'must be an integer in [1, 100]')


def state_label(node) -> str:
    """Return the node's lifecycle state ('unconfigured', 'active', ... or a transition state)."""
    return node._state_machine.current_state[1]


def _possible(node) -> list:
    """Return ``[(id, label, goal label)]`` of the transitions possible now."""
    return [(t[0], t[1], t[5]) for t in node._state_machine.available_transitions]


def _refusal(node, asked) -> str:
    possible = ', '.join(label for _, label, _ in _possible(node)) or 'none'
    return (
        f'transition {asked!r} refused: not possible from state {state_label(node)!r} '
        f'(possible: {possible}); nothing changed'
    )


def guard_transitions(node) -> None:
    """Refuse an impossible ``change_state`` request with success = False and an error line."""
    service = node._service_change_state
    handle = service.callback

    def on_change_state(request, response):
        wanted = request.transition
        possible = _possible(node)
        if wanted.label:
            ok = any(label == wanted.label for _, label, _ in possible)
        else:
            ok = any(tid == wanted.id for tid, _, _ in possible)
        if not ok:
            node.get_logger().error(_refusal(node, wanted.label or _transition_name(wanted.id)))
            response.success = False
            return response
        return handle(request, response)

    service.callback = on_change_state


def _transition_name(transition_id: int) -> str:
    for name in dir(Transition):
        if name.startswith('TRANSITION_') and getattr(Transition, name) == transition_id:
            return name.removeprefix('TRANSITION_').lower()
    return str(transition_id)


def request(node, label: str):
    """
    Run the transition ``label`` ('configure', 'activate', ...) now; return its callback's result.

    Impossible from the current state: an error line, and None.
    """
    ids = [tid for tid, lbl, _ in _possible(node) if lbl == label]
    if not ids:
        node.get_logger().error(_refusal(node, label))
        return None
    trigger = {
        'configure': node.trigger_configure,
        'activate': node.trigger_activate,
        'deactivate': node.trigger_deactivate,
        'cleanup': node.trigger_cleanup,
        'shutdown': node.trigger_shutdown,
    }[label]
    return trigger()


def start(node) -> bool:
    """Autostart: configure, then activate; True if the node is active (else it said why)."""
    for label in ('configure', 'activate'):
        result = request(node, label)
        if result != SUCCESS:
            node.get_logger().error(
                f'autostart: {label} failed; the node stays {state_label(node)} '
                f'(ros2 lifecycle set {node.get_fully_qualified_name()} {label} to retry)'
            )
            return False
    return True


def shut_down(node) -> None:
    """Take the node to ``finalized`` from any primary state (the on_shutdown callback runs)."""
    if state_label(node) in ('unconfigured', 'inactive', 'active'):
        node.trigger_shutdown()
