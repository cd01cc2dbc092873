"""The layout a LAS/LAZ header declares, checked against the file before anything is read:
header and VLR sizes, point records, LAZ chunks. A lie about a count is an error naming
the file and the sizes, not an allocation of what is not there.
"""

from __future__ import annotations

import os
import struct
from typing import BinaryIO

from reflectfilter.errors import ScanFormatError
from reflectfilter.io.guard import check_exact_size

#: Smallest record of each point format (LAS 1.4, table 7 and its siblings); a record may
#: be longer (extra bytes), never shorter.
_RECORD_SIZES = {0: 20, 1: 28, 2: 26, 3: 34, 4: 57, 5: 63, 6: 30, 7: 36, 8: 38, 9: 59, 10: 67}
#: Public header size of LAS 1.0-1.2, 1.3, 1.4.
_HEADER_SIZES = {2: 227, 3: 235, 4: 375}
_VLR_HEADER = 54
_LASZIP = (b"laszip encoded", 22204)


def check_layout(where: str, fh: BinaryIO) -> int:
    """The point count of a LAS/LAZ file, once the sizes its header declares (header, VLRs,
    point records, LAZ chunks) have been checked against the file, before laspy allocates
    anything from them."""
    size = os.fstat(fh.fileno()).st_size
    head = fh.read(375)
    if head[:4] != b"LASF":
        raise ScanFormatError(f"{where}: not a LAS/LAZ file (no LASF signature)")
    if len(head) < _HEADER_SIZES[2]:
        raise ScanFormatError(
            f"{where}: truncated LAS header (expected {_HEADER_SIZES[2]} bytes, found {len(head)})"
        )
    minor = head[25]
    header_size, offset, n_vlrs, point_format, record, count = struct.unpack_from(
        "<HIIBHI", head, 94
    )
    least = _HEADER_SIZES[min(max(minor, 2), 4)]
    if header_size < least:
        raise ScanFormatError(
            f"{where}: header size {header_size} is below the {least} bytes of LAS 1.{minor}"
        )
    if header_size > size:
        raise ScanFormatError(
            f"{where}: truncated LAS header (expected {header_size} bytes, found {size})"
        )
    if not header_size <= offset <= size:
        raise ScanFormatError(
            f"{where}: offset_to_point_data {offset} lies outside the file "
            f"({header_size} header bytes, {size} bytes in all)"
        )
    evlr_start = 0
    if minor >= 4:
        evlr_start, n_evlrs, count64 = struct.unpack_from("<QIQ", head, 235)
        if count not in (0, count64):
            raise ScanFormatError(
                f"{where}: legacy point count {count} contradicts the point count {count64}"
            )
        count = count64
        evlr_start = evlr_start if n_evlrs else 0
    laszip = _check_vlrs(where, fh, header_size, offset, n_vlrs)
    kind = point_format & 0x3F
    if kind not in _RECORD_SIZES:
        raise ScanFormatError(f"{where}: unknown LAS point format {kind}")
    if record < _RECORD_SIZES[kind]:
        raise ScanFormatError(
            f"{where}: point records of {record} bytes are shorter than point format {kind}'s "
            f"{_RECORD_SIZES[kind]}"
        )
    if point_format & 0xC0:  # LAZ: bit 7 (and 6) mark compressed records
        _check_chunks(where, fh, size, offset, count, record, kind >= 6, laszip)
        return int(count)
    end = evlr_start or size
    if not offset <= end <= size:
        raise ScanFormatError(f"{where}: extended VLRs start at {end}, outside the point data")
    what = f"point data ({count} points of {record} bytes)"
    check_exact_size(where, what, count * record, end - offset)
    return int(count)


def _check_vlrs(where: str, fh: BinaryIO, start: int, end: int, count: int) -> bytes | None:
    """Walk the VLRs between the header and the points; the laszip VLR's data, if any."""
    room = end - start
    if count * _VLR_HEADER > room:
        raise ScanFormatError(
            f"{where}: {count} VLRs need at least {count * _VLR_HEADER} bytes, the header "
            f"leaves {room} before the point data"
        )
    fh.seek(start)
    data = fh.read(room)
    pos, laszip = 0, None
    for i in range(count):  # VLRs, not points: a few at most
        if pos + _VLR_HEADER > len(data):
            raise ScanFormatError(f"{where}: VLR {i + 1} of {count} runs into the point data")
        user = data[pos + 2 : pos + 18].rstrip(b"\0")
        record_id, length = struct.unpack_from("<HH", data, pos + 18)
        body = pos + _VLR_HEADER
        pos = body + length
        if pos > len(data):
            raise ScanFormatError(f"{where}: VLR {i + 1} of {count} runs into the point data")
        if (user, record_id) == _LASZIP:
            laszip = data[body:pos]
    return laszip


def _check_chunks(
    where: str,
    fh: BinaryIO,
    size: int,
    offset: int,
    count: int,
    record: int,
    layered: bool,
    laszip: bytes | None,
) -> None:
    """A LAZ file's points come in chunks (the laszip VLR says how many points each holds,
    the chunk table how many chunks there are): the count must fill the last one, and be
    the points the chunks hold where the file says (:func:`_laz_points`)."""
    if laszip is None:
        raise ScanFormatError(f"{where}: compressed point format without a laszip VLR")
    if len(laszip) < 16 or offset + 8 > size:
        raise ScanFormatError(f"{where}: truncated LAZ data")
    (chunk_size,) = struct.unpack_from("<I", laszip, 12)
    fh.seek(offset)
    (table,) = struct.unpack("<q", fh.read(8))
    if table == -1:  # written last: the file's last 8 bytes say where it is
        fh.seek(size - 8)
        (table,) = struct.unpack("<q", fh.read(8))
    if not offset + 8 <= table <= size - 8:
        raise ScanFormatError(f"{where}: LAZ chunk table at {table} lies outside the file")
    fh.seek(table)
    _, chunks = struct.unpack("<II", fh.read(8))
    if chunk_size != 0xFFFFFFFF and not (
        (chunks - 1) * chunk_size < count <= chunks * chunk_size or count == chunks == 0
    ):
        raise ScanFormatError(
            f"{where}: {count} points do not fill {chunks} LAZ chunks of {chunk_size} points"
        )
    held = _laz_points(where, fh, offset, record, layered, laszip)
    if held is not None and held != count:
        raise ScanFormatError(f"{where}: the header declares {count} points, the LAZ data {held}")


def _laz_points(
    where: str, fh: BinaryIO, offset: int, record: int, layered: bool, laszip: bytes
) -> int | None:
    """Points the chunks of a LAZ file hold, when the file says (None: it does not).

    The chunk table gives each chunk's bytes (and points, for chunks of varying size).
    Chunks of a fixed size are full but the last; in the layered formats (6-10) every
    chunk starts with its first record, uncompressed, and then its number of points.
    """
    try:
        import lazrs
    except ImportError:  # reading it will say which extra is missing
        return None
    fh.seek(offset)
    try:
        entries = [(int(p), int(b)) for p, b in lazrs.read_chunk_table(fh, lazrs.LazVlr(laszip))]
    except Exception as exc:  # lazrs raises its own error and OSError on a broken table
        text = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        raise ScanFormatError(f"{where}: unreadable LAZ chunk table ({text})") from None
    if not entries:
        return 0
    sizes = {p for p, _ in entries[:-1]}
    if len(sizes) > 1 or not layered:
        return sum(p for p, _ in entries) if len(sizes) > 1 else None
    last = offset + 8 + sum(b for _, b in entries[:-1])
    fh.seek(last + record)
    head = fh.read(4)
    if len(head) < 4:
        raise ScanFormatError(f"{where}: truncated LAZ data (the last chunk is missing)")
    (points,) = struct.unpack("<I", head)
    return entries[0][0] * (len(entries) - 1) + int(points)
