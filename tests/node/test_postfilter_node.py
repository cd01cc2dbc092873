"""``reflectfilter node --postfilter`` against a real roscore: the re-labelled scans equal
those ``reflectfilter postfilter`` writes for the same scans and poses, and ``~map`` is
latched.

A simulated trajectory past a wall mirror is published as a driver and a localiser would:
each scan in the sensor frame as a PointCloud2, its pose as a /tf transform ``map`` →
``laser`` at the scan's stamp. The file-based run gets the same scans as files named by
their stamps and the same poses as a pose file (the 3DRef layout).
"""

from __future__ import annotations

import sys
from pathlib import Path
from typing import Any

import numpy as np

from reflectfilter.config import Config
from reflectfilter.io.ros import cloud_arrays, encode_cloud
from reflectfilter.node.convert import cloud_view, stamp_ns

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
import ros_messages
from ros_messages import as_sent, to_msg

TIMEOUT = 300.0  # s: a loaded 2-core machine; never a figure the test asserts


def _tf(stamp: int, translation: Any, wxyz: Any) -> Any:
    import rospy
    from geometry_msgs.msg import Quaternion, Transform, TransformStamped, Vector3
    from std_msgs.msg import Header
    from tf2_msgs.msg import TFMessage

    w, x, y, z = (float(v) for v in wxyz)
    tr = TransformStamped(
        header=Header(stamp=rospy.Time(stamp // 10**9, stamp % 10**9), frame_id="map"),
        child_frame_id="laser",
        transform=Transform(
            translation=Vector3(*(float(v) for v in translation)),
            rotation=Quaternion(x, y, z, w),
        ),
    )
    return TFMessage(transforms=[tr])


class _Kept:
    def __init__(self, topic: str) -> None:
        import rospy
        from sensor_msgs.msg import PointCloud2

        self.items: list[Any] = []
        self.sub = rospy.Subscriber(
            topic, PointCloud2, self.items.append, queue_size=None, buff_size=1 << 26
        )


def _wait(what: Any, message: str, node: Any) -> Any:
    return ros_messages.wait_for(what, message, node, TIMEOUT)


def test_final_scans_equal_the_file_based_postfilter_and_the_map_is_latched(
    start_node: Any, tmp_path: Path
) -> None:
    import rospy
    from sensor_msgs.msg import PointCloud2
    from tf2_msgs.msg import TFMessage

    from reflectfilter.cli import main
    from reflectfilter.io import read_scan, write_scan
    from reflectfilter.sim import SensorModel
    from reflectfilter.sim.trajectory import load_trajectory, simulate_trajectory

    sims = simulate_trajectory(
        load_trajectory("mirror-pass"), SensorModel(step_deg=0.5, lines_per_second=20.0), seed=0
    )
    cfg = Config().updated(
        objects={"n_object": 20}, sensor={"angular_step_deg": 0.5, "line_step_deg": 3.0}
    )
    cfg_file = tmp_path / "low.yaml"
    cfg_file.write_text(cfg.to_yaml(), encoding="utf-8")
    stamps = [(1_700_000_100 + i) * 10**9 + 250_000_000 for i in range(len(sims))]
    names = [f"{t // 10**9}.{(t % 10**9) // 1000:06d}" for t in stamps]
    scans = [as_sent(s.scan.in_sensor_frame()) for s in sims]
    poses = [s.scan.viewpoint for s in sims]

    # The file-based run: scans named by their stamps, poses in a pose file.
    folder, out = tmp_path / "scans", tmp_path / "out"
    folder.mkdir()
    rows = []
    for name, scan, pose in zip(names, scans, poses, strict=True):
        write_scan(folder / f"{name}.pcd", scan)
        (w, x, y, z), (px, py, pz) = pose.rotation.tolist(), pose.translation.tolist()
        rows.append(" ".join(repr(v) for v in (float(name), px, py, pz, x, y, z, w)))
    (tmp_path / "poses.txt").write_text("\n".join(rows) + "\n", encoding="utf-8")
    args = [str(folder), "-o", str(out), "--poses", str(tmp_path / "poses.txt")]
    assert main(["postfilter", *args, "--config", str(cfg_file)]) == 0

    pub = rospy.Publisher("/rft6/points", PointCloud2, queue_size=100)
    tf_pub = rospy.Publisher("/tf", TFMessage, queue_size=100)
    labelled, final = _Kept("/rft6_node/labelled"), _Kept("/rft6_node/final")
    node = start_node(
        "rft6_node",
        "_topics:=/rft6/points",
        "--postfilter",
        "_fixed_frame:=map",
        f"_config:={cfg_file}",
        "_map_voxel:=0",
        "_map_rate:=5",
        "_end_after:=10",  # far above a scan's filter time: the sequence ends once, at the end
        "_queue_size:=20",
        cli=True,
    )
    try:
        _wait(
            lambda: (
                pub.get_num_connections()
                and tf_pub.get_num_connections()
                and labelled.sub.get_num_connections()
                and final.sub.get_num_connections()
            ),
            "the node to connect",
            node,
        )
        for i, (scan, pose, stamp) in enumerate(zip(scans, poses, stamps, strict=True)):
            tf_pub.publish(_tf(stamp, pose.translation, pose.rotation))
            pub.publish(to_msg(encode_cloud(scan), stamp, "laser"))
            _wait(lambda i=i: len(labelled.items) > i, f"the labelled scan {i}", node)
        # The input stops: after ~end_after the sequence is over and every scan is final.
        _wait(lambda: len(final.items) == len(scans), "the final scans", node)
        changed = 0
        for name, stamp, msg, first in zip(names, stamps, final.items, labelled.items, strict=True):
            assert stamp_ns(msg.header) == stamp and msg.header.frame_id == "laser"
            want = read_scan(out / f"{name}.pcd")
            got = cloud_arrays(cloud_view(msg))
            np.testing.assert_array_equal(got["label"], want.fields["label"])
            rxyz = np.column_stack([got["rx"], got["ry"], got["rz"]])
            want_r = np.column_stack([want.fields[k] for k in ("rx", "ry", "rz")])
            np.testing.assert_allclose(rxyz, want_r, atol=1e-5)
            np.testing.assert_array_equal(
                np.column_stack([got["x"], got["y"], got["z"]]), want.xyz.astype(np.float32)
            )
            changed += int((got["label"] != cloud_arrays(cloud_view(first))["label"]).sum())
        assert changed > 0  # the fused mirror re-labelled points the single scans missed

        # ~map is latched: a subscriber that comes after gets the map of all final scans.
        want_map = read_scan(out / "map.pcd")
        late = _Kept("/rft6_node/map")
        _wait(
            lambda: late.items and late.items[-1].width * late.items[-1].height == len(want_map),
            "the latched map of every scan",
            node,
        )
        msg = late.items[-1]
        assert msg.header.frame_id == "map"
        got = cloud_arrays(cloud_view(msg))
        np.testing.assert_array_equal(got["label"], want_map.fields["label"])
        np.testing.assert_array_equal(got["scan"], want_map.fields["scan"])
        np.testing.assert_allclose(
            np.column_stack([got["x"], got["y"], got["z"]]), want_map.xyz, atol=1e-4
        )
    finally:
        for s in (labelled.sub, final.sub):
            s.unregister()
        pub.unregister()
        tf_pub.unregister()
