"""Point and object metrics of the filter's labels against a ground truth.

The truth is given in the output's label space (:class:`~reflectfilter.labels.Label`),
with ``IGNORE`` for points left out of the metrics (e.g. unclear labels of real data).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field, fields
from typing import Any

import numpy as np
from numpy.typing import NDArray

from reflectfilter.labels import Label

IGNORE = 255  #: truth value of a point left out of every metric
#: Labels that claim a point is not an ordinary real surface: a false alarm on one.
ALARM_LABELS = (Label.MIRROR_SURFACE, Label.GLASS_SURFACE, Label.MIRRORED, Label.UNRESOLVED)
SURFACE_LABELS = (Label.MIRROR_SURFACE, Label.GLASS_SURFACE, Label.UNRESOLVED)
KEPT_LABELS = (Label.VALID, Label.BEHIND_GLASS)


@dataclass(frozen=True, slots=True)
class ClassScore:
    precision: float
    recall: float
    f1: float
    support: int  #: true points of the class
    predicted: int  #: points given the class


def _ratio(a: int, b: int) -> float:
    return float(a) / b if b else float("nan")


def class_scores(truth: NDArray[np.uint8], pred: NDArray[np.uint8]) -> dict[str, ClassScore]:
    """Precision, recall and F1 per label over the points whose truth is not ignored.

    >>> t = np.array([0, 0, 3, 3], np.uint8); p = np.array([0, 3, 3, 3], np.uint8)
    >>> s = class_scores(t, p)["mirrored"]; (round(s.precision, 3), s.recall)
    (0.667, 1.0)
    """
    keep = truth != IGNORE
    t, p = truth[keep], pred[keep]
    out: dict[str, ClassScore] = {}
    for lab in Label:
        tp = int(np.sum((t == lab) & (p == lab)))
        support, predicted = int(np.sum(t == lab)), int(np.sum(p == lab))
        prec, rec = _ratio(tp, predicted), _ratio(tp, support)
        f1 = 2 * prec * rec / (prec + rec) if prec + rec > 0 else float("nan")
        out[lab.name.lower()] = ClassScore(prec, rec, f1, support, predicted)
    return out


def fraction(mask_true: NDArray[np.bool_], mask_ok: NDArray[np.bool_]) -> float:
    """Share of the points in ``mask_true`` that also satisfy ``mask_ok`` (NaN if none)."""
    return _ratio(int(np.sum(mask_true & mask_ok)), int(np.sum(mask_true)))


@dataclass(slots=True)
class PointReport:
    """The headline point figures of one scan (or of several, pooled)."""

    n_points: int
    mirrored_recall: float
    mirrored_precision: float
    behind_glass_kept: float
    glass_surface_found: float
    mirror_surface_found: float
    surface_found: float
    real_false_alarm: float
    backprojection_median_m: float
    classes: dict[str, ClassScore] = field(default_factory=dict)

    def as_dict(self) -> dict[str, Any]:
        d: dict[str, Any] = {f.name: getattr(self, f.name) for f in fields(self)}
        d["classes"] = {k: asdict(v) for k, v in self.classes.items()}
        return d


def point_report(
    truth: NDArray[np.uint8],
    pred: NDArray[np.uint8],
    corrected: NDArray[np.float64] | None = None,
    true_xyz: NDArray[np.float64] | None = None,
) -> PointReport:
    """Headline figures: phantom removal, behind-glass kept, surfaces found, false alarms."""
    keep = truth != IGNORE
    t, p = truth[keep], pred[keep]
    phantom, said_mirrored = t == Label.MIRRORED, p == Label.MIRRORED
    backproj = float("nan")
    if corrected is not None and true_xyz is not None:
        hit = (truth == Label.MIRRORED) & (pred == Label.MIRRORED)
        if hit.any():
            backproj = float(np.median(np.linalg.norm(corrected[hit] - true_xyz[hit], axis=1)))
    on_object = (t == Label.MIRROR_SURFACE) | (t == Label.GLASS_SURFACE)
    return PointReport(
        n_points=int(keep.sum()),
        mirrored_recall=fraction(phantom, said_mirrored),
        mirrored_precision=fraction(said_mirrored, phantom),
        behind_glass_kept=fraction(t == Label.BEHIND_GLASS, np.isin(p, KEPT_LABELS)),
        glass_surface_found=fraction(t == Label.GLASS_SURFACE, p == Label.GLASS_SURFACE),
        mirror_surface_found=fraction(t == Label.MIRROR_SURFACE, p == Label.MIRROR_SURFACE),
        surface_found=fraction(on_object, np.isin(p, SURFACE_LABELS)),
        real_false_alarm=fraction(t == Label.VALID, np.isin(p, ALARM_LABELS)),
        backprojection_median_m=backproj,
        classes=class_scores(truth, pred),
    )


@dataclass(frozen=True, slots=True)
class ObjectMatch:
    """A true object and the detected object that best matches it (or none)."""

    true_type: str
    true_size: tuple[float, float]
    found_type: str | None
    found_size: tuple[float, float] | None
    plane_angle_deg: float | None
    plane_offset_m: float | None

    @property
    def type_right(self) -> bool:
        return self.found_type == self.true_type


def _plane_angle(n1: NDArray[np.float64], n2: NDArray[np.float64]) -> float:
    return float(np.rad2deg(np.arccos(np.clip(abs(float(n1 @ n2)), 0.0, 1.0))))


def match_objects(
    true_objects: list[dict[str, Any]],
    found_objects: list[dict[str, Any]],
    max_angle_deg: float = 15.0,
    max_offset_m: float = 0.3,
) -> tuple[list[ObjectMatch], int]:
    """Match each true object with the nearest found one on its plane inside its extent.

    Returns the matches and the number of found objects that match no true object.
    Objects are dicts with ``type``, ``corners``, ``width``, ``height``, ``plane``.
    """
    used: set[int] = set()
    matches: list[ObjectMatch] = []
    for tobj in true_objects:
        tn = np.asarray(tobj["plane"][:3], dtype=np.float64)
        td = float(tobj["plane"][3])
        tcorners = np.asarray(tobj["corners"], dtype=np.float64)
        tcentre = tcorners.mean(axis=0)
        reach = 0.5 * float(np.hypot(tobj["width"], tobj["height"])) + max_offset_m
        best, best_dist = None, np.inf
        for k, fobj in enumerate(found_objects):
            if k in used:
                continue
            fcentre = np.asarray(fobj["corners"], dtype=np.float64).mean(axis=0)
            fn = np.asarray(fobj["plane"][:3], dtype=np.float64)
            angle = _plane_angle(tn, fn)
            offset = abs(float(tn @ fcentre) + td)
            dist = float(np.linalg.norm(fcentre - tcentre))
            if (
                angle <= max_angle_deg
                and offset <= max_offset_m
                and dist <= reach
                and dist < best_dist
            ):
                best, best_dist = k, dist
        if best is None:
            matches.append(
                ObjectMatch(tobj["type"], (tobj["width"], tobj["height"]), None, None, None, None)
            )
            continue
        used.add(best)
        f = found_objects[best]
        fcentre = np.asarray(f["corners"], dtype=np.float64).mean(axis=0)
        matches.append(
            ObjectMatch(
                tobj["type"],
                (float(tobj["width"]), float(tobj["height"])),
                str(f["type"]),
                (float(f["width"]), float(f["height"])),
                _plane_angle(tn, np.asarray(f["plane"][:3], dtype=np.float64)),
                abs(float(tn @ fcentre) + td),
            )
        )
    return matches, len(found_objects) - len(used)
