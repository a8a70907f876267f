# SPDX-FileCopyrightText: 2026 nt_event_control maintainers
# SPDX-License-Identifier: Apache-2.0

"""
The Arduino runtime as the SimpleFOC firmware sees it: C number parsing, 32-bit floats, Print.

Follows avr-libc / newlib ``atof`` and ``atoi`` (leading white space, longest valid prefix, 0 when
there is none) and Arduino's ``Print::print(float, digits)`` (``nan``, ``inf``, ``ovf`` beyond
+-4294967040, no negative zero).
"""

from __future__ import annotations

import math
import re
import struct


_ATOF = re.compile(r'[ \t\n\v\f\r]*([+-]?(?:\d+\.?\d*|\.\d+)(?:[eE][+-]?\d+)?)')
_ATOI = re.compile(r'[ \t\n\v\f\r]*([+-]?\d+)')
PRINT_MAX = 4294967040.0  # Print::printFloat prints "ovf" beyond this magnitude


def atof(s: str) -> float:
    m = _ATOF.match(s)
    return float(m.group(1)) if m else 0.0


def atoi(s: str) -> int:
    m = _ATOI.match(s)
    return int(m.group(1)) if m else 0


def f32(x: float) -> float:
    """Return the value as the firmware's 32-bit float holds it."""
    try:
        return struct.unpack('f', struct.pack('f', x))[0]
    except OverflowError:
        return math.copysign(math.inf, x)


def to_uint(x: float, top: int) -> int:
    """Float -> unsigned conversion, saturating (ARM's vcvt)."""
    return 0 if not x > 0 else top if x >= top else int(x)


def print_float(x: float, digits: int) -> str:
    """Arduino Print::print(float, digits)."""
    if x != x:
        return 'nan'
    if x in (math.inf, -math.inf):
        return 'inf'
    if not -PRINT_MAX <= x <= PRINT_MAX:
        return 'ovf'
    return f'{x + 0.0:.{digits}f}'  # + 0.0: Arduino prints -0.0 as 0
