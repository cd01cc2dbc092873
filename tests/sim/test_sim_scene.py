"""Scenes: built-ins and YAML descriptions with clear errors."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from reflectfilter.errors import SceneError
from reflectfilter.sim import Scene, builtin_scenes, load_scene


def test_builtin_scenes_load() -> None:
    assert builtin_scenes() == [
        "clutter",
        "corridor-glass-doors",  # for the trajectories of sim/trajectory.py
        "mirror-and-glass",
        "mirror-pass",
        "paper-glass",
        "paper-mirror",
    ]
    for name in builtin_scenes():
        scene = load_scene(name)
        assert scene.name == name
        assert np.allclose(np.linalg.norm(scene.normal, axis=1), 1.0)
    mirror = load_scene("paper-mirror").objects
    assert [(o.type, round(o.width, 3), round(o.height, 3)) for o in mirror] == [
        ("mirror", 0.4, 0.6)
    ]
    # It leans back on its wall: faces the room (-x) and a little up.
    n = mirror[0].plane[:3]
    assert n[0] < -0.99 and 0.05 < n[2] < 0.1
    assert np.degrees(np.arcsin(n[2])) == pytest.approx(5.0, abs=0.1)
    assert [o.type for o in load_scene("mirror-and-glass").objects] == ["mirror", "glass"]


def test_load_scene_from_file(tmp_path: Path) -> None:
    f = tmp_path / "room.yaml"
    f.write_text(
        "name: my-room\n"
        "sensor: {position: [1, 1, 1], yaw_deg: 90}\n"
        "materials: {w: {type: diffuse, reflectivity: 0.5}}\n"
        "objects:\n"
        "  - {type: room, min: [0, 0, 0], max: [3, 3, 2.5], material: w, omit: [ceiling]}\n"
        "  - type: rectangle\n"
        "    corners: [[1, 2.9, 0.5], [2, 2.9, 0.5], [2, 2.9, 1.5], [1, 2.9, 1.5]]\n"
        "    normal: [0, -1, 0]\n"
        "    material: {type: mirror, dust: 0.1}\n"
    )
    scene = load_scene(f)
    assert scene.n_primitives == 6
    assert scene.objects[0].plane[:3] == pytest.approx([0, -1, 0])  # the given normal's side
    assert scene.objects[0].width == pytest.approx(1.0)
    assert scene.sensor_pose.rotation_matrix()[:, 0] == pytest.approx([0, 1, 0], abs=1e-12)
    # Room faces look inwards: the floor's normal is +z.
    floor = scene.rect_names.index("room0.z_min")
    assert scene.normal[floor] == pytest.approx([0, 0, 1])
    assert load_scene(str(f)).n_primitives == 6


BAD = [
    ("objects: []\nname: x\n", "objects"),
    ("name: x\nobjects:\n  - {type: box, min: [0, 0, 0], material: m}\n", r"objects\[0\]\.max"),
    ("name: x\nobjects:\n  - {type: circle, material: m}\n", r"objects\[0\]\.type"),
    (
        "name: x\nobjects:\n  - {type: box, min: [0, 0, 0], max: [1, 1, 1], material: steel}\n",
        r"objects\[0\]\.material: unknown material 'steel'",
    ),
    (
        "name: x\nmaterials: {m: {type: diffuse, reflectivity: 2}}\n"
        "objects:\n  - {type: box, min: [0, 0, 0], max: [1, 1, 1], material: m}\n",
        r"materials\.m\.reflectivity",
    ),
    (
        "name: x\nmaterials: {m: {type: diffuse, reflectivity: 0.5}}\n"
        "objects:\n  - {type: box, min: [0, 0, 0], max: [1, -1, 1], material: m}\n",
        r"objects\[0\]\.max: must exceed",
    ),
    (
        "name: x\nmaterials: {m: {type: diffuse, reflectivity: 0.5}}\nobjects:\n"
        "  - {type: rectangle, material: m, corners: [[0,0,0],[1,0,0],[1,2,0],[0,1,0]]}\n",
        r"objects\[0\]\.corners: .*rectangle",
    ),
    (
        "name: x\nmaterials: {m: {type: diffuse, reflectivity: 0.5}}\nobjects:\n"
        "  - {type: rectangle, material: m, center: [0,0,0], size: [1, 1]}\n",
        r"objects\[0\]: .*missing normal",
    ),
    (
        "name: x\nmaterials: {m: {type: diffuse, reflectivity: 0.5}}\nobjects:\n"
        "  - {type: rectangle, material: m, center: [0,0,0], size: [1, 1], normal: [0,0,0]}\n",
        r"objects\[0\]\.normal: must be a non-zero vector",
    ),
    (
        "name: x\nmaterials: {m: {type: diffuse, reflectivity: 0.5}}\nobjects:\n"
        "  - {type: rectangle, material: m, center: [0,0], size: [1, 1], normal: [1,0,0]}\n",
        r"objects\[0\]\.center: too few values",
    ),
    ("name: x\nobjects: [{type: room\n", "not valid YAML"),
    ("- just\n- a list\n", "top level"),
    ("name: x\ncolour: red\nobjects: [{}]\n", "colour"),
]


@pytest.mark.parametrize(("text", "pattern"), BAD)
def test_scene_errors_name_file_and_key(tmp_path: Path, text: str, pattern: str) -> None:
    f = tmp_path / "bad.yaml"
    f.write_text(text)
    with pytest.raises(SceneError, match=pattern) as info:
        load_scene(f)
    assert str(f) in str(info.value)
    assert "\n" not in str(info.value)


def test_missing_file_and_unknown_name() -> None:
    with pytest.raises(SceneError, match="not found"):
        load_scene("/nonexistent/room.yaml")
    with pytest.raises(SceneError, match=r"unknown scene 'kitchen'.*paper-mirror"):
        load_scene("kitchen")


def test_from_dict_source_is_named() -> None:
    with pytest.raises(SceneError, match=r"scene <mine>: objects\[0\]"):
        Scene.from_dict({"name": "x", "objects": [3]}, "<mine>")
