"""The 3D view: the loaded view model against scans built by hand, the command's errors and
its stop, and the page itself in headless Chromium (software WebGL)."""

from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from numpy.typing import NDArray

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))  # benchmarks/ lives in the checkout: its headless page

from benchmarks.view import HeadlessPage, greys, reds, scene_part  # noqa: E402

from reflectfilter.cli import main  # noqa: E402
from reflectfilter.errors import ScanFormatError  # noqa: E402
from reflectfilter.io import write_scan  # noqa: E402
from reflectfilter.labels import Label  # noqa: E402
from reflectfilter.scan import Pose, ScanTuple  # noqa: E402
from reflectfilter.view.model import (  # noqa: E402
    MAX_DISPLAY_POINTS,
    cloud_view,
    label_colours,
    load_view,
)

# --- scans built by hand ---------------------------------------------------------------------

#: A mirror standing on the plane x = 3: 1 m wide (y -0.5..0.5), 1 m high (z 0..1).
MIRROR_CORNERS = [[3.0, -0.5, 0.0], [3.0, 0.5, 0.0], [3.0, 0.5, 1.0], [3.0, -0.5, 1.0]]


def _grid(a: NDArray[np.float64], b: NDArray[np.float64]) -> NDArray[np.float64]:
    u, v = np.meshgrid(a, b, indexing="ij")
    return np.stack([u.ravel(), v.ravel()], axis=1)


def mirror_scene() -> tuple[ScanTuple, dict[str, Any]]:
    """A labelled scan: a floor of valid points (z = -0.5), a square of phantoms on the plane
    x = 4 behind the mirror at x = 3 (their real place, reflected across it: x = 2), three
    filtered points; and its objects JSON."""
    floor2 = _grid(np.arange(0.0, 5.0, 0.05), np.arange(-3.0, 3.0, 0.05))
    floor = np.column_stack([floor2, np.full(len(floor2), -0.5)])
    ph2 = _grid(np.arange(-0.5, 0.5, 0.025), np.arange(0.0, 1.0, 0.025))
    phantoms = np.column_stack([np.full(len(ph2), 4.0), ph2])
    filtered = np.array([[0.01, 0.0, 0.0], [0.0, 0.02, 0.0], [0.0, 0.0, 0.03]])
    xyz = np.vstack([floor, phantoms, filtered])
    labels = np.concatenate(
        [
            np.full(len(floor), Label.VALID),
            np.full(len(phantoms), Label.MIRRORED),
            np.full(3, Label.FILTERED),
        ]
    ).astype(np.uint8)
    corrected = xyz.copy()
    corrected[labels == Label.MIRRORED, 0] = 2.0  # 2 * 3 - 4
    fields = {"label": labels} | {k: corrected[:, i] for i, k in enumerate(("rx", "ry", "rz"))}
    scan = ScanTuple.from_arrays(xyz, fields=fields, viewpoint=Pose(np.array([0.0, 0.0, 0.2])))
    checks = {
        "mean_intensity_factor": {"value": 0.2, "vote": "mirror"},
        "transformation": {
            "rotation_deg": [1.0, 0.0, 0.0],
            "translation_m": [0.0, 0.0, 0.1],
            "vote": "mirror",
        },
        "intensity_variation": {"value": 0.3, "vote": "mirror"},
    }
    obj = {
        "id": 0,
        "type": "mirror",
        "corners": MIRROR_CORNERS,
        "width": 1.0,
        "height": 1.0,
        "plane": [1.0, 0.0, 0.0, -3.0],
        "n_surface": 0,
        "n_behind": len(phantoms),
        "checks": checks,
    }
    return scan, {"objects": [obj], "timing_ms": {}, "config": {}}


def _write(folder: Path, name: str, scan: ScanTuple, doc: dict[str, Any] | None) -> Path:
    path = folder / f"{name}.pcd"
    write_scan(path, scan)
    if doc is not None:
        (folder / f"{name}.json").write_text(json.dumps(doc), encoding="utf-8")
    return path


# --- the view model --------------------------------------------------------------------------


def test_known_scan_counts_colours_objects(tmp_path: Path) -> None:
    scan, doc = mirror_scene()
    model = load_view([_write(tmp_path, "m", scan, doc)])
    (cloud,) = model.clouds
    assert cloud.counts[Label.VALID] == 100 * 120
    assert cloud.counts[Label.MIRRORED] == 40 * 40
    assert cloud.counts[Label.FILTERED] == 3
    assert cloud.counts[Label.GLASS_SURFACE] == 0
    assert cloud.n_total == cloud.n_shown == 100 * 120 + 1600 + 3 and not cloud.decimated
    assert np.all(cloud.points[Label.MIRRORED][:, 0] == 4.0)
    assert np.all(cloud.corrected[Label.MIRRORED][:, 0] == 2.0)  # reflected across x = 3
    np.testing.assert_array_equal(cloud.corrected[Label.VALID], cloud.points[Label.VALID])
    assert np.all(cloud.points[Label.VALID][:, 2] == -0.5)
    assert cloud.pose is not None and cloud.pose.translation.tolist() == [0.0, 0.0, 0.2]
    # The label pictures' colours: mirrored #d62728, valid #b0b0b0.
    assert label_colours()[Label.MIRRORED] == (0xD6, 0x27, 0x28)
    assert label_colours()[Label.VALID] == (0xB0, 0xB0, 0xB0)
    assert len(set(label_colours().values())) == len(Label)
    (obj,) = cloud.objects
    assert obj.type == "mirror" and obj.caption() == "0: mirror 1.00 x 1.00 m"
    assert obj.checks["intensity variation"] == ("30 %", "mirror")
    assert obj.checks["ICP"] == ("(1.0, 0.0, 0.0°; 0.00, 0.00, 0.10 m)", "mirror")


def test_camera_looks_at_the_objects_centre() -> None:
    """Two rectangles: the target is the mean of their eight corners, worked out by hand."""
    from reflectfilter.view.model import ViewModel, ViewObject

    a = ViewObject(0, "mirror", np.array(MIRROR_CORNERS), 1.0, 1.0)
    b_corners = np.array([[0.0, 2.0, 0.0], [1.0, 2.0, 0.0], [1.0, 2.0, 2.0], [0.0, 2.0, 2.0]])
    b = ViewObject(1, "glass", b_corners, 1.0, 2.0)
    xyz = np.array([[10.0, 10.0, 10.0], [-10.0, -10.0, -10.0]])
    cloud = cloud_view("c", xyz, np.zeros(2, np.uint8), None, Pose(), [a, b])
    model = ViewModel("t", [cloud])
    # x: (4 * 3 + 2 * 0 + 2 * 1) / 8; y: (0 + 4 * 2) / 8; z: (2 * 1 + 2 * 2) / 8
    np.testing.assert_allclose(model.camera_target(), [14 / 8, 1.0, 6 / 8])
    # Without objects: the centre of the cloud's box.
    empty = ViewModel("t", [cloud_view("c", xyz + 1.0, np.zeros(2, np.uint8), None, Pose(), [])])
    np.testing.assert_allclose(empty.camera_target(), [1.0, 1.0, 1.0])


def test_decimation_above_a_million_points() -> None:
    n = 1_200_000
    xyz = np.zeros((n, 3))
    xyz[:, 0] = np.arange(n)  # each point's x is its index
    labels = (np.arange(n) % 2).astype(np.uint8)  # valid and mirror_surface, alternating
    cloud = cloud_view("big", xyz, labels, None, Pose(), [])
    assert cloud.n_shown == MAX_DISPLAY_POINTS <= 1_000_000 and cloud.decimated
    assert cloud.counts[Label.VALID] == cloud.counts[Label.MIRROR_SURFACE] == n // 2  # all points
    shown = np.concatenate([cloud.points[Label.VALID], cloud.points[Label.MIRROR_SURFACE]])
    idx = shown[:, 0].astype(np.int64)
    assert len(np.unique(idx)) == MAX_DISPLAY_POINTS  # no point twice
    assert np.all(idx[: len(cloud.points[Label.VALID])] % 2 == 0)  # labels follow their points
    again = cloud_view("big", xyz, labels, None, Pose(), [])
    np.testing.assert_array_equal(again.points[Label.VALID], cloud.points[Label.VALID])
    # Spread over the whole scan, not its first million.
    assert idx.max() > 1_150_000
    small = cloud_view("small", xyz[:1000], labels[:1000], None, Pose(), [])
    assert not small.decimated and small.n_shown == 1000


def test_the_page_says_it_is_decimated() -> None:
    pytest.importorskip("viser")
    from reflectfilter.view.model import ViewModel
    from reflectfilter.view.server import Viewer

    n = MAX_DISPLAY_POINTS + 5
    cloud = cloud_view("big", np.zeros((n, 3)), np.zeros(n, np.uint8), None, Pose(), [])
    viewer = Viewer(ViewModel("big", [cloud]), port=0)
    try:
        assert "decimated for display" in viewer.status.content
        assert f"{MAX_DISPLAY_POINTS:,} of {n:,}" in viewer.status.content
        assert "valid: 1,000,005" in viewer.legend.content
    finally:
        viewer.close()


def test_objects_json_beside_or_given(tmp_path: Path) -> None:
    scan, doc = mirror_scene()
    # A folder run of `filter` names it <stem>.objects.json.
    path = tmp_path / "a.pcd"
    write_scan(path, scan)
    (tmp_path / "a.objects.json").write_text(json.dumps(doc), encoding="utf-8")
    assert len(load_view([path]).clouds[0].objects) == 1
    # None beside it: drawn without rectangles, and the page says so.
    lone = tmp_path / "lone"
    lone.mkdir()
    model = load_view([_write(lone, "b", scan, None)])
    assert not model.clouds[0].objects and "no objects JSON" in model.notes[0]
    # Given explicitly.
    elsewhere = tmp_path / "x.json"
    elsewhere.write_text(json.dumps(doc), encoding="utf-8")
    assert len(load_view([lone / "b.pcd"], objects=elsewhere).clouds[0].objects) == 1
    # Broken ones name their file.
    elsewhere.write_text("{", encoding="utf-8")
    with pytest.raises(ScanFormatError, match=r"x\.json: not JSON"):
        load_view([lone / "b.pcd"], objects=elsewhere)
    elsewhere.write_text(json.dumps({"objects": [{"id": 0, "corners": [[0, 0]]}]}))
    with pytest.raises(ScanFormatError, match=r"x\.json: not an objects JSON"):
        load_view([lone / "b.pcd"], objects=elsewhere)


def test_bad_label_values_name_the_file(tmp_path: Path) -> None:
    scan, _ = mirror_scene()
    fields = dict(scan.fields)
    fields["label"] = np.full(len(scan), 9, np.uint8)
    bad = ScanTuple.from_arrays(scan.xyz, fields=fields)
    with pytest.raises(ScanFormatError, match=r"bad\.pcd: field 'label' holds 9"):
        load_view([_write(tmp_path, "bad", bad, None)])


def test_raw_scan_is_filtered_first(tmp_path: Path) -> None:
    """A scan without labels goes through the pre-filter: the points too close to the sensor
    (inside the default box filter of ±0.1 m) come out filtered."""
    wall2 = _grid(np.arange(-1.0, 1.0, 0.02), np.arange(0.0, 1.0, 0.02))
    wall = np.column_stack([np.full(len(wall2), 2.0), wall2])
    near = np.array([[0.05, 0.0, 0.0], [0.0, 0.05, 0.0]])
    raw = ScanTuple.from_arrays(np.vstack([wall, near]), intensity=np.full(len(wall) + 2, 3000))
    path = tmp_path / "raw.pcd"
    write_scan(path, raw)
    model = load_view([path])
    (cloud,) = model.clouds
    assert cloud.n_total == len(wall) + 2 and "filtered now" in model.notes[0]
    assert cloud.counts[Label.FILTERED] >= 2
    assert {tuple(p) for p in cloud.points[Label.FILTERED].astype(float).round(6).tolist()} >= {
        (0.05, 0.0, 0.0),
        (0.0, 0.05, 0.0),
    }


def _rotation_z(deg: float) -> NDArray[np.float64]:
    c, s = np.cos(np.radians(deg)), np.sin(np.radians(deg))
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def test_postfilter_folder(tmp_path: Path) -> None:
    """Two re-labelled scans and the fused map: one cloud each. Scan b was written in its own
    frame (a pose file gave its pose: turned 90° about z and moved by (1, 2, 0)); its points
    are shown in the map's frame, found from the map's copy of them."""
    scan, doc = mirror_scene()
    out = tmp_path / "out"
    out.mkdir()
    write_scan(out / "a.pcd", scan)
    rot, shift = _rotation_z(90.0), np.array([1.0, 2.0, 0.0])
    own = (scan.xyz - shift) @ rot  # b in its own frame: map = own @ rot.T + shift
    fields_b = dict(scan.fields)
    cor_b = (np.column_stack([scan.fields[k] for k in ("rx", "ry", "rz")]) - shift) @ rot
    fields_b |= {k: cor_b[:, i] for i, k in enumerate(("rx", "ry", "rz"))}
    write_scan(out / "b.pcd", ScanTuple.from_arrays(own, fields=fields_b))
    labels = scan.fields["label"]
    kept = labels != Label.FILTERED  # the map holds valid and (restored) mirrored points
    map_xyz = np.vstack([scan.xyz[kept], scan.xyz[kept]])
    map_fields = {
        "label": np.concatenate([labels[kept], labels[kept]]),
        "scan": np.repeat(np.array([0, 1], np.uint32), int(kept.sum())),
    }
    write_scan(out / "map.pcd", ScanTuple.from_arrays(map_xyz, fields=map_fields))
    (out / "objects.json").write_text(json.dumps(doc | {"scans": ["a", "b"]}), encoding="utf-8")
    model = load_view([out])
    assert [c.name for c in model.clouds] == ["a.pcd", "b.pcd", "map.pcd"]
    a, b, fused = model.clouds
    np.testing.assert_allclose(b.points[Label.VALID], a.points[Label.VALID], atol=1e-4)
    np.testing.assert_allclose(b.corrected[Label.MIRRORED][:, 0], 2.0, atol=1e-4)
    assert b.pose is not None
    np.testing.assert_allclose(b.pose.translation, shift, atol=1e-4)
    assert fused.pose is None and fused.counts[Label.VALID] == 2 * 100 * 120
    assert all(len(c.objects) == 1 for c in model.clouds)
    (out / "b.pcd").unlink()
    with pytest.raises(ScanFormatError, match=r"b\.pcd: scan named in .*objects\.json"):
        load_view([out])


def test_slider_over_a_sequence(tmp_path: Path) -> None:
    """Two scan files: a slider picks the one on the page, with its counts and objects."""
    pytest.importorskip("viser")
    from reflectfilter.view.server import Viewer

    scan, doc = mirror_scene()
    first = _write(tmp_path, "a", scan, doc)
    keep = np.asarray(scan.fields["label"]) == Label.VALID
    valid_only = ScanTuple.from_arrays(
        scan.xyz[keep], fields={k: np.asarray(v)[keep] for k, v in scan.fields.items()}
    )
    second = _write(tmp_path, "b", valid_only, {"objects": [], "timing_ms": {}, "config": {}})
    viewer = Viewer(load_view([first, second]), port=0)
    try:
        assert viewer.slider is not None and viewer.slider.max == 1
        assert set(viewer.clouds) == {Label.VALID, Label.MIRRORED, Label.FILTERED}
        assert "mirrored: 1,600" in viewer.legend.content
        viewer.slider.value = 1
        assert viewer.index == 1 and set(viewer.clouds) == {Label.VALID}
        assert "mirrored: 0" in viewer.legend.content
        assert viewer.objects_text.content == "no objects"
    finally:
        viewer.close()


def test_panel_shows_the_picked_objects_type_size_and_votes(tmp_path: Path) -> None:
    """The objects menu lists every object; picking one (as a click on its face does) shows
    its type, size and each check's value and vote as the objects JSON gives them."""
    pytest.importorskip("viser")
    from reflectfilter.view.server import Viewer

    scan, doc = mirror_scene()
    doc["objects"].append(
        {
            "id": 7,
            "type": "glass",
            "corners": [[3.0, 1.0, 0.0], [3.0, 3.5, 0.0], [3.0, 3.5, 2.0], [3.0, 1.0, 2.0]],
            "width": 2.5,
            "height": 2.0,
            "checks": {
                "mean_intensity_factor": {"value": 0.0123, "vote": "glass"},
                "transformation": {
                    "rotation_deg": [2.0, None, 0.25],  # not finite: written as null
                    "translation_m": [0.5, 0.0, -0.125],
                    "fitness": 0.4567,
                    "vote": "abstain",
                },
                "intensity_variation": {"value": None, "vote": "glass"},
            },
        }
    )
    viewer = Viewer(load_view([_write(tmp_path, "m", scan, doc)]), port=0)
    try:
        assert viewer.object_menu.options == ("0: mirror 1.00 x 1.00 m", "7: glass 2.50 x 2.00 m")
        assert viewer.objects_text.content.startswith("**0: mirror 1.00 x 1.00 m**")
        viewer.pick(7)
        text = viewer.objects_text.content
        assert viewer.object_menu.value == "7: glass 2.50 x 2.00 m"
        assert text.startswith("**7: glass 2.50 x 2.00 m**")
        assert "- mean intensity factor: 0.0123 → glass" in text
        assert "- ICP: (2.0, -, 0.2°; 0.50, 0.00, -0.12 m), fitness 0.46 → abstain" in text
        assert "- intensity variation: - → glass" in text
        assert "30 %" not in text  # not the mirror's
        assert viewer.faces[7].opacity > viewer.faces[0].opacity
        viewer.pick(99)  # no such object: nothing changes
        assert viewer.object_menu.value == "7: glass 2.50 x 2.00 m"
    finally:
        viewer.close()


# --- the command -----------------------------------------------------------------------------


def _one_error_line(capsys: pytest.CaptureFixture[str]) -> str:
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1, err
    assert err[0].startswith("reflectfilter: error: ")
    return err[0]


def test_cli_bad_input(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    pytest.importorskip("viser")
    missing = tmp_path / "nope.pcd"
    assert main(["view", str(missing)]) == 2
    assert "nope.pcd" in _one_error_line(capsys)
    broken = tmp_path / "broken.pcd"
    broken.write_text("not a pcd\n")
    assert main(["view", str(broken)]) == 2
    assert "broken.pcd" in _one_error_line(capsys)


def test_cli_missing_viser(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setitem(sys.modules, "viser", None)  # import viser now raises ImportError
    scan, doc = mirror_scene()
    assert main(["view", str(_write(tmp_path, "m", scan, doc))]) == 2
    assert "pip install 'reflectfilter[view]'" in _one_error_line(capsys)


def _start_view(args: list[str]) -> tuple[subprocess.Popen[str], str]:
    """``reflectfilter view ARGS`` in a process; its address once it prints it."""
    proc = subprocess.Popen(
        [sys.executable, "-m", "reflectfilter.cli", "view", *args],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    assert proc.stdout is not None
    line = proc.stdout.readline()
    if not line:
        proc.kill()
        raise AssertionError(f"view printed no address; stderr: {proc.communicate()[1]}")
    assert line.startswith("reflectfilter view: http://localhost:"), line
    return proc, line.split()[2]


def test_cli_serves_until_ctrl_c(tmp_path: Path) -> None:
    pytest.importorskip("viser")
    scan, doc = mirror_scene()
    proc, url = _start_view([str(_write(tmp_path, "m", scan, doc)), "--port", "0"])
    try:
        import urllib.request

        with urllib.request.urlopen(url, timeout=30) as page:  # the page is served
            assert b"<html" in page.read().lower()
    finally:
        proc.send_signal(signal.SIGINT)
        out, err = proc.communicate(timeout=30)
    assert proc.returncode == 130
    assert err.strip().splitlines() == ["reflectfilter: aborted"]
    assert out == ""
    # Ctrl-C the moment the address is out: the same one line and exit code.
    proc, _ = _start_view([str(tmp_path / "m.pcd"), "--port", "0"])
    proc.send_signal(signal.SIGINT)
    out, err = proc.communicate(timeout=30)
    assert proc.returncode == 130 and err.strip().splitlines() == ["reflectfilter: aborted"]


# --- in the browser --------------------------------------------------------------------------


def _chromium() -> str:
    found = shutil.which("chromium") or shutil.which("chromium-browser")
    if found is None:
        if os.environ.get("CI") == "true":
            pytest.fail("CI=true but there is no chromium (.ci/run installs it)")
        pytest.skip("no chromium on this machine (apt-get install chromium) for the browser test")
    return found


def _greys(img: NDArray[np.uint8]) -> int:
    return greys(img)


def _reds(img: NDArray[np.uint8]) -> int:
    return reds(img)


def _scene_pixels(img: NDArray[np.uint8]) -> NDArray[np.bool_]:
    return np.any(scene_part(img) < 240, axis=2)


def test_page_in_headless_chromium(tmp_path: Path) -> None:
    browser = _chromium()
    pytest.importorskip("viser")
    from PIL import Image

    from reflectfilter.view.server import Viewer

    scan, doc = mirror_scene()
    viewer = Viewer(load_view([_write(tmp_path, "m", scan, doc)]), port=0)
    page = HeadlessPage(browser, tmp_path / "profile")
    try:
        page.call("Page.navigate", url=f"http://127.0.0.1:{viewer.server.get_port()}/")
        first, _ = page.wait_for(lambda im: _greys(im) > 5000 and _reds(im) > 1000)
        Image.fromarray(first).save(tmp_path / "all.png")  # to look at when it fails
        assert _scene_pixels(first).sum() > 0.02 * first.shape[0] * first.shape[1], "blank"
        n_grey, n_red = _greys(first), _reds(first)
        assert n_grey > 5000 and n_red > 1000, (n_grey, n_red)

        viewer.label_boxes[Label.VALID].value = False  # as a click on the checkbox does
        second, _ = page.wait_for(lambda im: _greys(im) < 0.1 * n_grey, timeout=30)
        Image.fromarray(second).save(tmp_path / "no-valid.png")
        assert _greys(second) < 0.1 * n_grey, (_greys(second), n_grey)
        assert _reds(second) > 0.5 * n_red

        # The phantoms to their real place: one metre nearer the camera, so they look larger.
        viewer.phantoms.value = True
        third, _ = page.wait_for(lambda im: _reds(im) > 1.2 * _reds(second), timeout=30)
        Image.fromarray(third).save(tmp_path / "moved.png")
        assert _reds(third) > 1.2 * _reds(second), (_reds(third), _reds(second))
    finally:
        page.close()
        viewer.close()


def _on_screen(
    camera: Any, point: NDArray[np.float64], rect: dict[str, float]
) -> tuple[float, float]:
    """Where ``point`` appears on the page (CSS pixels) to a pinhole camera at the client's
    position looking at its look-at point, its vertical field of view and the canvas's aspect:
    worked out here, not asked of the page."""
    eye = np.asarray(camera.position, dtype=np.float64)
    forward = np.asarray(camera.look_at, dtype=np.float64) - eye
    forward /= np.linalg.norm(forward)
    right = np.cross(forward, np.asarray(camera.up_direction, dtype=np.float64))
    right /= np.linalg.norm(right)
    up = np.cross(right, forward)
    d = point - eye
    depth = float(d @ forward)
    half_h = np.tan(float(camera.fov) / 2.0) * depth
    half_w = half_h * rect["width"] / rect["height"]
    x = rect["left"] + (1.0 + float(d @ right) / half_w) / 2.0 * rect["width"]
    y = rect["top"] + (1.0 - float(d @ up) / half_h) / 2.0 * rect["height"]
    return x, y


def test_click_on_a_rectangle_shows_its_type_size_and_votes(tmp_path: Path) -> None:
    """Two objects side by side: the mirror is picked at first; a mouse click on the pane's
    rectangle, where the camera shows it, picks the pane, and the panel on the page reads
    its type, size and the checks' values and votes of the objects JSON."""
    browser = _chromium()
    pytest.importorskip("viser")
    from reflectfilter.view.server import Viewer

    scan, doc = mirror_scene()
    pane = [[3.0, 1.0, 0.0], [3.0, 2.0, 0.0], [3.0, 2.0, 1.0], [3.0, 1.0, 1.0]]
    glass = {
        "id": 1,
        "type": "glass",
        "corners": pane,
        "width": 1.0,
        "height": 1.0,
        "checks": {
            "mean_intensity_factor": {"value": 0.9, "vote": "glass"},
            "intensity_variation": {"value": 0.05, "vote": "glass"},
        },
    }
    doc["objects"].append(glass)
    viewer = Viewer(load_view([_write(tmp_path, "m", scan, doc)]), port=0)
    page = HeadlessPage(browser, tmp_path / "profile")
    try:
        assert viewer.object_menu.value == "0: mirror 1.00 x 1.00 m"
        assert "intensity variation: 30 % → mirror" in viewer.objects_text.content
        page.call("Page.navigate", url=f"http://127.0.0.1:{viewer.server.get_port()}/")
        page.wait_for(lambda im: _greys(im) > 5000)  # the scene is up
        (client,) = viewer.server.get_clients().values()
        target = viewer.model.camera_target(0)
        deadline = time.monotonic() + 60
        while not np.allclose(client.camera.look_at, target, atol=1e-3):  # the page's report
            assert time.monotonic() < deadline, (client.camera.look_at, target)
            time.sleep(0.2)
        got = page.call(
            "Runtime.evaluate",
            expression="JSON.stringify(document.querySelector('canvas').getBoundingClientRect())",
            returnByValue=True,
        )
        rect = json.loads(got["result"]["value"])
        x, y = _on_screen(client.camera, np.array([3.0, 1.5, 0.5]), rect)
        assert rect["left"] < x < rect["left"] + rect["width"] - 360, (x, rect)  # not the panel
        deadline = time.monotonic() + 60
        while viewer.object_menu.value.startswith("0:") and time.monotonic() < deadline:
            page.click(x, y)
            time.sleep(1.0)
        camera = (client.camera.position, client.camera.look_at, client.camera.fov)
        assert viewer.object_menu.value == "1: glass 1.00 x 1.00 m", (x, y, rect, camera)
        for text in ("mean intensity factor: 0.9 → glass", "intensity variation: 5 % → glass"):
            assert text in viewer.objects_text.content

        def panel() -> str:
            got = page.call(
                "Runtime.evaluate", expression="document.body.innerText", returnByValue=True
            )
            return str(got["result"]["value"])

        while "0.9 → glass" not in panel() and time.monotonic() < deadline:
            time.sleep(0.3)
        text = panel()
        assert "1: glass 1.00 x 1.00 m" in text and "intensity variation: 5 % → glass" in text
        assert viewer.faces[1].opacity > viewer.faces[0].opacity  # the picked face stronger
    finally:
        page.close()
        viewer.close()
