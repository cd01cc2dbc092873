"""The client-free parts added for a fast node and its post-filter: outputs built from the
received cloud's own bytes, the filter thread's per-stage times and its poses, the fused
map's voxels and the tf pose look-up. No ROS needed: messages are plain namespaces."""

from __future__ import annotations

import struct
from types import SimpleNamespace as Msg
from typing import Any

import numpy as np
import pytest

from reflectfilter.config import Config
from reflectfilter.errors import ScanDataError
from reflectfilter.io.ros import cloud_arrays
from reflectfilter.node.convert import cloud_scan, cloud_view, labelled_cloud, valid_cloud
from reflectfilter.node.postfilter import TfPoses, VoxelMap
from reflectfilter.node.worker import STAGES, FilterWorker, Pending
from reflectfilter.scan import Pose, ScanTuple


def _field(name: str, offset: int, datatype: int) -> Msg:
    return Msg(name=name, offset=offset, datatype=datatype, count=1)


def _cloud(rows: list[tuple[float, float, float, float, int]], pad: int = 0) -> Msg:
    """A rospy-like PointCloud2: x y z intensity float32, then a driver's own ``label``
    uint8 (a clash with the output's field), 20 bytes a point."""
    data = b"".join(struct.pack("<4fB3x", *r) for r in rows) + b"\xee" * pad
    fields = [_field(a, 4 * i, 7) for i, a in enumerate(("x", "y", "z", "intensity"))]
    fields.append(_field("label", 16, 2))
    return Msg(
        header=Msg(seq=1, stamp=Msg(secs=3, nsecs=4), frame_id="laser"),
        height=1,
        width=len(rows),
        fields=fields,
        is_bigendian=False,
        point_step=20,
        row_step=20 * len(rows) + pad,
        data=data,
    )


def _arrays(parts: Any) -> dict[str, Any]:
    return cloud_arrays(
        Msg(
            height=parts.height,
            width=parts.width,
            fields=parts.fields,
            is_bigendian=False,
            point_step=parts.point_step,
            row_step=parts.row_step,
            data=parts.data,
        )
    )


ROWS = [(1.0, 2.0, 3.0, 10.0, 7), (4.0, 5.0, 6.0, 20.0, 8), (7.0, 8.0, 9.0, 30.0, 9)]


def _labelled(msg: Msg) -> ScanTuple:
    scan, _ = cloud_scan(msg)
    labels = np.array([3, 0, 4], np.uint8)  # mirrored, valid, behind glass
    corrected = scan.xyz.copy()
    corrected[0] = (-1.0, -2.0, -3.0)
    fields = {"label_input": scan.fields["label"], "label": labels}
    fields |= {k: corrected[:, i].astype(np.float32) for i, k in enumerate(("rx", "ry", "rz"))}
    return ScanTuple(scan.xyz, scan.intensity, scan.echo, scan.beam, fields)


def test_outputs_from_the_received_bytes_carry_every_input_field_and_the_labels() -> None:
    msg = _cloud(ROWS)
    view = cloud_view(msg)
    labelled = _labelled(msg)
    fast = labelled_cloud(labelled, None, view)
    # The input's 20 bytes a point come first, unchanged; label and rx ry rz behind them.
    assert fast.point_step == 36
    assert bytes(fast.data.reshape(3, 36)[:, :20].tobytes()) == msg.data
    cols = _arrays(fast)
    assert cols["label"].tolist() == [3, 0, 4]
    assert cols["label_input"].tolist() == [7, 8, 9]  # the driver's field, renamed
    assert cols["rx"].tolist() == [-1.0, 4.0, 7.0] and cols["rz"].tolist() == [-3.0, 6.0, 9.0]
    assert cols["x"].tolist() == [1.0, 4.0, 7.0] and cols["intensity"].tolist() == [10, 20, 30]
    valid = valid_cloud(labelled, view)
    # Labels 0 and 4 are kept: the second and third points' own bytes, input fields only.
    assert bytes(valid.data.tobytes()) == msg.data[20:]
    assert (valid.height, valid.width, valid.point_step) == (1, 2, 20)
    assert sorted(_arrays(valid)) == ["intensity", "label", "x", "y", "z"]


def test_padded_rows_are_encoded_from_the_scan() -> None:
    msg = _cloud(ROWS, pad=4)
    view = cloud_view(msg)
    cols = _arrays(labelled_cloud(_labelled(msg), None, view))
    assert cols["label"].tolist() == [3, 0, 4] and cols["label_input"].tolist() == [7, 8, 9]
    assert _arrays(valid_cloud(_labelled(msg), view))["x"].tolist() == [4.0, 7.0]


def _wall() -> ScanTuple:
    """A plain wall 4 m ahead: every point is valid, so rx ry rz are the points."""
    u, v = np.meshgrid(np.linspace(-1, 1, 30), np.linspace(-0.5, 0.5, 20))
    xyz = np.column_stack([np.full(u.size, 4.0), u.ravel(), v.ravel()])
    return ScanTuple.from_arrays(
        xyz, intensity=np.ones(u.size), echo=np.ones(u.size), beam=np.arange(u.size)
    )


def test_worker_times_every_stage_and_gives_the_labelled_scan_in_the_input_frame() -> None:
    published: list[Any] = []
    # A quarter turn about z and a shift: the fixed frame differs from the input frame.
    pose = Pose(np.array([10.0, -5.0, 1.0]), np.array([np.cos(np.pi / 4), 0, 0, np.sin(np.pi / 4)]))
    clock = iter(range(10**9, 10**12, 10**6))  # 1 ms per reading

    def publish(done: Any) -> None:
        done.times["encode"] = done.times["send"] = done.times["after"] = 0
        published.append(done)

    worker = FilterWorker(
        Config(), publish, clock=lambda: next(clock), place=lambda item: pose, window=5
    )
    scan = _wall()
    worker.submit(Pending("/points", 5 * 10**8, "laser", lambda: (scan, None)))
    done = worker.handle(worker.queue.get(timeout=0))  # type: ignore[arg-type]
    assert done is not None and done.world is not None and done.pose is pose
    # The filtered scan is the wall where the pose puts it: x = 4 becomes y = 4 - 5.
    np.testing.assert_allclose(done.world.xyz[:, 1], -1.0, atol=1e-12)
    np.testing.assert_allclose(done.world.viewpoint.translation, [10.0, -5.0, 1.0])
    lab = done.labelled
    assert (lab.fields["label"] == 0).all()
    np.testing.assert_array_equal(lab.xyz, scan.xyz)  # the input's points, as received
    back = np.column_stack([lab.fields[k] for k in ("rx", "ry", "rz")])
    np.testing.assert_allclose(back, scan.xyz, atol=1e-5)  # corrected, in the input frame
    st = worker.status()
    # One scan filtered in the calling thread: no previous one to let go out first.
    stages = [name for name in STAGES if name != "yield"]
    assert [name for name, _, _ in st.stages] == [*stages, "overhead", "own"]
    receive = dict((n, m) for n, m, _ in st.stages)["receive"]
    assert receive == pytest.approx((10**9 - 5 * 10**8) / 1e6)  # stamp to submit
    assert dict(st.values())["wait median ms"] == "1.0"  # submit to the worker: one tick


def test_voxel_map_keeps_the_first_point_of_each_voxel_over_many_scans() -> None:
    rng = np.random.default_rng(3)
    m = VoxelMap(0.25)
    parts = [rng.uniform(-20, 20, (60_000, 3)) for _ in range(5)]  # past the merge threshold
    for xyz in parts:
        m.add(ScanTuple.from_arrays(xyz, fields={"scan": np.zeros(len(xyz), np.uint32)}))
    allp = np.vstack(parts)
    cells = np.floor(allp / 0.25).astype(np.int64)
    _, first = np.unique(cells, axis=0, return_index=True)
    np.testing.assert_array_equal(m.scan().xyz, allp[np.sort(first)])
    assert m.points == first.size and m.version == 5
    whole = VoxelMap(0.0)
    whole.add(ScanTuple.from_arrays(parts[0]))
    assert len(whole.scan()) == 60_000  # voxel 0: every point, as the file-based map


def _tr(t: int, parent: str, child: str, xyz: tuple[float, ...], wxyz: tuple[float, ...]) -> Msg:
    w, x, y, z = wxyz
    return Msg(
        header=Msg(stamp=Msg(secs=t // 10**9, nsecs=t % 10**9), frame_id=parent),
        child_frame_id=child,
        transform=Msg(
            translation=Msg(x=xyz[0], y=xyz[1], z=xyz[2]), rotation=Msg(x=x, y=y, z=z, w=w)
        ),
    )


def test_tf_poses_chain_the_transforms_at_the_stamp_and_name_what_is_missing() -> None:
    poses = TfPoses("map")
    c, s = np.cos(np.pi / 4), np.sin(np.pi / 4)
    poses.add([_tr(0, "base", "laser", (0.5, 0, 0), (1, 0, 0, 0))], static=True)
    poses.add([_tr(10**9, "map", "base", (1, 2, 0), (c, 0, 0, s))])
    poses.add([_tr(2 * 10**9, "map", "base", (3, 2, 0), (c, 0, 0, s))])
    p = poses.pose("laser", 15 * 10**8)
    # Halfway: base at (2, 2, 0) turned 90° about z; the laser 0.5 m ahead of it: +y.
    np.testing.assert_allclose(p.translation, [2.0, 2.5, 0.0], atol=1e-12)
    np.testing.assert_allclose(p.rotation_matrix() @ [1, 0, 0], [0, 1, 0], atol=1e-12)
    with pytest.raises(ScanDataError, match=r"no tf from 'map' to 'laser' at 9\.000"):
        poses.pose("laser", 9 * 10**9, wait=0.05)


def test_live_postfilter_gives_out_every_scan_when_the_input_ends_and_numbers_the_map() -> None:
    from reflectfilter.node.postfilter import LivePostFilter
    from reflectfilter.node.worker import Filtered

    pose = Pose(np.array([2.0, 3.0, 0.0]), np.array([np.cos(0.3), 0, 0, np.sin(0.3)]))
    worker = FilterWorker(Config(), lambda done: None, place=lambda item: pose)
    given: list[Any] = []
    post = LivePostFilter(Config(), given.append, end_after=60.0)
    scan = _wall()

    def feed(stamp: int) -> Filtered:
        done = worker.handle(Pending("/points", stamp, "laser", lambda: (scan, None)))
        assert done is not None
        return done

    for k in range(3):  # the sensor stands still: nothing is final before the input ends
        assert post.push(feed(k + 1)) == []
    assert post.held == 3 and given == []
    out = post.end_sequence()
    assert [o.pending.stamp_ns for o in out] == [1, 2, 3] and given == out
    for o in out:
        # A plain wall: every point valid, rx ry rz its own position in the input frame.
        assert (o.labelled.fields["label"] == 0).all()
        back = np.column_stack([o.labelled.fields[k] for k in ("rx", "ry", "rz")])
        np.testing.assert_allclose(back, scan.xyz, atol=1e-5)
    for k in range(2):  # a new sequence; the map numbers its scans on
        post.push(feed(10 + k))
    post.end_sequence()
    m = post.map.scan()
    n = len(scan)
    np.testing.assert_array_equal(m.fields["scan"], np.repeat(np.arange(5), n))
    # The map is in the fixed frame: the wall 4 m ahead of the pose.
    np.testing.assert_allclose(m.xyz[:n], scan.transformed(pose).xyz, atol=1e-12)
    assert post.sequences == 2 and post.final == 5 and post.last_stamp_ns == 11
