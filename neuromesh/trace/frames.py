"""Trace-file framing: length-prefixed, checksummed msgpack frames after an 8-byte magic.

    file  := MAGIC frame*            MAGIC = b"NMTRACE\\x01"
    frame := length:u32le  crc32:u32le  payload[length]     (crc32 of the payload, zlib's polynomial)

The length prefix lets a reader skip to the next frame without parsing, and the checksum tells a
frame the writer finished from one a crash cut short: a file is only ever appended to, so a killed
writer can leave at most one incomplete frame, at the end. That one is reported and ignored; a bad
frame with more bytes after it cannot come from a crash and is reported as corruption.
Arrays travel as ``{"dtype": "<i4", "shape": [...], "data": raw little-endian bytes}`` because msgpack
lists of integers cost ~100x more to pack and unpack (zenoh.md §4d).
"""

from __future__ import annotations

import struct
import zlib
from dataclasses import dataclass, field

import msgpack
import numpy as np

MAGIC = b"NMTRACE\x01"
_HEAD = struct.Struct("<II")
MAX_FRAME = 1 << 30  # a length above this is not something our writer produces


class TraceError(ValueError):
    """A request the trace cannot answer (unknown group, window outside the run); the message says why."""


class TraceFormatError(TraceError):
    """A trace file (or run directory) that cannot be read; the message names the file and the place."""


def pack_array(a: np.ndarray) -> dict:
    a = np.asarray(a)
    a = np.ascontiguousarray(a, dtype=a.dtype.newbyteorder("<"))
    return {"dtype": a.dtype.str, "shape": list(a.shape), "data": a.tobytes()}


def unpack_array(d, where: str) -> np.ndarray:
    try:
        dt = np.dtype(d["dtype"])
        if dt.kind not in "iuf":
            raise ValueError(f"dtype {d['dtype']!r} is not a numeric type")
        shape = d["shape"]
        if not (isinstance(shape, list | tuple) and all(type(n) is int and n >= 0 for n in shape)):
            raise ValueError(f"shape must be a list of sizes, got {shape!r:.40}")  # reshape would take None, -1
        return np.frombuffer(d["data"], dtype=dt).reshape(shape)
    except (KeyError, TypeError, ValueError) as e:
        raise TraceFormatError(f"{where}: bad array ({e})") from None


def small_int(a: np.ndarray) -> np.ndarray:
    """The narrowest of int16 / int32 / int64 that holds ``a`` exactly (files stay small, values exact)."""
    a = np.asarray(a)
    if a.size == 0:
        return a.astype(np.int32)
    lo, hi = int(a.min()), int(a.max())
    for dt in (np.int16, np.int32):
        info = np.iinfo(dt)
        if info.min <= lo and hi <= info.max:
            return a.astype(dt)
    return a.astype(np.int64)


def encode_frame(obj: dict) -> bytes:
    payload = msgpack.packb(obj, use_bin_type=True)
    return _HEAD.pack(len(payload), zlib.crc32(payload)) + payload


@dataclass
class Scan:
    """What a file holds: its complete frames, and how it ends."""

    frames: list[dict] = field(default_factory=list)
    torn_bytes: int = 0  # bytes of an incomplete final frame (0: the file ends on a frame boundary)
    size: int = 0


def scan(data: bytes, where: str) -> Scan:
    """Decode every complete frame; an incomplete or failing final frame is counted, not raised."""
    if not data.startswith(MAGIC):
        if MAGIC.startswith(data):  # killed before the magic was out
            return Scan(torn_bytes=len(data), size=len(data))
        raise TraceFormatError(f"{where}: not a neuromesh trace file (bad magic {data[:8]!r})")
    out = Scan(size=len(data))
    pos, n = len(MAGIC), len(data)
    while pos < n:
        if n - pos < _HEAD.size:
            out.torn_bytes = n - pos
            break
        length, crc = _HEAD.unpack_from(data, pos)
        end = pos + _HEAD.size + length
        if length > MAX_FRAME:
            raise TraceFormatError(f"{where}: frame at byte {pos} claims {length} bytes (corrupt length)")
        if end > n:
            out.torn_bytes = n - pos
            break
        payload = data[pos + _HEAD.size : end]
        if zlib.crc32(payload) != crc:
            if end == n:
                out.torn_bytes = n - pos
                break
            raise TraceFormatError(f"{where}: frame at byte {pos} fails its checksum and is not the last (corrupt)")
        try:
            frame = msgpack.unpackb(payload, raw=False, strict_map_key=False)
        except Exception as e:
            raise TraceFormatError(f"{where}: frame at byte {pos} is not msgpack ({type(e).__name__})") from None
        if not isinstance(frame, dict) or "kind" not in frame:
            raise TraceFormatError(f"{where}: frame at byte {pos} has no 'kind'")
        out.frames.append(frame)
        pos = end
    return out
