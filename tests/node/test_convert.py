"""Messages as a ROS 1 client hands them over (bytes, secs/nsecs) → scans, and back; the
node's parameters. No ROS needed: messages are plain namespaces with the same attributes."""

from __future__ import annotations

import struct
from pathlib import Path
from types import SimpleNamespace as Msg
from typing import Any

import numpy as np
import pytest

from reflectfilter.config import Config
from reflectfilter.errors import ConfigError
from reflectfilter.io.bag import guess_source
from reflectfilter.io.ros import cloud_arrays
from reflectfilter.labels import ObjectType
from reflectfilter.node.convert import (
    DELETEALL,
    LINE_STRIP,
    TRIANGLE_LIST,
    cloud_scan,
    dual_scan,
    labelled_cloud,
    marker_specs,
    msg_type_name,
    stamp_ns,
    topic_summaries,
    valid_cloud,
)
from reflectfilter.node.params import node_options
from reflectfilter.prefilter.objects import DetectedObject
from reflectfilter.profiles import apply_profile
from reflectfilter.scan import ScanTuple
from reflectfilter.spatial.geometry import Plane, Rectangle


def field(name: str, offset: int, datatype: int) -> Msg:
    return Msg(name=name, offset=offset, datatype=datatype, count=1)


def rospy_cloud(points: list[tuple[float, float, float, float, int]], height: int, pad: int) -> Msg:
    """A rospy-like PointCloud2 (data as bytes) of x y z intensity float32 and ``return``
    uint8, 20 bytes a point, each row padded by ``pad`` bytes."""
    width = len(points) // height
    rows = []
    for r in range(height):
        row = b"".join(
            struct.pack("<4fB3x", x, y, z, i, e)
            for x, y, z, i, e in points[r * width : (r + 1) * width]
        )
        rows.append(row + b"\xee" * pad)
    fields = [field("x", 0, 7), field("y", 4, 7), field("z", 8, 7), field("intensity", 12, 7)]
    fields.append(field("return", 16, 2))
    return Msg(
        header=Msg(seq=3, stamp=Msg(secs=12, nsecs=345), frame_id="hesai"),
        height=height,
        width=width,
        fields=fields,
        is_bigendian=False,
        point_step=20,
        row_step=20 * width + pad,
        data=b"".join(rows),
    )


def test_rospy_cloud_with_padded_rows_decodes_to_the_points() -> None:
    pts = [
        (1.0, 2.0, 3.0, 10.0, 1),
        (4.0, 5.0, 6.0, 20.0, 2),
        (7.0, 8.0, 9.0, 30.0, 1),
        (0.5, 0.25, 0.125, 40.0, 2),
    ]
    msg = rospy_cloud(pts, height=2, pad=8)
    scan, layout = cloud_scan(msg)
    assert layout == (2, 2)
    assert scan.xyz.tolist() == [list(p[:3]) for p in pts]
    assert scan.intensity.tolist() == [10.0, 20.0, 30.0, 40.0]
    assert scan.echo.tolist() == [1, 2, 1, 2]
    assert scan.aliases == {"echo": "return"}  # written back under the driver's name
    assert stamp_ns(msg.header) == 12 * 10**9 + 345


def test_stamps_of_both_ros_generations() -> None:
    assert stamp_ns(Msg(stamp=Msg(secs=1, nsecs=2))) == 1_000_000_002
    assert stamp_ns(Msg(stamp=Msg(sec=3, nanosec=4))) == 3_000_000_004


def test_two_organised_returns_make_one_scan_of_paired_pulses() -> None:
    first = rospy_cloud([(1, 0, 0, 5, 1), (0, 1, 0, 5, 1), (0, 0, 1, 5, 1)], 1, 0)
    second = rospy_cloud([(2, 0, 0, 1, 1), (0, 2, 0, 1, 1), (0, 0, 2, 1, 1)], 1, 0)
    scan = dual_scan(first, second)
    assert scan.echo.tolist() == [1, 1, 1, 2, 2, 2]
    assert scan.beam is not None and scan.beam.tolist() == [0, 1, 2, 0, 1, 2]
    assert scan.xyz[3].tolist() == [2.0, 0.0, 0.0]


def _labelled() -> ScanTuple:
    xyz = np.arange(12, dtype=np.float64).reshape(4, 3)
    fields = {
        "label": np.array([0, 3, 4, 5], np.uint8),
        "rx": np.array([0, -1, 6, 9], np.float32),
        "ry": np.array([1, -2, 7, 10], np.float32),
        "rz": np.array([2, -3, 8, 11], np.float32),
    }
    return ScanTuple(xyz, np.ones(4, np.float32), np.ones(4, np.uint8), np.arange(4), fields)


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


def test_labelled_cloud_carries_labels_and_corrected_positions_in_layout() -> None:
    parts = labelled_cloud(_labelled(), (2, 2))
    assert (parts.height, parts.width) == (2, 2)
    cols = _arrays(parts)
    assert cols["label"].tolist() == [0, 3, 4, 5]
    assert cols["rx"].tolist() == [0, -1, 6, 9] and cols["rz"].tolist() == [2, -3, 8, 11]
    assert cols["x"].tolist() == [0, 3, 6, 9]


def test_valid_cloud_keeps_valid_and_behind_glass_without_label_fields() -> None:
    cols = _arrays(valid_cloud(_labelled()))
    assert cols["x"].tolist() == [0.0, 6.0]  # labels 0 (valid) and 4 (behind glass)
    assert "label" not in cols and "rx" not in cols


def test_markers_delete_then_outline_and_fill_each_object() -> None:
    # A 1 x 2 m pane in the plane y = 0: its corners by hand.
    plane = Plane(np.array([0.0, -1.0, 0.0]), 0.0)
    rect = Rectangle(plane, np.array([0.5, 0.0, 1.0]), np.eye(3)[[0, 2]], np.array([0.5, 1.0]))
    corners = [[0, 0, 0], [1, 0, 0], [1, 0, 2], [0, 0, 2]]
    none = np.zeros(0, np.intp)
    obj = DetectedObject(3, ObjectType.GLASS, rect, None, none, none)  # type: ignore[arg-type]
    specs = marker_specs([obj])
    assert [s.action for s in specs] == [DELETEALL, 0, 0]
    outline, fill = specs[1], specs[2]
    assert (outline.type, outline.id, fill.type, fill.id) == (LINE_STRIP, 6, TRIANGLE_LIST, 7)
    assert outline.points.tolist() == [*corners, corners[0]]  # closed
    assert fill.points.tolist() == [corners[i] for i in (0, 1, 2, 0, 2, 3)]
    assert fill.color[3] == pytest.approx(0.35 * outline.color[3])
    assert outline.text == "glass 1.00 x 2.00 m"


def test_live_topics_are_guessed_as_the_bag_reader_guesses() -> None:
    assert msg_type_name("sensor_msgs/PointCloud2") == "sensor_msgs/msg/PointCloud2"
    plain = Msg(
        fields=[Msg(name=n) for n in ("x", "y", "z", "ring")],
        height=64,
        width=600,
        header=Msg(frame_id="lidar"),
    )
    echo = Msg(
        fields=[Msg(name=n) for n in ("x", "y", "z", "echo")],
        height=1,
        width=9,
        header=Msg(frame_id="laser"),
    )
    graph = [
        ("/points", "sensor_msgs/PointCloud2"),
        ("/points2", "sensor_msgs/PointCloud2"),
        ("/rf/labelled", "sensor_msgs/PointCloud2"),
        ("/rosout", "rosgraph_msgs/Log"),
    ]
    samples = {"/points": plain, "/points2": plain, "/rf/labelled": echo}
    spec = guess_source(topic_summaries(graph, samples), prefix="/rf")
    assert (spec.kind, spec.topics) == ("dual", ("/points", "/points2"))  # ours ignored
    spec = guess_source(
        topic_summaries(
            [*graph, ("/echoes", "sensor_msgs/PointCloud2")], {**samples, "/echoes": echo}
        ),
        prefix="/rf",
    )
    assert (spec.kind, spec.topics) == ("cloud", ("/echoes",))
    lines = [("/scan", "sensor_msgs/MultiEchoLaserScan"), ("/tf", "tf2_msgs/TFMessage")]
    spec = guess_source(topic_summaries(lines, {}), prefix="/rf")
    assert (spec.kind, spec.mount, spec.mount_topics) == ("multiecho", "tf", ("/tf",))


# --- parameters ------------------------------------------------------------------------------


def test_parameters_override_the_file_which_overrides_the_profile(tmp_path: Path) -> None:
    f = tmp_path / "c.yaml"
    f.write_text("sensor:\n  max_echoes: 3\noutlier:\n  n_inlier: 9\n  radius: 0.2\n")
    opts = node_options(
        {
            "profile": "hesai-qt64",
            "config": str(f),
            "outlier": {"n_inlier": 4},
            "seed": 5,
            "topics": "/a, /b",
            "queue_size": 4,
        }
    )
    hesai = apply_profile(Config(), "hesai-qt64")
    cfg = opts.config
    assert cfg.sensor.intensity_max == hesai.sensor.intensity_max == 255.0  # profile
    assert cfg.sensor.max_echoes == 3 and cfg.outlier.radius == 0.2  # the file
    assert cfg.outlier.n_inlier == 4 and cfg.seed == 5  # the parameters
    assert opts.topics == ("/a", "/b") and opts.queue_size == 4


def test_no_parameters_give_the_defaults() -> None:
    opts = node_options({})
    assert opts.config == Config() and opts.queue_size == 1 and opts.topics == ()
    assert not opts.publish_thread and node_options({"publish_thread": True}).publish_thread


@pytest.mark.parametrize(
    ("params", "message"),
    [
        ({"outlier": {"radius": "far"}}, "ROS parameters: parameter 'outlier.radius': "),
        ({"outlier": {"nope": 1}}, "parameter 'outlier.nope': Extra inputs are not permitted"),
        ({"queue_sise": 3}, "unknown parameter '~queue_sise'"),
        ({"queue_size": 0}, "parameter '~queue_size': Input should be greater than or equal to 1"),
        ({"profile": "velodyne"}, "unknown sensor profile 'velodyne'"),
        ({"config": "/no/such.yaml"}, "/no/such.yaml: cannot read config"),
    ],
)
def test_bad_parameters_are_one_line_errors(params: dict[str, Any], message: str) -> None:
    with pytest.raises(ConfigError) as err:
        node_options(params)
    text = str(err.value)
    assert message in text and "\n" not in text


def test_a_bad_file_is_named(tmp_path: Path) -> None:
    f = tmp_path / "bad.yaml"
    f.write_text("outlier:\n  n_inlier: -3\n")
    with pytest.raises(ConfigError, match=f"{f}: parameter 'outlier.n_inlier'"):
        node_options({"config": str(f)})


# --- the command and the ROS package files, without ROS ---------------------------------------


def test_node_command_without_rospy_is_one_line_naming_the_packages() -> None:
    import subprocess
    import sys

    code = (
        "import sys; sys.path = [p for p in sys.path if 'dist-packages' not in p]; "
        "from reflectfilter.cli import main; sys.exit(main(['node']))"
    )
    run = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=False)
    assert run.returncode == 2
    lines = run.stderr.strip().splitlines()
    assert len(lines) == 1
    assert lines[0].startswith("reflectfilter: error: ROS 1 module 'rospy' is not importable")
    assert "apt-get install ros-core python3-rospy" in lines[0]


def test_package_path_holds_the_launch_file_and_its_executable(
    capsys: pytest.CaptureFixture[str],
) -> None:
    import os
    import xml.etree.ElementTree as ET

    from reflectfilter.cli import main

    assert main(["node", "--package-path"]) == 0
    root = Path(capsys.readouterr().out.strip())
    manifest = ET.parse(root / "package.xml").getroot()
    assert manifest.findtext("name") == "reflectfilter"
    launch = ET.parse(root / "launch" / "reflectfilter.launch").getroot()
    node = launch.find("node")
    assert node is not None and node.get("pkg") == "reflectfilter"
    script = root / "scripts" / str(node.get("type"))
    assert os.access(script, os.X_OK)
    # Every parameter the launch file sets is one the node knows.
    from reflectfilter.node.params import NODE_PARAMETERS

    assert {p.get("name") for p in node.findall("param")} <= set(NODE_PARAMETERS)
