"""PointCloud2 messages ↔ scans, without ROS.

Nothing here imports ``rosbags`` or ``rclpy``: clouds are read from any object with the
``sensor_msgs/PointCloud2`` attributes (a rosbags message, an rclpy message, a namespace),
and what is written back comes out as plain arrays for :mod:`reflectfilter.io.bag` (or a
user's own node) to wrap into messages. So a ROS node can call these functions on the
messages it receives. MultiEchoLaserScan lines are decoded in
:mod:`reflectfilter.io.laserscan`, markers of the found objects made in
:mod:`reflectfilter.io.markers`.

Pulse pairing of one cloud: an ``echo``/``return``/``return_number`` field gives
the echo number and ``beam`` the pulse id; without ``beam``, the echoes of one pulse are
the points that share ``ring`` and firing time (``t``, ``time``, ...) or ``ring`` and a column
index; with neither, pairing is left to :func:`reflectfilter.prefilter.pulses.pulse_ids`
(direction).

>>> import numpy as np
>>> from types import SimpleNamespace as NS
>>> scan = ScanTuple.from_arrays([[1.0, 0, 0], [2.0, 0, 0]], intensity=[5, 3], echo=[1, 2],
...                              beam=[7, 7])
>>> cloud = encode_cloud(scan)
>>> msg = NS(height=cloud.height, width=cloud.width, fields=[NS(name=f.name, offset=f.offset,
...          datatype=f.datatype, count=f.count) for f in cloud.fields], is_bigendian=False,
...          point_step=cloud.point_step, row_step=cloud.row_step, data=cloud.data)
>>> back = cloud_to_scan(msg)
>>> back.xyz.tolist(), back.echo.tolist(), back.beam.tolist()
([[1.0, 0.0, 0.0], [2.0, 0.0, 0.0]], [1, 2], [7, 7])
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from reflectfilter.errors import ScanFormatError
from reflectfilter.io.columns import ECHO_NAMES
from reflectfilter.labels import Label
from reflectfilter.scan import Pose, ScanTuple

__all__ = [
    "KEPT_LABELS",
    "CloudData",
    "CloudField",
    "MessageDecodeError",
    "cloud_arrays",
    "cloud_to_scan",
    "dual_clouds_to_scan",
    "encode_cloud",
    "stamp_of",
    "valid_cloud_scan",
]

#: sensor_msgs/PointField datatypes.
POINT_FIELD_DTYPES: dict[int, str] = {1: "i1", 2: "u1", 3: "i2", 4: "u2", 5: "i4", 6: "u4", 7: "f4"}
POINT_FIELD_DTYPES[8] = "f8"
_DATATYPE_OF = {np.dtype(v).str[1:]: k for k, v in POINT_FIELD_DTYPES.items()}
#: Fields that carry a point's firing time (pulses are the points sharing ring and time).
TIME_NAMES = ("t", "time", "timestamp", "offset_time", "time_offset")
#: Fields that carry a column index of the sensor's firing pattern.
COLUMN_NAMES = ("column", "col", "column_index")
#: Labels whose points a map should keep: trusted surfaces and what was seen through glass.
KEPT_LABELS = (Label.VALID, Label.BEHIND_GLASS)


class MessageDecodeError(ScanFormatError):
    """One message cannot be decoded (bad layout, truncated data, missing field)."""


# --- PointCloud2 -> scan ---------------------------------------------------------------------


def cloud_arrays(msg: Any) -> dict[str, NDArray[Any]]:
    """The named per-point columns of a PointCloud2, in point order (row-major).

    Vectorised: one structured view over the byte buffer, whatever the point layout or row
    padding; fields with ``count > 1`` come out as ``(n, count)`` arrays, in native byte order.
    """
    height, width = int(msg.height), int(msg.width)
    point_step, row_step = int(msg.point_step), int(msg.row_step)
    order = ">" if bool(msg.is_bigendian) else "<"
    names: list[str] = []
    formats: list[Any] = []
    offsets: list[int] = []
    for f in msg.fields:
        name, datatype, count = str(f.name), int(f.datatype), int(f.count)
        if datatype not in POINT_FIELD_DTYPES:
            raise MessageDecodeError(f"field '{name}' has unknown PointField datatype {datatype}")
        if name in names or not name:
            # PCL pads with repeated or empty names; such columns carry no data.
            continue
        base = np.dtype(order + POINT_FIELD_DTYPES[datatype])
        count = max(count, 1)
        if int(f.offset) + base.itemsize * count > point_step:
            raise MessageDecodeError(f"field '{name}' reaches beyond point_step {point_step}")
        names.append(name)
        formats.append(base if count == 1 else (base, (count,)))
        offsets.append(int(f.offset))
    n = height * width
    data = np.asarray(msg.data, dtype=np.uint8).reshape(-1)
    if n and (
        row_step < width * point_step or data.size < (height - 1) * row_step + width * point_step
    ):
        raise MessageDecodeError(
            f"data holds {data.size} bytes, too few for {height} x {width} points of {point_step} "
            f"bytes (row_step {row_step})"
        )
    if not names:
        raise MessageDecodeError("cloud has no fields")
    dtype = np.dtype(
        {"names": names, "formats": formats, "offsets": offsets, "itemsize": point_step}
    )
    if n == 0:
        records = np.zeros(0, dtype)
    else:
        # Rows may be padded: stride by row_step, then flatten to point order.
        records = np.ndarray(
            (height, width), dtype, buffer=data.data, strides=(row_step, point_step)
        ).reshape(-1)
    return {
        k: np.ascontiguousarray(records[k]).astype(records[k].dtype.newbyteorder("="))
        for k in names
    }


def cloud_to_scan(msg: Any, viewpoint: Pose | None = None) -> ScanTuple:
    """The scan of one PointCloud2 holding all echoes of its pulses (see the module doc).

    Every point is kept, in cloud order (invalid NaN points too: the range filter labels
    them ``filtered``), so the labelled cloud lines up with the input one.
    """
    cols = cloud_arrays(msg)
    return _scan_from_cloud_columns(cols, viewpoint)


def _scan_from_cloud_columns(cols: dict[str, NDArray[Any]], viewpoint: Pose | None) -> ScanTuple:
    for axis in "xyz":
        if axis not in cols:
            raise MessageDecodeError(f"cloud lacks field '{axis}'")
        if cols[axis].ndim != 1:
            raise MessageDecodeError(f"field '{axis}' must have count 1")
    xyz = np.column_stack([cols.pop(a).astype(np.float64) for a in "xyz"])
    n = xyz.shape[0]
    aliases: dict[str, str] = {}
    intensity = np.zeros(n, np.float32)
    for name in ("intensity", "i", "intensities"):
        if name in cols and cols[name].ndim == 1:
            intensity = cols.pop(name).astype(np.float32)
            if name != "intensity":
                aliases["intensity"] = name
            break
    echo = np.ones(n, np.uint8)
    echo_name = next((k for k in ECHO_NAMES if k in cols and cols[k].ndim == 1), None)
    if echo_name is not None:
        values = cols.pop(echo_name)
        if n and (values.min() < 1 or values.max() > 255):
            raise MessageDecodeError(
                f"field '{echo_name}' must be a 1-based return number in 1..255, "
                f"found {values.min()}..{values.max()}"
            )
        echo = values.astype(np.uint8)
        if echo_name != "echo":
            aliases["echo"] = echo_name
    beam: NDArray[np.int64] | None = None
    if "beam" in cols and cols["beam"].ndim == 1:
        beam = cols.pop("beam").astype(np.int64)
    elif "ring" in cols and cols["ring"].ndim == 1:
        pair = next((k for k in (*TIME_NAMES, *COLUMN_NAMES) if k in cols), None)
        if pair is not None and cols[pair].ndim == 1:
            beam = _pulse_ids(cols["ring"], cols[pair])
    for clash in ("echo", "beam", "intensity"):
        # A second field of a core name (e.g. both 'return' and 'echo') is kept renamed.
        if clash in cols:
            cols[f"{clash}_input"] = cols.pop(clash)
    try:
        return ScanTuple(xyz, intensity, echo, beam, cols, viewpoint or Pose(), aliases)
    except ScanFormatError:
        raise
    except Exception as exc:  # ScanDataError: inconsistent columns of a malformed cloud
        raise MessageDecodeError(str(exc)) from None


def _pulse_ids(ring: NDArray[Any], key: NDArray[Any]) -> NDArray[np.int64]:
    """One id per distinct (ring, firing time or column): the echoes of one pulse share it."""
    pairs = np.column_stack([ring.astype(np.float64), key.astype(np.float64)])
    _, inverse = np.unique(pairs, axis=0, return_inverse=True)
    out: NDArray[np.int64] = inverse.reshape(-1).astype(np.int64)
    return out


def dual_clouds_to_scan(first: Any, second: Any, viewpoint: Pose | None = None) -> ScanTuple:
    """The scan of a dual-return lidar that publishes one organised cloud per return.

    Point ``i`` of both clouds is the same pulse (beam ``i``); the first cloud's points get
    echo 1, the second's echo 2. Fields the two clouds do not share are dropped.
    """
    a, b = cloud_arrays(first), cloud_arrays(second)
    na, nb = len(next(iter(a.values()))), len(next(iter(b.values())))
    if na != nb:
        raise MessageDecodeError(f"the two returns' clouds differ in size ({na} and {nb} points)")
    common = [k for k in a if k in b and a[k].shape[1:] == b[k].shape[1:]]
    for drop in ECHO_NAMES:
        # Each cloud is one return; a per-cloud return field would contradict that.
        if drop in common:
            common.remove(drop)
    cols = {k: np.concatenate([a[k], b[k].astype(a[k].dtype)]) for k in common}
    echo = np.concatenate([np.ones(na, np.uint8), np.full(nb, 2, np.uint8)])
    beam = np.concatenate([np.arange(na), np.arange(nb)]).astype(np.int64)
    cols.pop("beam", None)
    scan = _scan_from_cloud_columns(cols, viewpoint)
    return ScanTuple(
        scan.xyz, scan.intensity, echo, beam, scan.fields, scan.viewpoint, scan.aliases
    )


# --- scan -> PointCloud2 ---------------------------------------------------------------------


@dataclass(frozen=True, slots=True)
class CloudField:
    """One sensor_msgs/PointField."""

    name: str
    offset: int
    datatype: int
    count: int = 1


@dataclass(frozen=True, slots=True)
class CloudData:
    """The parts of a PointCloud2 message (little endian, dense rows)."""

    fields: tuple[CloudField, ...]
    point_step: int
    height: int
    width: int
    data: NDArray[np.uint8]

    @property
    def row_step(self) -> int:
        return self.point_step * self.width

    @property
    def is_dense(self) -> bool:
        return False


def _cloud_column(name: str, values: NDArray[Any]) -> NDArray[Any]:
    """A column in a PointField type: int64 (none in ROS) narrows when it fits, else float64."""
    arr = np.asarray(values)
    if arr.dtype == np.bool_:
        return arr.astype(np.uint8)
    if arr.dtype == np.float16:
        return arr.astype(np.float32)
    if arr.dtype.kind in "iu" and arr.dtype.itemsize == 8:
        if arr.size == 0:
            return arr.astype(np.int32)
        for small in (np.int32, np.uint32):
            info = np.iinfo(small)
            if arr.min() >= info.min and arr.max() <= info.max:
                return arr.astype(small)
        return arr.astype(np.float64)
    if arr.dtype.str[1:] not in _DATATYPE_OF:
        raise ScanFormatError(
            f"field '{name}' has dtype {arr.dtype}, which a PointCloud2 cannot hold"
        )
    return arr


def encode_cloud(scan: ScanTuple, layout: tuple[int, int] | None = None) -> CloudData:
    """A scan as the parts of a PointCloud2: x y z intensity float32, echo uint8, beam
    int32, then every extra field (so a labelled scan carries ``label`` and ``rx ry rz``).

    Core fields keep the names they came with (``scan.aliases``). ``layout`` is
    ``(height, width)`` for an organised cloud; by default the cloud is one row. Fields are
    aligned to their size (as C structs are), which every PointCloud2 reader handles.
    """
    n = len(scan)

    def name(core: str) -> str:
        return scan.aliases.get(core, core)

    columns: list[tuple[str, NDArray[Any]]] = [
        (name(a), scan.xyz[:, i].astype(np.float32)) for i, a in enumerate("xyz")
    ]
    columns.append((name("intensity"), scan.intensity.astype(np.float32)))
    columns.append((name("echo"), scan.echo.astype(np.uint8)))
    if scan.beam is not None:
        columns.append((name("beam"), _cloud_column("beam", scan.beam)))
    columns.extend((k, _cloud_column(k, v)) for k, v in scan.fields.items())
    seen: set[str] = set()
    for key, _ in columns:
        if key in seen:
            raise ScanFormatError(f"field '{key}' would be written twice")
        seen.add(key)
    dtype = np.dtype(
        {
            "names": [k for k, _ in columns],
            "formats": [
                v.dtype.newbyteorder("<")
                if v.ndim == 1
                else (v.dtype.newbyteorder("<"), v.shape[1:])
                for k, v in columns
            ],
        },
        align=True,
    )
    records = np.zeros(n, dtype)
    for key, values in columns:
        records[key] = values
    fields = tuple(
        CloudField(
            key,
            int(dtype.fields[key][1]),  # type: ignore[index]
            _DATATYPE_OF[values.dtype.str[1:]],
            1 if values.ndim == 1 else int(np.prod(values.shape[1:])),
        )
        for key, values in columns
    )
    height, width = layout if layout is not None and layout[0] * layout[1] == n else (1, n)
    data = np.frombuffer(records.tobytes(), np.uint8)
    return CloudData(fields, dtype.itemsize, height, width, data)


def as_published(scan: ScanTuple) -> ScanTuple:
    """The scan a cloud of :func:`encode_cloud` carries: positions and intensities rounded
    to float32, the rest as it is. What a node filters of a scan that was published, so what
    a file-based run must filter to give the same labels.

    >>> scan = ScanTuple.from_arrays([[0.1, 0, 0]], intensity=[3.0])
    >>> as_published(scan).xyz[0, 0] == np.float64(np.float32(0.1))
    np.True_
    """
    return ScanTuple(
        scan.xyz.astype(np.float32).astype(np.float64),
        scan.intensity.astype(np.float32),
        scan.echo,
        scan.beam,
        dict(scan.fields),
        scan.viewpoint,
        dict(scan.aliases),
    )


def valid_cloud_scan(labelled: ScanTuple) -> ScanTuple:
    """The points a map should keep (:data:`KEPT_LABELS`: valid, and real surfaces seen
    through glass), from a labelled scan, with the input's fields only (their ``rx ry rz``
    equal ``x y z`` and the labelled cloud has the labels)."""
    labels = np.asarray(labelled.fields["label"])
    kept = labelled.select(np.isin(labels, np.asarray(KEPT_LABELS, np.uint8)))
    fields = {k: v for k, v in kept.fields.items() if k not in ("label", "rx", "ry", "rz")}
    return ScanTuple(
        kept.xyz, kept.intensity, kept.echo, kept.beam, fields, kept.viewpoint, kept.aliases
    )


def stamp_of(header: Any) -> int:
    """Nanoseconds of a std_msgs/Header stamp (rosbags and rclpy spell it the same)."""
    return int(header.stamp.sec) * 1_000_000_000 + int(header.stamp.nanosec)
