"""ROS 1 / ROS 2 (sqlite3, MCAP) bags: copies, results, assembly, corrupt messages, errors."""

from __future__ import annotations

import sys
from pathlib import Path
from types import ModuleType
from typing import Any

import numpy as np
import pytest

pytest.importorskip("rosbags")

from rosbags.highlevel import AnyReader

from reflectfilter.cli import main
from reflectfilter.errors import MissingExtraError, OutputError
from reflectfilter.io import read_scan, write_scan
from reflectfilter.io.bag import bag_info, iter_bag_scans
from reflectfilter.io.sources import iter_scans
from reflectfilter.prefilter.pipeline import PreFilter
from reflectfilter.scan import ScanTuple
from reflectfilter.stream import filter_bag

FORMATS = ("ros1", "sqlite3", "mcap")
OURS = ("/reflectfilter/labelled", "/reflectfilter/valid", "/reflectfilter/objects")


def _messages(path: Path) -> list[tuple[str, str, int, bytes]]:
    with AnyReader([path]) as reader:
        return [(c.topic, c.msgtype, t, bytes(raw)) for c, t, raw in reader.messages()]


def _decode(path: Path, topic: str) -> list[Any]:
    with AnyReader([path]) as reader:
        conns = [c for c in reader.connections if c.topic == topic]
        return [reader.deserialize(raw, c.msgtype) for c, _, raw in reader.messages(conns)]


def _cloud_bag(kit: ModuleType, path: Path, fmt: str, scans: list[ScanTuple]) -> None:
    """Clouds 3 s apart with chatter and a static transform around them."""
    with kit.BagMaker(path, fmt) as bag:
        bag.add("/points", "sensor_msgs/msg/PointCloud2")
        bag.add("/chatter", "std_msgs/msg/String")
        bag.add("/tf_static", "tf2_msgs/msg/TFMessage")
        t0 = kit.START_NS
        bag.write("/tf_static", t0, bag.tf(t0, "base_link", "laser", (1.0, 0, 0, 0)))
        for i, scan in enumerate(scans):
            t = t0 + (3 * i + 1) * kit.NS
            bag.write("/chatter", t - 5, bag.string(f"scan {i} coming"))
            bag.write("/points", t, bag.cloud(t - 10_000_000, scan))
            bag.write("/chatter", t + 5, bag.string(f"scan {i} done"))


@pytest.fixture(scope="module")
def scans(kit: ModuleType) -> list[ScanTuple]:
    return [kit.make_sweep(i).scan() for i in range(2)]


@pytest.fixture(scope="module")
def cli_labels(
    kit: ModuleType, scans: list[ScanTuple], tmp_path_factory: pytest.TempPathFactory
) -> list[np.ndarray]:
    """Labels the file-based CLI gives the scans as a bag carries them (float32 xyz)."""
    tmp = tmp_path_factory.mktemp("cli")
    _cloud_bag(kit, tmp / "in.bag", "ros1", scans)
    out = []
    for i, (_, scan) in enumerate(iter_scans(tmp / "in.bag")):
        write_scan(tmp / f"{i}.pcd", scan)
        assert main(["filter", str(tmp / f"{i}.pcd"), "-o", str(tmp / f"{i}.out.pcd")]) == 0
        out.append(np.asarray(read_scan(tmp / f"{i}.out.pcd").fields["label"]))
    return out


@pytest.mark.parametrize("fmt", FORMATS)
def test_filter_copies_every_message_and_adds_results(
    fmt: str,
    kit: ModuleType,
    scans: list[ScanTuple],
    cli_labels: list[np.ndarray],
    tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
) -> None:
    src, dst = kit.bag_path(tmp_path, fmt, "in"), kit.bag_path(tmp_path, fmt, "out")
    _cloud_bag(kit, src, fmt, scans)
    assert main(["filter", str(src), "-o", str(dst)]) == 0
    assert "2 scans" in capsys.readouterr().out
    before, after = _messages(src), _messages(dst)
    copied = [m for m in after if m[0] not in OURS]
    assert sorted(copied, key=lambda m: (m[2], m[0], m[3])) == sorted(
        before, key=lambda m: (m[2], m[0], m[3])
    )  # same topics, types, times and bytes
    assert len(before) == 7 and len(after) == 7 + 3 * len(scans)
    cloud_times = [t for topic, _, t, _ in before if topic == "/points"]
    for topic in OURS:
        assert [t for name, _, t, _ in after if name == topic] == cloud_times
    assert bag_info(dst).format.value == fmt

    labelled = [s for _, s in iter_bag_scans(dst, topics=["/reflectfilter/labelled"])]
    for scan, lab, want in zip(scans, labelled, cli_labels, strict=True):
        assert len(lab) == len(scan)
        np.testing.assert_array_equal(lab.fields["label"], want)
        np.testing.assert_array_equal(lab.beam, scan.beam)
        np.testing.assert_array_equal(lab.echo, scan.echo)
        np.testing.assert_allclose(lab.xyz, scan.xyz, atol=1e-5)
        assert {"rx", "ry", "rz", "ring"} <= set(lab.fields)
    valid = _decode(dst, "/reflectfilter/valid")
    assert [v.width for v in valid] == [int(np.isin(w, (0, 4)).sum()) for w in cli_labels]
    assert "label" not in {f.name for f in valid[0].fields}
    markers = _decode(dst, "/reflectfilter/objects")
    first = markers[0].markers
    assert first[0].action == 3  # DELETEALL, then an outline and a fill per object
    assert len(first) >= 3 and {m.type for m in first[1:]} == {4, 11}
    assert markers[0].markers[1].header.frame_id == "laser"


def test_labels_equal_prefilter_on_same_scans(kit: ModuleType, tmp_path: Path) -> None:
    """The library path: filter_bag with a PreFilter equals PreFilter on iter_scans."""
    scans = [kit.make_sweep(0).scan()]
    src, dst = tmp_path / "in", tmp_path / "out"
    _cloud_bag(kit, src, "mcap", scans)
    summary = filter_bag(src, dst, PreFilter().process, storage="sqlite3")
    assert summary.scans == 1 and summary.format.value == "sqlite3"
    ((_, scan),) = iter_scans(src)
    want = PreFilter().process(scan).labels
    ((_, lab),) = iter_bag_scans(dst, topics=["/reflectfilter/labelled"])
    np.testing.assert_array_equal(lab.fields["label"], want)


def _small(kit: ModuleType, seed: int) -> ScanTuple:
    scan = kit.make_sweep(0, seed=seed, lines=12).scan()
    return scan


@pytest.mark.parametrize("fmt", FORMATS)
def test_corrupt_message_is_reported_copied_and_run_goes_on(
    fmt: str, kit: ModuleType, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    src, dst = kit.bag_path(tmp_path, fmt, "in"), kit.bag_path(tmp_path, fmt, "out")
    garbage = b"\x00\x01\x00\x00" + bytes(range(7, 90))  # a cloud header, then nonsense
    with kit.BagMaker(src, fmt) as bag:
        bag.add("/points", "sensor_msgs/msg/PointCloud2")
        for i in range(3):
            t = kit.START_NS + i * kit.NS
            if i == 1:
                bag.raw("/points", t, garbage)
            else:
                bag.write("/points", t, bag.cloud(t, _small(kit, i)))
    assert main(["filter", str(src), "-o", str(dst)]) == 0
    out = capsys.readouterr()
    assert "2 scans" in out.out and "1 undecodable" in out.out
    warning = [line for line in out.err.splitlines() if "warning" in line]
    assert len(warning) == 1 and "/points at 1700000001.000000 s" in warning[0]
    copied = [m for m in _messages(dst) if m[0] == "/points"]
    assert [m[3] for m in copied][1] == garbage
    assert len([m for m in _messages(dst) if m[0] == OURS[0]]) == 2


def _line_bag(kit: ModuleType, path: Path, fmt: str, mount: str, sweeps: list[Any]) -> None:
    """MultiEchoLaserScan lines of the sweeps and the mount angle at 100 Hz."""
    with kit.BagMaker(path, fmt) as bag:
        bag.add("/scan_multi", "sensor_msgs/msg/MultiEchoLaserScan")
        if mount == "joint_states":
            bag.add("/joint_states", "sensor_msgs/msg/JointState")
        else:
            bag.add("/tf", "tf2_msgs/msg/TFMessage")
            bag.add("/tf_static", "tf2_msgs/msg/TFMessage")
            # laser in the spinning frame: the turntable pose of the simulator (x up).
            q0 = (0.5, -0.5, -0.5, -0.5)
            bag.write("/tf_static", kit.START_NS, bag.tf(kit.START_NS, "spin", "laser", q0))
        events: list[tuple[int, str, Any]] = []
        for sw in sweeps:
            for k in range(sw.times_ns.shape[0]):
                t = int(sw.times_ns[k, 0])
                events.append((t, "/scan_multi", (sw.ranges[k], sw.intensities[k])))
        end = max(e[0] for e in events) + 50_000_000
        for t in range(kit.START_NS - 20_000_000, end, 10_000_000):
            phi = kit.OMEGA * (t - kit.START_NS) / kit.NS
            events.append((t + 1, "mount", phi))  # published just after its stamp
        for t, topic, payload in sorted(events, key=lambda e: e[0]):
            if topic == "/scan_multi":
                bag.write(topic, t, bag.multi_echo(t, *payload))
            elif mount == "joint_states":
                bag.write("/joint_states", t, bag.joint_state(t - 1, payload))
            else:
                q = (np.cos(payload / 2), 0.0, 0.0, np.sin(payload / 2))
                bag.write("/tf", t, bag.tf(t - 1, "base_link", "spin", q))


@pytest.mark.parametrize(
    ("fmt", "mount"), [("ros1", "joint_states"), ("sqlite3", "tf"), ("mcap", "joint_states")]
)
def test_multiecho_assembly_reproduces_the_3d_scan(
    fmt: str, mount: str, kit: ModuleType, sweeps: list[Any], tmp_path: Path
) -> None:
    src = kit.bag_path(tmp_path, fmt, "lines")
    _line_bag(kit, src, fmt, mount, sweeps[:2])
    info = bag_info(src)
    assert info.source is not None and info.source.kind == "multiecho"
    assert info.source.mount == mount
    got = list(iter_scans(src))
    assert len(got) == 2
    for (key, scan), sw in zip(got, sweeps[:2], strict=True):
        want = sw.scan()
        assert key.topic == "/scan_multi"
        assert len(scan) == len(want)
        np.testing.assert_array_equal(scan.beam, want.beam)
        np.testing.assert_array_equal(scan.echo, want.echo)
        np.testing.assert_allclose(scan.intensity, want.intensity)
        np.testing.assert_allclose(scan.xyz, want.xyz, atol=2e-5)
        np.testing.assert_allclose(scan.fields["t"], want.fields["t"], atol=1e-6)
        np.testing.assert_allclose(scan.origin, 0.0, atol=1e-9)


def test_multiecho_bag_filtered_by_cli(
    kit: ModuleType, sweeps: list[Any], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    src, dst = tmp_path / "lines.bag", tmp_path / "out.bag"
    _line_bag(kit, src, "ros1", "joint_states", sweeps[:2])
    assert main(["filter", str(src), "-o", str(dst), "--joint", "laser_spin"]) == 0
    assert "2 scans" in capsys.readouterr().out
    scans = [s for _, s in iter_scans(src)]
    labelled = [s for _, s in iter_bag_scans(dst, topics=["/reflectfilter/labelled"])]
    assert len(labelled) == 2
    for scan, lab in zip(scans, labelled, strict=True):
        np.testing.assert_array_equal(lab.fields["label"], PreFilter().process(scan).labels)
    frames = {m.header.frame_id for m in _decode(dst, "/reflectfilter/labelled")}
    assert frames == {"laser_mount"}


def test_dual_return_clouds_pair_by_index(kit: ModuleType, tmp_path: Path) -> None:
    """Two organised clouds, one per return (Ouster style), become one two-echo scan."""
    rng = np.random.default_rng(3)
    h, w = 4, 50
    first = rng.uniform(1, 5, (h * w, 3))
    second = first * 1.3
    src = tmp_path / "dual"
    with kit.BagMaker(src, "sqlite3") as bag:
        for topic in ("/ouster/points", "/ouster/points2"):
            bag.add(topic, "sensor_msgs/msg/PointCloud2")
        for i in range(2):
            t = kit.START_NS + i * 100_000_000
            for topic, xyz in (("/ouster/points2", second), ("/ouster/points", first)):
                scan = ScanTuple.from_arrays(xyz + i, intensity=np.full(h * w, 7.0))
                msg = _organised(bag, t, scan, h, w)
                bag.write(topic, t + 1000, msg)
    info = bag_info(src)
    assert info.source is not None and info.source.kind == "dual"
    got = [s for _, s in iter_scans(src)]
    assert len(got) == 2
    for i, scan in enumerate(got):
        np.testing.assert_array_equal(scan.echo, np.repeat([1, 2], h * w))
        np.testing.assert_array_equal(scan.beam, np.tile(np.arange(h * w), 2))
        np.testing.assert_allclose(scan.xyz, np.vstack([first, second]) + i, atol=1e-5)


def _organised(bag: Any, t: int, scan: ScanTuple, h: int, w: int) -> Any:
    from reflectfilter.io.ros import encode_cloud

    c = encode_cloud(scan, (h, w))
    T = bag.ts.types
    PF = T["sensor_msgs/msg/PointField"]
    return T["sensor_msgs/msg/PointCloud2"](
        header=bag.header(t, "os_sensor"),
        height=c.height,
        width=c.width,
        fields=[
            PF(name=f.name, offset=f.offset, datatype=f.datatype, count=f.count)
            for f in c.fields
            if f.name != "echo"
        ],
        is_bigendian=False,
        point_step=c.point_step,
        row_step=c.row_step,
        data=c.data,
        is_dense=True,
    )


def test_info_lists_topics_and_the_guess(
    kit: ModuleType, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    src = tmp_path / "in.bag"
    _cloud_bag(kit, src, "ros1", [_small(kit, 0)])
    assert main(["info", str(src)]) == 0
    out = capsys.readouterr().out
    assert "/chatter" in out and "std_msgs/msg/String" in out
    assert "scan source: cloud: /points" in out and "return" in out


def _one_error_line(capsys: pytest.CaptureFixture[str]) -> str:
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1, err
    assert err[0].startswith("reflectfilter: error: ")
    return err[0]


def test_broken_bags_exit_2_with_one_line_and_no_output(
    kit: ModuleType, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    garbage = tmp_path / "garbage.bag"
    garbage.write_bytes(b"not a bag at all" * 100)
    assert main(["filter", str(garbage), "-o", str(tmp_path / "o1.bag")]) == 2
    assert "garbage.bag" in _one_error_line(capsys)
    good = tmp_path / "good.bag"
    _cloud_bag(kit, good, "ros1", [_small(kit, 0)])
    cut = tmp_path / "cut.bag"
    cut.write_bytes(good.read_bytes()[: good.stat().st_size // 2])
    assert main(["filter", str(cut), "-o", str(tmp_path / "o2.bag")]) == 2
    assert "cut.bag" in _one_error_line(capsys)
    assert main(["info", str(tmp_path / "missing")]) == 2
    _one_error_line(capsys)
    assert main(["filter", str(good), "-o", str(tmp_path / "o3.bag"), "-t", "/chatter"]) == 2
    assert "/chatter" in _one_error_line(capsys)
    assert main(["filter", str(good), "-o", str(tmp_path / "o4")]) == 2  # ROS 1 → ROS 2
    _one_error_line(capsys)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["cut.bag", "garbage.bag", "good.bag"]


def _tree(folder: Path) -> dict[str, bytes]:
    return {str(p.relative_to(folder)): p.read_bytes() for p in folder.rglob("*") if p.is_file()}


@pytest.mark.parametrize("fmt", FORMATS)
def test_a_bag_is_never_written_over_or_into_its_input(
    kit: ModuleType, tmp_path: Path, capsys: pytest.CaptureFixture[str], fmt: str
) -> None:
    src = kit.bag_path(tmp_path, fmt, "in")
    _cloud_bag(kit, src, fmt, [_small(kit, 0)])
    before = _tree(tmp_path)
    same = [src, tmp_path / "." / src.name]
    if src.is_dir():
        same.append(src / "inner")  # a ROS 2 bag is its folder
    else:
        (tmp_path / "link.bag").symlink_to(src)
        same.append(tmp_path / "link.bag")
        before = _tree(tmp_path)
    for dst in same:
        assert main(["filter", str(src), "-o", str(dst)]) == 2
        assert "input" in _one_error_line(capsys)
        assert _tree(tmp_path) == before  # nothing read into, nothing left beside


def test_failure_mid_run_leaves_no_output(kit: ModuleType, tmp_path: Path) -> None:
    src, dst = tmp_path / "in", tmp_path / "out"
    _cloud_bag(kit, src, "mcap", [_small(kit, 0), _small(kit, 1)])
    calls = 0

    def process(scan: ScanTuple) -> Any:
        nonlocal calls
        calls += 1
        if calls == 2:
            raise OutputError("disk full (simulated)")
        return PreFilter().process(scan)

    with pytest.raises(OutputError):
        filter_bag(src, dst, process)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["in"]
    # A good run then replaces nothing but creates it; a second run replaces it.
    filter_bag(src, dst, PreFilter().process)
    filter_bag(src, dst, PreFilter().process)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["in", "out"]


def test_missing_rosbags_names_the_extra(
    kit: ModuleType,
    tmp_path: Path,
    monkeypatch: pytest.MonkeyPatch,
    capsys: pytest.CaptureFixture[str],
) -> None:
    src = tmp_path / "in.bag"
    _cloud_bag(kit, src, "ros1", [_small(kit, 0)])
    for name in [m for m in sys.modules if m == "rosbags" or m.startswith("rosbags.")]:
        monkeypatch.setitem(sys.modules, name, None)
    with pytest.raises(MissingExtraError, match=r"reflectfilter\[bags\]"):
        list(iter_scans(src))
    assert main(["filter", str(src), "-o", str(tmp_path / "out.bag")]) == 2
    assert "pip install 'reflectfilter[bags]'" in _one_error_line(capsys)
