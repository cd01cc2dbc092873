"""PointCloud2 messages to scans and back, without ROS."""

from __future__ import annotations

from types import SimpleNamespace as Msg
from typing import Any

import numpy as np
import pytest

from reflectfilter.io.ros import MessageDecodeError, cloud_to_scan, encode_cloud
from reflectfilter.scan import ScanTuple


def _msg(cloud: Any, big: bool = False) -> Msg:
    fields = [
        Msg(name=f.name, offset=f.offset, datatype=f.datatype, count=f.count) for f in cloud.fields
    ]
    return Msg(
        height=cloud.height,
        width=cloud.width,
        fields=fields,
        is_bigendian=big,
        point_step=cloud.point_step,
        row_step=cloud.row_step,
        data=cloud.data,
        header=Msg(stamp=Msg(sec=1, nanosec=2), frame_id="laser"),
    )


def test_cloud_codec_round_trip_with_padded_rows_and_big_endian() -> None:
    rng = np.random.default_rng(0)
    scan = ScanTuple.from_arrays(
        rng.normal(size=(12, 3)).astype(np.float32),
        intensity=rng.integers(0, 100, 12),
        echo=np.tile([1, 2, 3], 4),
        beam=np.repeat(np.arange(4), 3),
        fields={"ring": np.arange(12, dtype=np.uint16), "big": np.arange(12, dtype=np.int64) << 40},
    )
    cloud = encode_cloud(scan, (3, 4))
    assert (cloud.height, cloud.width) == (3, 4)
    back = cloud_to_scan(_msg(cloud))
    np.testing.assert_array_equal(back.xyz, scan.xyz)
    np.testing.assert_array_equal(back.echo, scan.echo)
    np.testing.assert_array_equal(back.beam, scan.beam)
    np.testing.assert_array_equal(back.fields["ring"], scan.fields["ring"])
    np.testing.assert_array_equal(back.fields["big"], scan.fields["big"].astype(np.float64))
    # The same points in big endian with 8 bytes of padding after every row.
    rows = np.frombuffer(cloud.data.tobytes(), np.uint8).reshape(3, -1)
    swapped = np.zeros((3, cloud.row_step + 8), np.uint8)
    recs = np.frombuffer(rows.tobytes(), _dtype(cloud)).copy()
    be = recs.astype(_dtype(cloud).newbyteorder(">"))
    swapped[:, : cloud.row_step] = np.frombuffer(be.tobytes(), np.uint8).reshape(3, -1)
    msg = _msg(cloud, big=True)
    msg.row_step, msg.data = cloud.row_step + 8, swapped.reshape(-1)
    back_be = cloud_to_scan(msg)
    np.testing.assert_array_equal(back_be.xyz, scan.xyz)
    np.testing.assert_array_equal(back_be.beam, scan.beam)


def _dtype(cloud: Any) -> np.dtype[Any]:
    codes = {1: "i1", 2: "u1", 3: "i2", 4: "u2", 5: "i4", 6: "u4", 7: "f4", 8: "f8"}
    return np.dtype(
        {
            "names": [f.name for f in cloud.fields],
            "formats": ["<" + codes[f.datatype] for f in cloud.fields],
            "offsets": [f.offset for f in cloud.fields],
            "itemsize": cloud.point_step,
        }
    )


def test_cloud_pulses_from_ring_and_time_and_bad_clouds() -> None:
    ring = np.array([0, 0, 1, 1, 0], np.uint16)
    t = np.array([5, 5, 5, 5, 6], np.uint32)
    scan = ScanTuple.from_arrays(
        np.arange(15.0).reshape(5, 3), echo=[1, 2, 1, 2, 1], fields={"ring": ring, "t": t}
    )
    back = cloud_to_scan(_msg(encode_cloud(scan)))
    b = back.beam
    assert b is not None and b[0] == b[1] and b[2] == b[3] and len({b[0], b[2], b[4]}) == 3
    cloud = encode_cloud(scan)
    short = _msg(cloud)
    short.data = cloud.data[:-3]
    with pytest.raises(MessageDecodeError, match="too few"):
        cloud_to_scan(short)
    nox = _msg(cloud)
    nox.fields = [f for f in nox.fields if f.name != "x"]
    with pytest.raises(MessageDecodeError, match="lacks field 'x'"):
        cloud_to_scan(nox)
    named = ScanTuple.from_arrays(np.ones((2, 3)), echo=[1, 1], aliases={"echo": "return"})
    zero = encode_cloud(named)
    offset = next(f.offset for f in zero.fields if f.name == "return")
    data = zero.data.copy()
    data[offset] = 0  # a 0-based return number in the first point
    msg = _msg(zero)
    msg.data = data
    with pytest.raises(MessageDecodeError, match="1-based"):
        cloud_to_scan(msg)
