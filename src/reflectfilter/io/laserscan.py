"""sensor_msgs/MultiEchoLaserScan lines, decoded straight from their serialized bytes
(ROS 1 or CDR), without ROS: a generic deserializer builds one Python object per pulse and
echo, this reads them with numpy and one compiled walk over the echo arrays."""

from __future__ import annotations

import struct
from dataclasses import dataclass

import numba
import numpy as np
from numpy.typing import NDArray

from reflectfilter.io.ros import MessageDecodeError

__all__ = ["MultiEchoLine", "parse_multi_echo"]


@dataclass(frozen=True, slots=True)
class MultiEchoLine:
    """One sensor_msgs/MultiEchoLaserScan: a 2D line of pulses with up to k echoes each.

    ``ranges`` and ``intensities`` are ``(steps, k)`` float32, NaN where a pulse has fewer
    echoes (intensities all NaN when the message has none).
    """

    stamp_ns: int
    frame_id: str
    angle_min: float
    angle_increment: float
    time_increment: float
    range_min: float
    range_max: float
    ranges: NDArray[np.float32]
    intensities: NDArray[np.float32]
    seq: int = 0

    @property
    def steps(self) -> int:
        return int(self.ranges.shape[0])

    def points(
        self,
    ) -> tuple[NDArray[np.float64], NDArray[np.float32], NDArray[np.uint8], NDArray[np.int64]]:
        """The echoes as 3D points in the laser frame: xyz, intensity, echo, step.

        Echoes outside ``[range_min, range_max]`` or not finite are no measurement (the driver's
        error codes) and are dropped; the others keep their echo number (index + 1).
        """
        r = self.ranges
        with np.errstate(invalid="ignore"):
            ok = np.isfinite(r) & (r > 0) & (r >= self.range_min) & (r <= self.range_max)
        step, echo_index = np.nonzero(ok)
        rng = r[step, echo_index].astype(np.float64)
        theta = self.angle_min + step * self.angle_increment
        xyz = np.column_stack([rng * np.cos(theta), rng * np.sin(theta), np.zeros_like(rng)])
        inten = self.intensities[step, echo_index]
        inten = np.where(np.isfinite(inten), inten, 0.0).astype(np.float32)
        return xyz, inten, (echo_index + 1).astype(np.uint8), step.astype(np.int64)


@numba.njit(cache=True, nogil=True)
def _walk_echo_arrays(
    buf: NDArray[np.uint8], pos: int, big: bool
) -> tuple[NDArray[np.int64], NDArray[np.int64], int]:  # pragma: no cover - compiled
    """Walk a serialized ``LaserEcho[]``: per element its echo count and the byte offset of
    its first float32, and the offset after the array (-1 when the buffer ends early)."""
    size = buf.size
    empty = np.zeros(0, np.int64)
    if pos + 4 > size:
        return empty, empty, -1
    if big:
        n = (buf[pos] << 24) | (buf[pos + 1] << 16) | (buf[pos + 2] << 8) | buf[pos + 3]
    else:
        n = buf[pos] | (buf[pos + 1] << 8) | (buf[pos + 2] << 16) | (buf[pos + 3] << 24)
    pos += 4
    # Each element needs at least its 4-byte length: a larger n is garbage.
    if n > (size - pos) // 4:
        return empty, empty, -1
    counts = np.empty(n, np.int64)
    starts = np.empty(n, np.int64)
    for i in range(n):
        if pos + 4 > size:
            return empty, empty, -1
        if big:
            c = (buf[pos] << 24) | (buf[pos + 1] << 16) | (buf[pos + 2] << 8) | buf[pos + 3]
        else:
            c = buf[pos] | (buf[pos + 1] << 8) | (buf[pos + 2] << 16) | (buf[pos + 3] << 24)
        pos += 4
        if c > (size - pos) // 4:
            return empty, empty, -1
        counts[i] = c
        starts[i] = pos
        pos += 4 * c
    return counts, starts, pos


def _gather_echoes(
    raw: NDArray[np.uint8], counts: NDArray[np.int64], starts: NDArray[np.int64], big: bool, k: int
) -> NDArray[np.float32]:
    """The ``(n, k)`` NaN-padded float32 table of walked echo arrays (one fancy index)."""
    n = counts.size
    out = np.full((n, k), np.nan, np.float32)
    total = int(counts.sum())
    if total == 0:
        return out
    elem = np.repeat(np.arange(n), counts)
    first = np.repeat(np.cumsum(counts) - counts, counts)
    slot = np.arange(total) - first
    addr = starts[elem] + 4 * slot
    values = raw[addr[:, None] + np.arange(4)].reshape(-1).view(">f4" if big else "<f4")
    keep = slot < k
    out[elem[keep], slot[keep]] = values[keep]
    return out


def parse_multi_echo(raw: bytes | memoryview | NDArray[np.uint8], *, cdr: bool) -> MultiEchoLine:
    """Decode a serialized sensor_msgs/MultiEchoLaserScan (ROS 1, or ROS 2 CDR).

    Read straight from the bytes with numpy and a compiled walk over the echo arrays: a
    generic deserializer builds one Python object per pulse and echo.
    """
    buf = np.frombuffer(raw, np.uint8) if not isinstance(raw, np.ndarray) else raw
    data = bytes(buf[: min(len(buf), 4096)])
    try:
        if cdr:
            if len(data) < 4 or data[1] not in (0, 1):
                raise MessageDecodeError("not a CDR message (bad encapsulation header)")
            big = data[1] == 0
            e = ">" if big else "<"
            sec, nsec, slen = struct.unpack_from(e + "iII", data, 4)
            frame = data[16 : 16 + slen].rstrip(b"\0").decode("utf-8")
            pos = 16 + slen
            pos += (-(pos - 4)) % 4  # CDR aligns to the field size, from after the header
            seq = 0
        else:
            big, e = False, "<"
            seq, sec, nsec, slen = struct.unpack_from("<IIII", data, 0)
            frame = data[16 : 16 + slen].decode("utf-8")
            pos = 16 + slen
        if pos + 28 > len(buf):
            raise MessageDecodeError("message ends inside its header")
        head = struct.unpack_from(e + "7f", bytes(buf[pos : pos + 28]), 0)
    except (struct.error, UnicodeDecodeError) as exc:
        raise MessageDecodeError(f"bad MultiEchoLaserScan header ({exc})") from None
    angle_min, _angle_max, angle_inc, time_inc, _scan_time, range_min, range_max = head
    pos += 28
    counts, starts, end = _walk_echo_arrays(buf, pos, big)
    if end < 0:
        raise MessageDecodeError("MultiEchoLaserScan ranges are truncated")
    icounts, istarts, iend = _walk_echo_arrays(buf, end, big)
    if iend < 0:
        raise MessageDecodeError("MultiEchoLaserScan intensities are truncated")
    k = int(max(counts.max(initial=0), icounts.max(initial=0), 1))
    ranges = _gather_echoes(buf, counts, starts, big, k)
    if icounts.size == counts.size:
        intens = _gather_echoes(buf, icounts, istarts, big, k)
    else:
        # Drivers that measure no intensity send an empty array.
        intens = np.full_like(ranges, np.nan)
    return MultiEchoLine(
        stamp_ns=int(sec) * 1_000_000_000 + int(nsec),
        frame_id=frame,
        angle_min=float(angle_min),
        angle_increment=float(angle_inc),
        time_increment=float(time_inc),
        range_min=float(range_min),
        range_max=float(range_max),
        ranges=ranges,
        intensities=intens,
        seq=int(seq),
    )
