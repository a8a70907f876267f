# SPDX-FileCopyrightText: 2026 nt_event_control maintainers
# SPDX-License-Identifier: Apache-2.0

"""
The loop's messages as CDR bytes, for rclpy's raw publish and subscribe.

What it costs.  A typed rclpy message costs far more than its bytes: every ``publish()``
converts the Python object to C and serializes it, every delivery deserializes it and builds a
new Python object (a JointState: the message, two Headers, three Times, a list of strings and
three arrays).  Measured in one process (ping-pong of a ``joint_states`` message between
two nodes on one EventsExecutor, CPU per exchange of two messages): 98 us typed, 27.5 us raw.
The nodes therefore publish bytes (``Publisher.publish(bytes)``) and subscribe with
``raw=True``; **nothing changes on the wire**: the types, the fields and the QoS of the topic
contract (:mod:`.contract`) are the same, and a typed publisher or subscriber elsewhere (a
third-party plant, the recorder, ``ros2 topic echo``) sees the same messages.

How.  A :class:`Layout` is the CDR of one message type with everything fixed (frame id, names,
sequence lengths) except a few numbers: one precompiled ``struct`` packs those numbers into the
message's bytes and unpacks them again.  A received message that is not exactly of that layout
(other names, another length, a frame id, another encoding) is handed to rclpy's own
deserializer and parsed as before (:func:`decode`), so the fast path changes no verdict: it is
taken only for bytes that rclpy would turn into the very same values.

Encoding: the classic little-endian CDR of ``rmw_fastrtps`` (encapsulation ``00 01``),
alignment of each primitive to its size relative to the payload (after the 4-byte
encapsulation header), a string as a uint32 length (with the terminating NUL), its bytes and a
NUL, a sequence as a uint32 count and its elements.  A message may be followed by more bytes
than it needs (Fast CDR's writer sends the length its size estimate gave, which counts
alignment before an *empty* sequence of 8-byte elements that the writer itself does not
write); a deserializer ignores them, and so does :meth:`Layout.unpack`.  Padding bytes are
written as zeros and never compared on the way in (another writer may leave anything there).
"""

from __future__ import annotations

import operator
import struct

from rclpy.serialization import deserialize_message


CDR_LE = b'\x00\x01'  # the encapsulation kind: plain CDR, little endian
_HEADER = CDR_LE + b'\x00\x00'  # ... and its two option bytes


class Layout:
    """
    The CDR bytes of one message type with all but some numbers fixed.

    Built field by field in wire order (:meth:`i32`, :meth:`u32`, :meth:`string`,
    :meth:`f64s`, :meth:`u64s`); a field given a value is a constant of the layout, a field
    without one is a *slot*.  :meth:`pack` takes the slots' values in order and returns the
    message's bytes; :meth:`unpack` returns them from bytes of this layout, or None for any
    other bytes.
    """

    def __init__(self, msg_type):
        self.msg_type = msg_type
        self._enc = ['<4s']  # the format: constants as fields too (compared on the way in)
        self._args = [_HEADER]  # the encoder's arguments, None at the slots
        self._pos = 0  # offset in the payload (alignment is relative to it)
        self._struct = None

    def _align(self, n: int) -> None:
        pad = -self._pos % n
        if pad:
            self._enc.append(f'{pad}x')
            self._pos += pad

    def _field(self, code: str, size: int, value=None) -> Layout:
        self._align(size)
        self._enc.append(code)
        self._args.append(value)
        self._pos += size
        return self

    def i32(self, value=None) -> Layout:
        return self._field('i', 4, value)

    def u32(self, value=None) -> Layout:
        return self._field('I', 4, value)

    def string(self, text: str) -> Layout:
        """Add a constant text (UTF-8)."""
        data = text.encode() + b'\x00'
        self.u32(len(data))
        self._enc.append(f'{len(data)}s')
        self._args.append(data)
        self._pos += len(data)
        return self

    def strings(self, texts) -> Layout:
        """Add a constant sequence of strings."""
        self.u32(len(texts))
        for text in texts:
            self.string(text)
        return self

    def _values(self, code: str, n: int) -> Layout:
        self.u32(n)
        for _ in range(n):
            self._field(code, 8)
        return self

    def f64s(self, n: int) -> Layout:
        """Add a sequence of n float64 slots (n fixed)."""
        return self._values('d', n)

    def u64s(self, n: int) -> Layout:
        """Add a sequence of n uint64 slots (n fixed)."""
        return self._values('Q', n)

    def done(self) -> Layout:
        """Compile the layout (call once, after the last field)."""
        self._struct = struct.Struct(''.join(self._enc))
        self.size = self._struct.size
        args = self._args
        slots = [i for i, a in enumerate(args) if a is None]
        consts = [i for i, a in enumerate(args) if a is not None and i > 0]  # not the header
        self._slots_of, self._consts_of = _getter(slots), _getter(consts)
        self._consts = tuple(args[i] for i in consts)
        # pack(): one call of the struct with the constants in place, as a compiled lambda
        params = [f'v{j}' for j in range(len(slots))]
        values = iter(params)
        fields = [next(values) if a is None else f'c{i}' for i, a in enumerate(args)]
        scope = {f'c{i}': a for i, a in enumerate(args) if a is not None}
        scope['pack'] = self._struct.pack
        self._pack = eval(f"lambda {', '.join(params)}: pack({', '.join(fields)})", scope)
        return self

    def pack(self, *values) -> bytes:
        """Return the message's bytes with the slots' ``values`` (in wire order)."""
        return self._pack(*values)

    def unpack(self, raw: bytes):
        """Return the slots' values of bytes of this layout, or None for other bytes."""
        if len(raw) < self.size or raw[:2] != CDR_LE:
            return None
        fields = self._struct.unpack_from(raw)  # padding skipped: never compared
        if self._consts_of(fields) != self._consts:
            return None
        return self._slots_of(fields)


def _getter(indices):
    """Return a function of a tuple that returns the tuple of its items at ``indices``."""
    if len(indices) == 1:
        i = indices[0]
        return lambda t: (t[i],)
    return operator.itemgetter(*indices) if indices else lambda t: ()


def joint_state_layout(names, n_position: int, n_velocity: int, n_effort: int) -> Layout:
    """
    Return the layout of a sensor_msgs/JointState with an empty frame id and these names.

    Slots: stamp sec, stamp nanosec, then the position, velocity and effort values.
    """
    from sensor_msgs.msg import JointState

    lay = Layout(JointState).i32().u32().string('').strings(list(names))
    return lay.f64s(n_position).f64s(n_velocity).f64s(n_effort).done()


def measurement_layout(joint: str) -> Layout:
    """Return the layout of a contract ``joint_states`` message (doc/ros_interface.md)."""
    return joint_state_layout([joint, joint + '_u_q'], 2, 2, 2)


def estimates_layout(labels) -> Layout:
    """Return the layout of ``disturbance_estimates``: ``name`` = the labels, ``position``."""
    return joint_state_layout(labels, len(labels), 0, 0)


def decided_layout() -> Layout:
    """Return the layout of ``lockstep/decided``: a UInt64MultiArray ``[k, triggers]``."""
    from std_msgs.msg import UInt64MultiArray

    return Layout(UInt64MultiArray).u32(0).u32(0).u64s(2).done()


def command_layout() -> Layout:
    """Return the layout of ``u_q_command``: ``data = [u_q]``, ``dim[0].label = u_q_volts``."""
    from std_msgs.msg import Float64MultiArray

    lay = Layout(Float64MultiArray).u32(1).string('u_q_volts').u32(1).u32(1).u32(0)
    return lay.f64s(1).done()


class Data:
    """What the plant's and bridge's callbacks read of a MultiArray: its ``data``."""

    __slots__ = ('data',)

    def __init__(self, data):
        self.data = data


def decode_data(layout: Layout, raw: bytes):
    """
    Return a received MultiArray (``u_q_command``, ``lockstep/decided``) with its ``data``.

    The bytes of ``layout``: a :class:`Data`; anything else: the message rclpy deserializes
    (the same fields; a :class:`DecodeError` for bytes that are no message of the type).
    """
    values = layout.unpack(raw)
    if values is not None:
        return Data(values)
    return decode(layout, raw)


class DecodeError(ValueError):
    """Bytes that rclpy cannot deserialize as the topic's type."""


def decode(layout: Layout, raw: bytes):
    """Return ``raw`` deserialized by rclpy as the layout's type (the slow, general path)."""
    try:
        return deserialize_message(raw, layout.msg_type)
    except Exception as err:  # rclpy raises its own error types from C
        raise DecodeError(f'{len(raw)} bytes are no {layout.msg_type.__name__}: {err}') from None


def raw_callback(layout: Layout, callback, logger):
    """
    Return a raw subscription's callback that calls ``callback`` with the decoded message.

    For the MultiArray topics (:func:`decode_data`); bytes that are no message of the type are
    logged (throttled) and dropped, as a typed subscription would never deliver them.
    """

    def on_raw(raw: bytes) -> None:
        try:
            msg = decode_data(layout, raw)
        except DecodeError as err:
            logger.warning(f'ignored: {err}', throttle_duration_sec=1.0)
            return
        callback(msg)

    return on_raw
