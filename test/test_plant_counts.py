# SPDX-FileCopyrightText: 2026 nt_event_control maintainers
# SPDX-License-Identifier: Apache-2.0

"""
The plant's ``commands_received`` against ``controller_triggers`` in lockstep.

The controller publishes a sample's command before its ``lockstep/decided`` message, on another
topic; the plant advances past a sample once both are in.  The messages are handed to the plant's
callbacks directly, in each order, so every state a stop can find is reached on purpose.
"""

from fault_helpers import Domain
from nt_event_control.nodes.plant_node import PlantNode
from std_msgs.msg import Float64MultiArray
from std_msgs.msg import UInt64MultiArray


def _relation_holds(s: dict) -> bool:
    """Return whether the relation ``PlantNode.summary`` states holds (any moment, lockstep)."""
    diff = s['commands_received'] - s['controller_triggers']
    if s['finished']:
        return diff == 0
    if s['last_decided_sample'] == s['samples'] - 1:  # decided, its command not in yet
        return diff == -1
    return diff in (0, 1)  # the command of the undecided last sample may be in


def test_commands_received_and_controller_triggers_in_every_order():
    # 20 kHz, 0.5 ms: samples 0..10
    dom = Domain({'duration_s': 0.0005, 'time_mode': 'lockstep'})
    try:
        plant = dom.add(PlantNode(context=dom.context))
        command = Float64MultiArray(data=[1.0])
        seen = [plant.summary()]
        triggers = 0
        for k in range(11):
            fired = k % 3 != 2
            command_first = k % 2 == 0
            triggers += fired
            decided = UInt64MultiArray(data=[k, triggers])
            if fired and command_first:
                plant._on_command(command)
                seen.append(plant.summary())
                assert plant.k == k  # waits for the decision
                assert seen[-1]['commands_received'] == seen[-1]['controller_triggers'] + 1
            plant._on_decided(decided)
            seen.append(plant.summary())
            if fired and not command_first:
                assert plant.k == k and not plant.finished  # waits for the command
                assert seen[-1]['commands_received'] == seen[-1]['controller_triggers'] - 1
                plant._on_command(command)
                seen.append(plant.summary())
            assert plant.finished or plant.k == k + 1
        assert plant.finished
        final = plant.summary()
        assert final['samples'] == 11 and final['last_decided_sample'] == 10
        assert final['commands_received'] == final['controller_triggers'] == triggers == 8
        assert plant.on_exit() == 0
        assert all(_relation_holds(s) for s in seen), [
            s for s in seen if not _relation_holds(s)
        ]
    finally:
        dom.close()


def test_a_finished_run_that_does_not_balance_fails():
    dom = Domain({'duration_s': 0.0001, 'time_mode': 'lockstep'})  # samples 0..2
    try:
        plant = dom.add(PlantNode(context=dom.context))
        for k in range(3):
            plant._on_decided(UInt64MultiArray(data=[k, 0]))
        assert plant.finished
        plant._on_command(Float64MultiArray(data=[1.0]))  # one the plant did not wait for
        s = plant.summary()
        assert s['commands_received'] == s['controller_triggers'] + 1
        assert plant.on_exit() == 1
    finally:
        dom.close()
