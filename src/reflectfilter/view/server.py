"""The browser page of a :class:`~reflectfilter.view.model.ViewModel`, served by viser.

One point-cloud node per label, so that switching a label off is a visibility flag and not
a new upload; the phantoms' node swaps between where they were measured and ``rx ry rz``.
Each object is its outline, a caption (type and size) and a faint face that can be clicked:
a click picks the object in the panel, which shows its type, size and the checks' values and
votes (viser outlines a clickable node under the pointer). The handles are attributes of
:class:`Viewer`, so that a program (or a test) drives the page as a user would.

The page sets no environment map: viser keeps its canvas faded out until one is loaded and
decoded, a second or more in software WebGL, and flat-shaded points need no lighting.
"""

from __future__ import annotations

import contextlib
import io
from collections.abc import Callable
from typing import TYPE_CHECKING, Any

import numpy as np

from reflectfilter.errors import MissingExtraError
from reflectfilter.labels import Label
from reflectfilter.view.model import ViewModel, label_colours

if TYPE_CHECKING:
    import viser

#: Point size in metres: dense enough to read a wall at 10 m, fine enough for a 30 cm mirror.
POINT_SIZE = 0.025
#: Outline colour per object type (that of its surface label).
_TYPE_LABEL = {"mirror": Label.MIRROR_SURFACE, "glass": Label.GLASS_SURFACE}
#: Opacity of an object's clickable face: faint, and stronger once picked.
FACE_OPACITY, PICKED_OPACITY = 0.12, 0.4
#: The object menu's entry when the cloud has none.
NO_OBJECTS = "no objects"


def require_viser() -> Any:
    try:
        import viser
    except ImportError:
        raise MissingExtraError("viser", "view") from None
    return viser


class Viewer:
    """A running page: the viser server and the handles of its controls."""

    def __init__(self, model: ViewModel, host: str = "127.0.0.1", port: int = 8080) -> None:
        vs = require_viser()
        self.model = model
        self.colours = label_colours()
        with contextlib.redirect_stdout(io.StringIO()):  # viser's banner: the command prints one
            self.server: viser.ViserServer = vs.ViserServer(host=host, port=port, verbose=False)
        self.server.scene.set_up_direction("+z")
        self.server.scene.configure_environment_map(None)
        self.index = 0
        self.moved = False  # the phantoms at rx ry rz
        # The camera, then the scene, then the panel: the page draws what comes first first,
        # so the cloud is on screen before the panel is built.
        self.server.initial_camera.up = (0.0, 0.0, 1.0)
        self.server.initial_camera.position = tuple(model.camera_position(0))
        self.server.initial_camera.look_at = tuple(model.camera_target(0))
        self.clouds: dict[Label, viser.PointCloudHandle] = {}
        self.faces: dict[int, viser.MeshHandle] = {}
        self.label_boxes: dict[Label, viser.GuiCheckboxHandle] = {}
        self._scene()
        gui = self.server.gui
        gui.add_markdown(f"**{model.title}**")
        self.status = gui.add_markdown("")
        self.slider: viser.GuiSliderHandle[int] | None = None
        if len(model.clouds) > 1:
            last = len(model.clouds) - 1
            self.slider = gui.add_slider("scan", 0, last, 1, 0)
            self.slider.on_update(lambda _: self.show(self._slider_value()))
        self.phantoms = gui.add_checkbox(
            "phantoms at rx ry rz",
            False,
            hint="Move the mirrored points to where the real surface is",
        )
        self.phantoms.on_update(lambda _: self._place_phantoms())
        with gui.add_folder("Labels"):
            self.legend = gui.add_html("")
            for lab in Label:
                box = gui.add_checkbox(lab.name.lower(), True)
                box.on_update(lambda _, lab=lab: self._set_visible(lab))
                self.label_boxes[lab] = box
        with gui.add_folder("Objects"):
            self.object_menu = gui.add_dropdown(
                "object", [NO_OBJECTS], hint="Or click a rectangle in the view"
            )
            self.object_menu.on_update(lambda _: self._show_object())
            self.objects_text = gui.add_markdown("")
        self._texts()

    @property
    def url(self) -> str:
        host = self.server.get_host()
        shown = "localhost" if host in ("0.0.0.0", "127.0.0.1", "::") else host
        return f"http://{shown}:{self.server.get_port()}"

    def _slider_value(self) -> int:
        assert self.slider is not None
        return int(self.slider.value)

    def show(self, index: int) -> None:
        """Put cloud ``index`` of the model on the page, with its objects and sensor pose."""
        self.index = index
        self._scene()
        self._texts()

    def _shown(self, lab: Label) -> bool:
        box = self.label_boxes.get(lab)
        return True if box is None else bool(box.value)

    def _scene(self) -> None:
        """The nodes of the current cloud: its points, objects and sensor pose."""
        cloud = self.model.clouds[self.index]
        scene = self.server.scene
        scene.reset()  # the previous cloud's nodes
        self.clouds, self.faces = {}, {}
        for lab in Label:
            pts = cloud.points[lab]
            if not len(pts):
                continue
            self.clouds[lab] = scene.add_point_cloud(
                f"/cloud/{lab.name.lower()}",
                self._positions(lab),
                self.colours[lab],
                point_size=POINT_SIZE,
                precision="float32",
                point_shading="flat",  # the legend's colours, unshaded
                visible=self._shown(lab),
            )
        for obj in cloud.objects:
            c = obj.corners
            segments = np.stack([c, np.roll(c, -1, axis=0)], axis=1)  # (4, 2, 3) edges
            colour = self.colours[_TYPE_LABEL.get(obj.type, Label.UNRESOLVED)]
            scene.add_line_segments(f"/objects/{obj.id}/outline", segments, colour, thickness=0.02)
            top = obj.centre.copy()
            top[2] = c[:, 2].max() + 0.05  # above the rectangle, clear of its points
            scene.add_label(f"/objects/{obj.id}/caption", obj.caption(), position=tuple(top))
            face = scene.add_mesh_simple(
                f"/objects/{obj.id}/face",
                c.astype(np.float32),
                np.array([[0, 1, 2], [0, 2, 3]], dtype=np.uint32),
                color=colour,
                opacity=FACE_OPACITY,
                side="double",
                cast_shadow=False,
                receive_shadow=False,
            )
            face.on_click(self._picker(obj.id))
            self.faces[obj.id] = face
        if cloud.pose is not None:
            scene.add_frame(
                "/sensor",
                axes_length=0.3,
                axes_radius=0.015,
                wxyz=tuple(cloud.pose.rotation),
                position=tuple(cloud.pose.translation),
            )
            scene.add_label("/sensor/caption", "sensor", position=(0.0, 0.0, 0.35))

    def _positions(self, lab: Label) -> np.ndarray[Any, np.dtype[np.float32]]:
        cloud = self.model.clouds[self.index]
        moved = lab is Label.MIRRORED and self.moved
        return cloud.corrected[lab] if moved else cloud.points[lab]

    def _place_phantoms(self) -> None:
        self.moved = bool(self.phantoms.value)
        handle = self.clouds.get(Label.MIRRORED)
        if handle is not None:
            handle.points = self._positions(Label.MIRRORED)

    def _set_visible(self, lab: Label) -> None:
        handle = self.clouds.get(lab)
        if handle is not None:
            handle.visible = self._shown(lab)

    def _texts(self) -> None:
        cloud = self.model.clouds[self.index]
        rows = []
        for lab in Label:
            r, g, b = self.colours[lab]
            rows.append(
                f'<div style="font-size:0.8em"><span style="color:rgb({r},{g},{b})">■</span> '
                f"{lab.name.lower()}: {cloud.counts[lab]:,}</div>"
            )
        self.legend.content = "".join(rows)
        lines = [f"{cloud.name}: {cloud.n_total:,} points"]
        if cloud.decimated:
            lines.append(
                f"**decimated for display**: {cloud.n_shown:,} of {cloud.n_total:,} points "
                "shown (fixed-seed subsample); the counts are of all points"
            )
        lines += list(self.model.notes)
        self.status.content = "\n\n".join(lines)
        captions = [obj.caption() for obj in cloud.objects] or [NO_OBJECTS]
        self.object_menu.options = captions
        self.object_menu.disabled = not cloud.objects
        if self.object_menu.value != captions[0]:
            self.object_menu.value = captions[0]  # shows it (on_update)
        else:
            self._show_object()

    def _picker(self, object_id: int) -> Callable[[Any], None]:
        def on_click(_: Any) -> None:
            self.pick(object_id)

        return on_click

    def pick(self, object_id: int) -> None:
        """Pick an object of the cloud on the page, as a click on its rectangle does."""
        for obj in self.model.clouds[self.index].objects:
            if obj.id == object_id:
                self.object_menu.value = obj.caption()

    def _show_object(self) -> None:
        """The picked object's type, size and the checks' values and votes; its face
        stronger."""
        cloud = self.model.clouds[self.index]
        picked = next((o for o in cloud.objects if o.caption() == self.object_menu.value), None)
        for oid, face in self.faces.items():
            face.opacity = (
                PICKED_OPACITY if picked is not None and oid == picked.id else FACE_OPACITY
            )
        if picked is None:
            self.objects_text.content = NO_OBJECTS
            return
        checks = "".join(f"\n- {line}" for line in picked.details().splitlines())
        others = len(cloud.objects) - 1
        more = f"\n\n({others} more in the menu above)" if others else ""
        self.objects_text.content = f"**{picked.caption()}**{checks}{more}"

    def close(self) -> None:
        # viser announces its stop on stdout; the command has its own last line.
        with contextlib.redirect_stdout(io.StringIO()):
            self.server.stop()
