"""LAS and LAZ files (laspy, with lazrs for LAZ): multi-return pulses in, labels out.

**Pulses.** The returns of one pulse share its ``gps_time``; within it they count up
``return_number`` = 1, 2, ... of ``number_of_returns``. A point starts a new pulse when its
time (and ``scanner_channel``) differs from the previous point's in time order, when its
return number does not grow, or when its ``number_of_returns`` differs. Without
``gps_time`` the same rule runs in file order (returns of a pulse are stored one after the
other). A ``beam`` extra-bytes field, written by this module when a scan has no time to
pair by, wins over both.

**Labels → classification** (:data:`CLASSIFICATION_CODES`; LAS 1.4 reserves 64–255 for
users): a point labelled *valid* keeps its input class (0–63: ground, building, ...), or
gets 1 (unclassified) when it had none; every other label is ``64 + label``:

    ====  ==============  ====================================================
    code  label           meaning
    ====  ==============  ====================================================
    65    mirror_surface  on the plane of a detected mirror
    66    glass_surface   on the plane of a detected glass pane
    67    mirrored        phantom behind a mirror; the real point is rx ry rz
    68    behind_glass    real surface seen through glass (kept in a map)
    69    filtered        removed by the range, box or outlier filters
    70    unresolved      on or behind a plane of undecided type
    ====  ==============  ====================================================

The input class of relabelled points is kept in the extra bytes ``classification_input``;
``rx ry rz`` (float32) are extra bytes too. Codes above 31 need point formats 6–10, so
output files are LAS 1.4 with point format 6 (7 with RGB, 8 with RGB and NIR); the other
LAS dimensions are carried over by name, every other field of the scan as extra bytes.
The sensor pose, which LAS has no place for, goes into a VLR (user ``reflectfilter``,
record 1: tx ty tz qw qx qy qz as float64) so a file written here reads back with it.

>>> import numpy as np
>>> labels, classes = np.array([0, 1, 3, 0], np.uint8), np.array([2, 2, 6, 6], np.uint8)
>>> classification_codes(labels, classes).tolist()
[2, 65, 67, 6]
>>> labels_from_classification(np.array([2, 65, 67, 6], np.uint8)).tolist()
[0, 1, 3, 0]
"""

from __future__ import annotations

import os
import struct
from collections.abc import Mapping
from pathlib import Path
from types import ModuleType
from typing import Any

import numpy as np
from numpy.typing import NDArray

from reflectfilter.errors import MissingExtraError, OutputError, ScanDataError, ScanFormatError
from reflectfilter.io.atomic import StrPath, atomic_write
from reflectfilter.io.guard import open_regular, refuse_empty
from reflectfilter.io.las_layout import check_layout
from reflectfilter.labels import Label
from reflectfilter.scan import Pose, ScanTuple

__all__ = [
    "CLASSIFICATION_CODES",
    "LABEL_CODE_BASE",
    "classification_codes",
    "labels_from_classification",
    "pulses_from_returns",
    "read_las",
    "write_las",
]

#: Labels other than valid are written as this + label.
LABEL_CODE_BASE = 64
#: LAS classification code of each label (valid: the input class, 1 without one).
CLASSIFICATION_CODES: Mapping[Label, int] = {
    lab: (1 if lab is Label.VALID else LABEL_CODE_BASE + int(lab)) for lab in Label
}
_VLR_USER, _VLR_RECORD = "reflectfilter", 1
#: Core dimensions that become ScanTuple core fields (the rest are carried as fields).
_CORE_DIMS = ("X", "Y", "Z", "intensity", "return_number")
#: Grid steps tried for coordinates, coarse to fine: the coarsest that loses nothing wins.
_SCALES = (1e-2, 1e-3, 1e-4, 1e-5, 1e-6, 1e-7)


def _laspy() -> ModuleType:
    try:
        import laspy
    except ImportError:
        raise MissingExtraError("laspy", "las") from None
    module: ModuleType = laspy
    return module


def classification_codes(
    labels: NDArray[np.uint8], input_classification: NDArray[Any] | None = None
) -> NDArray[np.uint8]:
    """LAS classification codes of per-point labels (see the module doc)."""
    labels = np.asarray(labels, np.uint8)
    if input_classification is None:
        kept = np.ones(labels.shape, np.uint8)
    else:
        inp = np.asarray(input_classification).astype(np.int64)
        # Classes of the standard range stay; user codes of the input cannot be told from ours.
        kept = np.where((inp >= 0) & (inp < LABEL_CODE_BASE), inp, 1).astype(np.uint8)
    out: NDArray[np.uint8] = np.where(labels == Label.VALID, kept, LABEL_CODE_BASE + labels).astype(
        np.uint8
    )
    return out


def labels_from_classification(codes: NDArray[Any]) -> NDArray[np.uint8]:
    """Per-point labels of a file written by :func:`write_las` (any other code: valid)."""
    c = np.asarray(codes).astype(np.int64)
    ours = (c > LABEL_CODE_BASE) & (c <= LABEL_CODE_BASE + max(Label))
    out: NDArray[np.uint8] = np.where(ours, c - LABEL_CODE_BASE, Label.VALID).astype(np.uint8)
    return out


def pulses_from_returns(
    return_number: NDArray[Any],
    number_of_returns: NDArray[Any] | None = None,
    gps_time: NDArray[Any] | None = None,
    channel: NDArray[Any] | None = None,
) -> NDArray[np.int64]:
    """Pulse id per point from LAS return numbering (see the module doc), vectorised.

    >>> pulses_from_returns(np.array([1, 2, 1, 1, 2, 3]), np.array([2, 2, 1, 3, 3, 3])).tolist()
    [0, 0, 1, 2, 2, 2]
    """
    r = np.asarray(return_number).astype(np.int64)
    n = r.size
    if n == 0:
        return np.zeros(0, np.int64)
    nr = np.zeros(n, np.int64) if number_of_returns is None else np.asarray(number_of_returns)
    if gps_time is None:
        order = np.arange(n)
    else:
        keys = (
            [np.asarray(gps_time)]
            if channel is None
            else [np.asarray(channel), np.asarray(gps_time)]
        )
        # Stable: returns of one time keep their file order, first return first.
        order = np.lexsort(keys[::-1]) if len(keys) > 1 else np.argsort(keys[0], kind="stable")
    r_s, nr_s = r[order], np.asarray(nr)[order]
    same = (r_s[1:] > r_s[:-1]) & (nr_s[1:] == nr_s[:-1])
    if gps_time is not None:
        g = np.asarray(gps_time)[order]
        same &= g[1:] == g[:-1]
        if channel is not None:
            ch = np.asarray(channel)[order]
            same &= ch[1:] == ch[:-1]
    new = np.concatenate([[True], ~same])
    ids = np.empty(n, np.int64)
    ids[order] = np.cumsum(new) - 1
    return ids


def _open_error(path: str, exc: Exception) -> Exception:
    text = str(exc)
    if "backend" in text.lower():
        return MissingExtraError("lazrs", "las")
    reason = text.splitlines()[0] if text else type(exc).__name__
    return ScanFormatError(f"{path}: not a readable LAS/LAZ file ({reason})")


def _viewpoint_of(las: Any) -> Pose | None:
    for vlr in las.header.vlrs:
        if (
            getattr(vlr, "user_id", "") == _VLR_USER
            and getattr(vlr, "record_id", -1) == _VLR_RECORD
        ):
            data = bytes(getattr(vlr, "record_data", b""))
            if len(data) == 56:
                v = struct.unpack("<7d", data)
                return Pose(np.asarray(v[:3]), np.asarray(v[3:]))
    return None


def read_las(path: StrPath, viewpoint: Pose | None = None) -> ScanTuple:
    """Read a LAS/LAZ file as one scan: returns → echoes, pulses by gps_time (module doc).

    ``viewpoint`` is the sensor pose; by default the one this module stored in the file,
    else the origin. Every LAS dimension besides x y z, intensity and return_number is
    carried as a field (``gps_time``, ``classification``, extra bytes, ...).
    """
    laspy = _laspy()
    where = os.fspath(path)
    with open_regular(path) as fh:
        n = check_layout(where, fh)
        if n == 0:
            raise ScanFormatError(f"{where}: has no points")
        fh.seek(0)
        try:
            las = laspy.read(fh, closefd=False)
        except OSError as exc:
            raise ScanFormatError(f"{where}: cannot read ({exc.strerror or exc})") from None
        except Exception as exc:  # laspy raises LaspyException and plain errors on bad data
            raise _open_error(where, exc) from None
    if len(las.points) != n:
        raise ScanFormatError(
            f"{where}: the header declares {n} points, the data holds {len(las.points)}"
        )
    xyz = np.column_stack([np.asarray(las.x), np.asarray(las.y), np.asarray(las.z)]).astype(
        np.float64
    )
    echo = np.asarray(las.return_number).astype(np.int64)
    if echo.min() < 1:
        raise ScanFormatError(
            f"{where}: return_number must be 1 or more (LAS counts returns from 1), found 0"
        )
    names = list(las.point_format.dimension_names)
    fields: dict[str, NDArray[Any]] = {}
    for name in names:
        if name in _CORE_DIMS:
            continue
        fields[name] = np.array(las[name])
    beam: NDArray[np.int64] | None = None
    if "beam" in fields:
        beam = fields.pop("beam").astype(np.int64)
    else:
        beam = pulses_from_returns(
            echo,
            fields.get("number_of_returns"),
            fields.get("gps_time"),
            fields.get("scanner_channel"),
        )
    pose = viewpoint or _viewpoint_of(las) or Pose()
    try:
        return ScanTuple(
            xyz,
            np.asarray(las.intensity).astype(np.float32),
            echo.astype(np.uint8),
            beam,
            fields,
            pose,
            {"echo": "return_number"},
        )
    except ScanDataError as exc:
        raise ScanFormatError(f"{where}: {exc}") from None


def _grid(values: NDArray[np.float64]) -> tuple[float, float]:
    """Scale and offset of one axis: the coarsest grid the values sit on, else 1 µm."""
    lo, hi = float(values.min()), float(values.max())
    span = hi - lo
    fallback: float | None = None
    for s in _SCALES:
        if span / s >= 2**31 - 2:
            break
        q = (values - lo) / s
        if np.abs(q - np.round(q)).max() < 1e-3:
            return s, lo
        if s >= 1e-6:
            fallback = s
    if fallback is None:
        raise OutputError(f"coordinates span {span:.0f} m, too much for LAS integer coordinates")
    return fallback, lo


def _pulse_counts(scan: ScanTuple) -> NDArray[np.uint8]:
    """number_of_returns of each point: the highest echo number of its pulse."""
    from reflectfilter.prefilter.pulses import pulse_ids

    _, ids = np.unique(pulse_ids(scan), return_inverse=True)
    ids = ids.reshape(-1)
    top = np.zeros(int(ids.max()) + 1 if ids.size else 0, np.int64)
    np.maximum.at(top, ids, scan.echo.astype(np.int64))
    out: NDArray[np.uint8] = top[ids].astype(np.uint8)
    return out


def write_las(path: StrPath, scan: ScanTuple, *, compress: bool | None = None) -> None:
    """Write a scan as LAS 1.4 (LAZ when the name ends in .laz or ``compress``), atomically.

    A ``label`` field (as :meth:`reflectfilter.prefilter.pipeline.Result.labelled_scan`
    adds) goes to the classification field with the documented codes; ``rx ry rz`` and other
    fields to extra bytes. Intensity is rounded to the LAS uint16 range. A scan with no points is
    refused (:func:`reflectfilter.io.guard.refuse_empty`).
    """
    laspy = _laspy()
    where = os.fspath(path)
    refuse_empty(where, scan)
    if compress is None:
        compress = Path(where).suffix.lower() == ".laz"
    if not np.isfinite(scan.xyz).all():
        raise OutputError(f"{where}: LAS cannot store non-finite coordinates")
    if len(scan) and scan.echo.max() > 15:
        raise OutputError(f"{where}: LAS return numbers end at 15, found {scan.echo.max()}")
    fields = dict(scan.fields)
    label = fields.pop("label", None)
    point_format = 6
    if {"red", "green", "blue"} <= fields.keys():
        point_format = 8 if "nir" in fields else 7
    header = laspy.LasHeader(point_format=point_format, version="1.4")
    grids = [_grid(scan.xyz[:, i]) if len(scan) else (1e-3, 0.0) for i in range(3)]
    header.scales = np.array([g[0] for g in grids])
    header.offsets = np.array([g[1] for g in grids])
    if not scan.viewpoint.is_identity():
        vp = scan.viewpoint
        header.vlrs.append(
            laspy.VLR(
                user_id=_VLR_USER,
                record_id=_VLR_RECORD,
                description="sensor viewpoint txyz qwxyz",
                record_data=struct.pack("<7d", *vp.translation, *vp.rotation),
            )
        )
    las = laspy.LasData(header)
    las.x, las.y, las.z = scan.xyz[:, 0], scan.xyz[:, 1], scan.xyz[:, 2]
    las.intensity = np.clip(np.round(scan.intensity), 0, 65535).astype(np.uint16)
    las.return_number = scan.echo
    if "number_of_returns" in fields:
        las.number_of_returns = np.asarray(fields.pop("number_of_returns")).astype(np.uint8)
    else:
        las.number_of_returns = _pulse_counts(scan) if len(scan) else scan.echo
    classification = fields.pop("classification", None)
    if label is not None:
        las.classification = classification_codes(np.asarray(label, np.uint8), classification)
        if classification is not None:
            fields["classification_input"] = np.asarray(classification)
    elif classification is not None:
        las.classification = np.asarray(classification).astype(np.uint8)
    if "scan_angle_rank" in fields and "scan_angle" not in fields:
        # Formats 0-5 store whole degrees; 6+ steps of 0.006°.
        rank = np.asarray(fields.pop("scan_angle_rank"), np.float64)
        las.scan_angle = np.round(rank / 0.006).astype(np.int16)
    if scan.beam is not None and "gps_time" not in fields:
        fields["beam"] = scan.beam
    standard = set(las.point_format.dimension_names) - set(_CORE_DIMS)
    for name, values in fields.items():
        arr = np.asarray(values)
        if name in standard:
            las[name] = arr
            continue
        _add_extra(las, laspy, where, name, arr)
    try:
        # A file object, not a name: laspy picks compression by a name's suffix, and the
        # temporary file's is .tmp.
        with atomic_write(where) as tmp, open(tmp, "wb") as fh:
            las.write(fh, do_compress=compress)
    except (OutputError, MissingExtraError):
        raise
    except Exception as exc:  # laspy: no LAZ backend, or a value out of a field's range
        text = str(exc)
        if compress and "backend" in text.lower():
            raise MissingExtraError("lazrs", "las") from None
        raise OutputError(
            f"{where}: cannot write LAS ({text.splitlines()[0] if text else exc})"
        ) from None


def _add_extra(las: Any, laspy: ModuleType, where: str, name: str, arr: NDArray[Any]) -> None:
    """One field as LAS extra bytes (numeric, 1-3 values per point, name ≤ 32 bytes)."""
    if arr.dtype == np.bool_:
        arr = arr.astype(np.uint8)
    elif arr.dtype == np.float16:
        arr = arr.astype(np.float32)
    if (
        arr.dtype.kind not in "fiu"
        or arr.ndim > 2
        or (arr.ndim == 2 and not 1 <= arr.shape[1] <= 3)
    ):
        raise OutputError(
            f"{where}: field '{name}' ({arr.dtype}, shape {arr.shape}) cannot be LAS extra bytes"
        )
    if len(name.encode()) > 32:
        raise OutputError(f"{where}: field name '{name}' is longer than LAS's 32 bytes")
    base = arr.dtype.newbyteorder("<").str[1:]
    kind = base if arr.ndim == 1 or arr.shape[1] == 1 else f"{arr.shape[1]}{base}"
    las.add_extra_dim(laspy.ExtraBytesParams(name=name, type=kind))
    las[name] = arr.reshape(len(arr), -1)[:, 0] if arr.ndim == 2 and arr.shape[1] == 1 else arr
