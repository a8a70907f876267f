# SPDX-FileCopyrightText: 2026 nt_event_control maintainers
# SPDX-License-Identifier: Apache-2.0

"""
The simulated SimpleFOC board, by job (the facade and CLI are ``simplefoc/sim_device.py``).

* :mod:`.arduino` -- the Arduino runtime the firmware runs on (``atof``, ``Print``, 32-bit floats);
* :mod:`.commander` -- ``Commander.cpp``: line assembly, verbose modes, replies;
* :mod:`.motor` -- ``FOCMotor.cpp`` / ``BLDCMotor.cpp``: the firmware's motor variables,
  monitoring, filters, enable/disable;
* :mod:`.board` -- the board's motor loop: the PMSM plant stepped at the loop rate;
* :mod:`.pty` -- the serial transport: a pseudo-terminal published at a symlink.
"""
