"""A stream's message kept serialized and rewritten in place, for publishing as bytes.

At rest the simulator's streams were most of its CPU, and most of a stream's cost was
rclpy's Python -> C conversion of the message (and the stamp's `Time` objects) run
cold: on these VMs the first call after a 10 ms pause costs 10-20x a warm one, so the
less code a period touches the better. A stream's fixed fields (frame, joint names)
never change; only its stamp and its float64 fields do. `SerializedStream` serializes
one message with rclpy's own serializer, finds where the stamp and each float64 block
lie in those bytes, and then writes new values there: `Publisher.publish(bytes)`
sends them without a conversion.

The layout is found, not assumed: probe values are serialized and looked up, and bytes
refilled with other values must read back (rclpy's deserializer) as the message of
those values before the stream is used.
"""

from __future__ import annotations

import struct
from collections.abc import Callable, Sequence

import numpy as np
from rclpy.serialization import deserialize_message, serialize_message

_STAMP = struct.Struct("<iI")  # builtin_interfaces/Time: int32 sec, uint32 nanosec
_PROBE_STAMP = (0x5A3C_1E2D, 0x1B2C_3D4E)

MessageFactory = Callable[[int, int, Sequence[np.ndarray]], object]
"""(sec, nanosec, float64 blocks) -> the message with that stamp and those values."""


class SerializedStream:
    """The serialized bytes of `make(sec, nanosec, blocks)`, refilled by :meth:`fill`.

    `block_sizes` are the lengths of the float64 blocks `make` writes (each must be
    stored contiguously, as CDR stores a float64[] or consecutive float64 fields).
    Raises ValueError if the stamp or a block cannot be located, or if refilled bytes
    do not read back as the message of the same values. (Bytes are not compared: the
    serializer leaves its alignment padding unwritten.)
    """

    def __init__(self, make: MessageFactory, block_sizes: Sequence[int]):
        rng = np.random.default_rng(20261225)
        probe = [1.0e6 + rng.random(n) for n in block_sizes]
        template = serialize_message(make(*_PROBE_STAMP, probe))
        self._buffer = bytearray(template)
        self._stamp_offset = _find_once(template, _STAMP.pack(*_PROBE_STAMP), "the stamp")
        self._blocks = []
        for i, values in enumerate(probe):
            if values.size == 0:
                self._blocks.append(np.zeros(0))
                continue
            offset = _find_once(template, values.astype("<f8").tobytes(), f"float64 block {i}")
            self._blocks.append(np.frombuffer(self._buffer, "<f8", values.size, offset))
        check = [rng.normal(size=n) for n in block_sizes]
        expected = make(1_234_567_890, 123_456_789, check)
        if deserialize_message(self.fill(1_234_567_890_123_456_789, check), type(expected)) != (
            expected
        ):
            raise ValueError("the refilled bytes do not read back as the same message")
        self.fill(0, [np.zeros(n) for n in block_sizes])  # nothing of the check left behind

    def fill(self, stamp_ns: int, blocks: Sequence[np.ndarray] | None) -> bytes:
        """The message's bytes with stamp `stamp_ns` [ns since the epoch] and `blocks`
        (None: the values of the last fill, restamped; zeros before the first)."""
        sec, nanosec = divmod(stamp_ns, 1_000_000_000)
        _STAMP.pack_into(self._buffer, self._stamp_offset, sec, nanosec)
        if blocks is not None:
            for view, values in zip(self._blocks, blocks, strict=True):
                view[:] = values
        return bytes(self._buffer)


def _find_once(data: bytes, pattern: bytes, what: str) -> int:
    offset = data.find(pattern)
    if offset < 0 or data.find(pattern, offset + 1) >= 0:
        raise ValueError(f"{what} is not stored once, contiguously, in the serialized message")
    return offset
