"""The scan source API, the one-at-a-time filter, and the ROS message codecs."""

from __future__ import annotations

from pathlib import Path
from types import ModuleType
from types import SimpleNamespace as Msg
from typing import Any

import numpy as np
import pytest

from reflectfilter.errors import ScanFormatError
from reflectfilter.io import write_scan
from reflectfilter.io.keys import ScanKey
from reflectfilter.io.laserscan import MultiEchoLine, parse_multi_echo
from reflectfilter.io.multiecho import JointStateMount, MultiEchoAssembler
from reflectfilter.io.ros import MessageDecodeError, cloud_to_scan, encode_cloud
from reflectfilter.io.sources import iter_scans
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


def test_iter_scans_over_files_and_folders(kit: ModuleType, tmp_path: Path) -> None:
    a = kit.make_sweep(0, lines=10).scan()
    b = kit.make_sweep(1, lines=10).scan()
    write_scan(tmp_path / "a.pcd", a)
    write_scan(tmp_path / "b.ply", b)
    (tmp_path / "notes.txt").write_text("not a scan")
    got = list(iter_scans(tmp_path))
    assert [Path(k.source).name for k, _ in got] == ["a.pcd", "b.ply"]
    assert [k.index for k, _ in got] == [0, 1]
    np.testing.assert_allclose(got[0][1].xyz, a.xyz, atol=1e-6)
    ((key, one),) = iter_scans(tmp_path / "a.pcd")
    assert str(key) == str(tmp_path / "a.pcd") and len(one) == len(a)
    with pytest.raises(ScanFormatError, match="no such file"):
        list(iter_scans(tmp_path / "missing.pcd"))
    with pytest.raises(ScanFormatError, match="apply to bags"):
        list(iter_scans(tmp_path / "a.pcd", topics=["/x"]))
    assert str(ScanKey("run.bag", 3, "/points", 1_500_000_000)) == "run.bag:/points@1.500000"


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


@pytest.mark.parametrize("fmt", ["ros1", "ros2"])
def test_multi_echo_parser_matches_rosbags(kit: ModuleType, fmt: str) -> None:
    pytest.importorskip("rosbags")
    bag = kit.BagMaker.__new__(kit.BagMaker)
    bag.fmt, bag.ts, bag.seq = fmt, kit.store_for(fmt), 0
    sw = kit.make_sweep(0)
    k = kit.LINES // 2  # a line across the mirror: some pulses have two echoes
    raw = bag.serialize(bag.multi_echo(1_234_567_890_123, sw.ranges[k], sw.intensities[k]))
    line = parse_multi_echo(raw, cdr=fmt == "ros2")
    assert line.stamp_ns == 1_234_567_890_123 and line.frame_id == "laser"
    assert line.ranges.shape == (kit.STEPS, 2)
    np.testing.assert_allclose(line.ranges, sw.ranges[k].astype(np.float32), equal_nan=True)
    np.testing.assert_allclose(line.intensities, sw.intensities[k], equal_nan=True)
    for cut in (10, len(raw) // 2, len(raw) - 1):
        with pytest.raises(MessageDecodeError):
            parse_multi_echo(raw[:cut], cdr=fmt == "ros2")


def test_assembler_waits_for_late_joint_states_and_cuts_half_turns() -> None:
    mount = JointStateMount()
    asm = MultiEchoAssembler(mount, turn_deg=180.0)
    omega = np.deg2rad(60.0)
    ranges = np.full((3, 1), 2.0, np.float32)
    scans = []
    for k in range(250):  # 250 lines of 25 ms: two half turns and a bit
        t = k * 25_000_000
        line = MultiEchoLine(t, "laser", -0.1, 0.1, 0.0, 0.1, 30.0, ranges, ranges * np.nan)
        scans += asm.add_line(line)
        mount.add(t - 10_000_000, ["spin"], [omega * (t - 10_000_000) / 1e9])  # lags the line
        scans += asm.poll()
    assert [s.lines for s in scans] == [120, 120]
    assert scans[1].stamp_ns == 120 * 25_000_000
    mount.add(250 * 25_000_000, ["spin"], [omega * 250 * 0.025])
    scans += asm.flush()
    assert [s.lines for s in scans] == [120, 120]  # the last 10 lines: too little of a turn
    assert asm.problems and "last scan dropped" in asm.problems[-1][1]
    first = scans[0].scan
    assert len(first) == 360 and first.beam is not None and first.beam.max() == 359


@pytest.mark.parametrize("name", ["clouds.bag", "clouds"])
def test_bag_scans_through_the_generic_readers(kit: ModuleType, tmp_path: Path, name: str) -> None:
    pytest.importorskip("rosbags")
    from reflectfilter.io import read_scan
    from reflectfilter.io.bag import write_cloud_bag

    scans = [kit.make_sweep(i, lines=8).scan() for i in range(3)]
    stamps = [kit.START_NS + i * kit.NS for i in range(3)]
    assert write_cloud_bag(tmp_path / name, list(zip(stamps, scans, strict=True))) == 3
    got = list(iter_scans(tmp_path / name))
    assert [k.stamp_ns for k, _ in got] == stamps and [k.index for k, _ in got] == [0, 1, 2]
    for (_, back), scan in zip(got, scans, strict=True):
        np.testing.assert_allclose(back.xyz, scan.xyz, atol=1e-5)
        np.testing.assert_array_equal(back.beam, scan.beam)
        np.testing.assert_allclose(back.fields["t"], scan.fields["t"])
    first = read_scan(tmp_path / name)
    np.testing.assert_array_equal(first.xyz, got[0][1].xyz)
