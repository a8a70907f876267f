# SPDX-FileCopyrightText: 2026 nt_event_control maintainers
# SPDX-License-Identifier: Apache-2.0

"""
The board's ``setup()`` after a reset: its boot messages and the firmware's fixed delays.

:func:`boot_timeline` lists what the README sketch's ``setup()`` prints and how long each step
blocks (``_delay`` calls of the firmware, v2.4.0; older releases print ``MOT: `` with a space):

=============================================  ======================  ====================
step                                           source                  time
=============================================  ======================  ====================
``useMonitoring()``: ``MOT:Monitor enabled!``  FOCMotor.cpp            0
``motor.init()``: ``MOT:Init``, 2 x 500 ms,    BLDCMotor.cpp           1.0 s
enable the driver
``current_sense.init()``: 1000 offset reads,   InlineCurrentSense.cpp  1.0 s
1 ms apart
``initFOC()`` sensor alignment: 2 x 501        FOCMotor.cpp            3.124 s
steps of 2 ms, 200, 700, 20, 200 ms            (alignSensor)
``initFOC()`` current sense alignment: phases  CurrentSense.cpp        2.2 s
A and B, each a 300 ms ramp, 500 ms, 100 reads  (alignBLDCDriver)
3 ms apart
=============================================  ======================  ====================

so 7.3 s with a current sense and sensor alignment, 4.1 s without a current sense.  While it
runs, ``loop()`` does not: nothing is monitored and no command is read (the UART keeps what fits
in its receive ring).  Until "Enable driver." the phases float; from then on the board holds 0 V
(the alignment's voltages are not modelled).  ``boot_time_scale`` shortens all of it for tests.
"""

from __future__ import annotations


DRIVER_ENABLED = 'driver_enabled'  # an event that is not a message


def boot_timeline(sketch) -> list:
    """Return [(time from reset [s], message or DRIVER_ENABLED), ...] in order; last: 'ready'."""
    new = sketch.version >= (2, 4, 0)
    mot = 'MOT:' if new else 'MOT: '
    err = 'ERR-MOT:' if new else 'MOT: '
    events = []
    t = 0.0

    def say(text):
        if sketch.debug:
            events.append((t, text))

    say(mot + 'Monitor enabled!')
    say(mot + 'Init')
    t += 0.5
    say(mot + 'Enable driver.')
    events.append((t, DRIVER_ENABLED))
    t += 0.5
    if sketch.current_sense:
        t += 1000 * 0.001  # calibrateOffsets
    say(mot + 'Align sensor.')
    if sketch.align_sensor:
        t += 2 * 501 * 0.002 + 0.2
        say(mot + ('sensor dir: CW' if new else 'sensor_direction==CW'))
        say(mot + 'PP check: OK!')
        if new:  # FOCMotor.cpp: `else SIMPLEFOC_MOTOR_DEBUG(...)` guards only the prefix
            say('Skip dir calib.')
        t += 0.7 + 0.02
        say(mot + 'Zero elec. angle: 2.35')
        t += 0.2
    else:
        say(mot + 'Skip dir calib.')
        say(mot + 'Skip offset calib.')
    if sketch.current_sense:
        say(mot + 'Align current sense.')
        t += 2 * (100 * 0.003 + 0.5 + 100 * 0.003)
        say(mot + 'Success: 1')
    else:
        say(err + 'No current sense.')
    say(mot + 'Ready.')
    scale = sketch.boot_time_scale
    return [(round(when * scale, 6), what) for when, what in events] + [(t * scale, 'ready')]
