# SPDX-FileCopyrightText: 2026 nt_event_control maintainers
# SPDX-License-Identifier: Apache-2.0

"""
The loop's messages as bytes (nodes/wire.py) against rclpy's own serialization.

* what the nodes publish deserializes, with rclpy, to the very message the typed code published
  before (every field, bit for bit: NaN, -0.0, infinities, the int32/uint32/uint64 limits);
* what a typed publisher sends (rclpy's serializer, whatever it leaves in the padding) unpacks to
  the same values;
* bytes of another layout (other names or lengths, a frame id, another encoding, truncated,
  garbage) are never unpacked: :func:`read_measurement` / :func:`read_estimates` then give the
  values and rejections of the typed parse, and bytes that are no message a ``BAD_LAYOUT``.
"""

import math
import struct

from hypothesis import given
from hypothesis import settings
from hypothesis import strategies as st
from nt_event_control.core.plausibility import MeasurementLimits
from nt_event_control.nodes import wire
from nt_event_control.nodes.inputs import BAD_LAYOUT
from nt_event_control.nodes.inputs import parse_estimates
from nt_event_control.nodes.inputs import parse_measurement
from nt_event_control.nodes.inputs import parse_sample
from nt_event_control.nodes.inputs import read_estimates
from nt_event_control.nodes.inputs import read_measurement
from nt_event_control.nodes.inputs import Reject
import pytest
from rclpy.serialization import deserialize_message
from rclpy.serialization import serialize_message
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray
from std_msgs.msg import MultiArrayDimension
from std_msgs.msg import UInt64MultiArray


FS = 20000.0
LABELS = ['z_1_2', 'z_1_3', 'z_2_2']
LIMITS = MeasurementLimits(speed_rad_s=1e4, current_a=100.0, voltage_v=50.0)
EST_LIMITS = [1e9, 1e12, 1e12]

doubles = st.floats(allow_nan=True, allow_infinity=True, width=64)
secs = st.integers(-(2**31), 2**31 - 1)
nanosecs = st.integers(0, 2**32 - 1)
# ROS strings end at a NUL: none inside
names = st.text(
    st.characters(codec='utf-8', exclude_categories=['Cs'], exclude_characters='\x00'), max_size=12
)


def bits(x: float) -> bytes:
    return struct.pack('<d', x)


def same_values(a, b) -> bool:
    """Equal element by element, floats bit for bit (NaN == NaN, -0.0 != 0.0)."""
    return len(a) == len(b) and all(
        bits(x) == bits(y) if isinstance(x, float) else x == y for x, y in zip(a, b)
    )


def joint_state(sec, nanosec, names, position=(), velocity=(), effort=(), frame_id=''):
    m = JointState()
    m.header.stamp.sec, m.header.stamp.nanosec = sec, nanosec
    m.header.frame_id = frame_id
    m.name, m.position, m.velocity, m.effort = list(names), position, velocity, effort
    return m


def fields(m: JointState) -> tuple:
    s = m.header.stamp
    return (s.sec, s.nanosec, m.header.frame_id, list(m.name)), [
        list(m.position),
        list(m.velocity),
        list(m.effort),
    ]


@settings(max_examples=200, deadline=None)
@given(secs, nanosecs, names, st.lists(doubles, min_size=6, max_size=6))
def test_measurement_bytes_are_the_typed_message_both_ways(sec, nanosec, joint, v):
    lay = wire.measurement_layout(joint)
    typed = joint_state(sec, nanosec, [joint, joint + '_u_q'], v[0:2], v[2:4], v[4:6])
    head, arrays = fields(deserialize_message(lay.pack(sec, nanosec, *v), JointState))
    assert head == (sec, nanosec, '', [joint, joint + '_u_q'])
    assert same_values(sum(arrays, []), v)
    assert same_values(lay.unpack(serialize_message(typed)), [sec, nanosec] + v)


@settings(max_examples=100, deadline=None)
@given(secs, nanosecs, st.lists(names, max_size=5, unique=True), st.data())
def test_estimates_bytes_are_the_typed_message_both_ways(sec, nanosec, labels, data):
    v = data.draw(st.lists(doubles, min_size=len(labels), max_size=len(labels)))
    lay = wire.estimates_layout(labels)
    head, arrays = fields(deserialize_message(lay.pack(sec, nanosec, *v), JointState))
    assert head == (sec, nanosec, '', labels) and arrays[1:] == [[], []]
    assert same_values(arrays[0], v)
    typed = joint_state(sec, nanosec, labels, v)
    assert same_values(lay.unpack(serialize_message(typed)), [sec, nanosec] + v)


@settings(max_examples=100, deadline=None)
@given(st.integers(0, 2**64 - 1), st.integers(0, 2**64 - 1), doubles)
def test_decided_and_command_bytes_are_the_typed_messages(k, triggers, u):
    decided = deserialize_message(wire.decided_layout().pack(k, triggers), UInt64MultiArray)
    assert list(decided.data) == [k, triggers] and decided.layout.dim == []
    assert decided.layout.data_offset == 0
    typed = UInt64MultiArray(data=[k, triggers])
    assert wire.decided_layout().unpack(serialize_message(typed)) == (k, triggers)

    cmd = deserialize_message(wire.command_layout().pack(u), Float64MultiArray)
    assert same_values(list(cmd.data), [u]) and cmd.layout.data_offset == 0
    assert [(d.label, d.size, d.stride) for d in cmd.layout.dim] == [('u_q_volts', 1, 1)]
    typed = Float64MultiArray(data=[u])
    typed.layout.dim = [MultiArrayDimension(label='u_q_volts', size=1, stride=1)]
    assert same_values(wire.command_layout().unpack(serialize_message(typed)), [u])


OTHER_MEASUREMENTS = {
    'names swapped': joint_state(1, 5, ['motor_u_q', 'motor'], [0.0, 1.0], [2.0, 3.0], [4, 5.0]),
    'a frame id': joint_state(1, 5, ['motor', 'motor_u_q'], [0.0] * 2, [2.0] * 2, [4.0] * 2, 'f'),
    'a third entry': joint_state(
        1, 5, ['motor', 'motor_u_q', 'x'], [0.0] * 3, [2.0] * 3, [4.0] * 3
    ),
    'short effort': joint_state(1, 5, ['motor', 'motor_u_q'], [0.0] * 2, [2.0] * 2, [4.0]),
    'no names': joint_state(1, 5, [], [0.0] * 2, [2.0] * 2, [4.0] * 2),
    'bad stamp': joint_state(1, 2_000_000_000, ['motor', 'motor_u_q'], [0.0] * 2, [1.0] * 2),
    'implausible': joint_state(1, 5, ['motor', 'motor_u_q'], [0.0] * 2, [1e308] * 2, [1.0] * 2),
}


def typed_verdict(parse):
    try:
        return parse()
    except Reject as err:
        return err.cause


@pytest.mark.parametrize('case', sorted(OTHER_MEASUREMENTS))
def test_other_measurement_layouts_get_the_typed_verdict(case):
    msg = OTHER_MEASUREMENTS[case]
    raw = serialize_message(msg)
    lay = wire.measurement_layout('motor')

    def typed():
        stamp = msg.header.stamp
        return (stamp.sec, stamp.nanosec, parse_sample(stamp, FS)) + parse_measurement(
            msg, 'motor', LIMITS
        )

    expected = typed_verdict(typed)
    assert typed_verdict(lambda: read_measurement(raw, lay, 'motor', LIMITS, FS)) == expected
    if case in ('names swapped', 'a frame id', 'a third entry'):
        assert lay.unpack(raw) is None and not isinstance(expected, str)  # slow path, accepted


def test_estimates_of_another_layout_get_the_typed_verdict():
    lay = wire.estimates_layout(LABELS)
    cases = [
        joint_state(0, 50_000, [], [1.0, 2.0, 3.0]),  # no names: accepted by position
        joint_state(0, 50_000, LABELS, [1.0, 2.0, 3.0], [9.0]),  # a velocity: accepted
        joint_state(0, 50_000, LABELS[::-1], [1.0, 2.0, 3.0]),  # other labels: bad layout
        joint_state(0, 50_000, LABELS, [1.0, 2.0]),  # short: bad layout
        joint_state(0, 50_000, LABELS, [1.0, math.nan, 3.0]),  # non-finite
    ]
    for msg in cases:
        raw = serialize_message(msg)
        assert lay.unpack(raw) is None or msg.velocity.tolist() == []
        expected = typed_verdict(
            lambda: (
                parse_sample(msg.header.stamp, FS),
                parse_estimates(msg, LABELS, EST_LIMITS),
            )
        )
        got = typed_verdict(lambda: read_estimates(raw, lay, LABELS, EST_LIMITS, FS))
        assert got == expected


def test_bytes_that_are_no_message_are_a_bad_layout_never_values():
    lay = wire.measurement_layout('motor')
    good = lay.pack(0, 50_000, 0.0, math.nan, 1.0, math.nan, 2.0, 3.0)
    assert read_measurement(good, lay, 'motor', LIMITS, FS)[2] == 1
    for raw in (b'', good[:-1], good[:40], b'\x00\x01\x00\x00' + b'\xff' * 120):
        assert lay.unpack(raw) is None
        with pytest.raises(Reject) as err:
            read_measurement(raw, lay, 'motor', LIMITS, FS)
        assert err.value.cause == BAD_LAYOUT
    big_endian = b'\x00\x00' + good[2:]  # CDR_BE: never unpacked as little endian
    assert lay.unpack(big_endian) is None
    with pytest.raises(wire.DecodeError):
        wire.decode_data(wire.decided_layout(), b'\x00\x01\x00\x00\x05')
