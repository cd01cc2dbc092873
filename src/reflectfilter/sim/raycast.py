"""Ray casting of the simulated scanner: every sub-ray of every pulse against every rectangle.

The nearest hit of N rays among P rectangles is one compiled kernel (numba, parallel over rays).
Around it, numpy follows the light generation by generation: each hit gives a return (the
surface's own echo) and, at a mirror or a pane, children that go on (reflected, transmitted)
carrying their share of the energy, until ``max_interactions`` or until a path carries less than
``min_path_energy``. Loops run over generations only, never over rays.

Surface echo strength ``s``, relative to a white Lambertian target at normal incidence:

* diffuse: ``ρ cos θ``;
* specular (mirror, glass): ``R · exp(-θ²/2σ²) / (8σ²)``: the light a surface of Gaussian facet
  slopes (spread σ, the material's ``lobe_deg``) sends straight back, over what a white
  Lambertian surface sends back (``1/π`` per steradian). A facet must face the ray (tilt θ), and
  reflection doubles angles (solid angle ×4), hence ``R·D(θ)/4`` against ``1/π``. It is a narrow
  lobe: ≈ 450 × white for a mirror at perpendicular incidence (saturating), nothing a few σ off.

Its intensity is ``energy · s · I(path)``, ``I`` the sensor's white-paper range curve at the whole
path length. Two-way energy shares: mirror ``R²``; glass transmitted ``(1 - R_pane)²``, reflected
``R_pane²`` (out and back both go by the pane), ``R_pane = 2R/(1+R)`` from Fresnel
(unpolarised) for both surfaces of a clear pane, or Schlick's ``R0 + (1 − R0)(1 − cos θ)^5``
for a pane given by its normal reflectance ``R0`` (tinted, coated).
Refraction is left out: a parallel pane shifts a ray by millimetres, below the range noise.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Protocol, cast

import numba
import numpy as np
from numpy.typing import NDArray

from reflectfilter.scan import Pose, ScanTuple
from reflectfilter.sim.scene import Diffuse, Glass, Mirror, Scene
from reflectfilter.sim.sensor import (
    FloatArray,
    IntArray,
    Returns,
    SensorModel,
    form_echoes,
    rank_within,
)
from reflectfilter.sim.truth import GroundTruth, SimulatedScan, TruthClass

_DIFFUSE, _MIRROR, _GLASS = 0, 1, 2


def _nearest_hits_py(
    origin: FloatArray,
    direction: FloatArray,
    skip: NDArray[np.int32],
    center: FloatArray,
    normal: FloatArray,
    axis_u: FloatArray,
    axis_v: FloatArray,
    half: FloatArray,
    t_out: FloatArray,
    idx_out: NDArray[np.int32],
) -> None:
    n_rays, n_rect = origin.shape[0], center.shape[0]
    for i in numba.prange(n_rays):
        ox, oy, oz = origin[i, 0], origin[i, 1], origin[i, 2]
        dx, dy, dz = direction[i, 0], direction[i, 1], direction[i, 2]
        best = np.inf
        hit = -1
        for p in range(n_rect):
            if p == skip[i]:  # the surface the ray leaves
                continue
            nx, ny, nz = normal[p, 0], normal[p, 1], normal[p, 2]
            den = nx * dx + ny * dy + nz * dz
            if abs(den) < 1e-12:
                continue
            qx, qy, qz = center[p, 0] - ox, center[p, 1] - oy, center[p, 2] - oz
            t = (qx * nx + qy * ny + qz * nz) / den
            if t <= 1e-9 or t >= best:
                continue
            rx, ry, rz = t * dx - qx, t * dy - qy, t * dz - qz
            if abs(rx * axis_u[p, 0] + ry * axis_u[p, 1] + rz * axis_u[p, 2]) > half[p, 0]:
                continue
            if abs(rx * axis_v[p, 0] + ry * axis_v[p, 1] + rz * axis_v[p, 2]) > half[p, 1]:
                continue
            best = t
            hit = p
        t_out[i] = best
        idx_out[i] = hit


_nearest_hits_kernel = cast(
    Callable[..., None],
    numba.njit(cache=True, parallel=True)(_nearest_hits_py),
)


def nearest_hits(
    scene: Scene, origin: FloatArray, direction: FloatArray, skip: NDArray[np.int32]
) -> tuple[FloatArray, NDArray[np.int32]]:
    """Distance to and index of the nearest rectangle along each ray (``inf``, -1 for none)."""
    n = origin.shape[0]
    t = np.empty(n, np.float64)
    idx = np.empty(n, np.int32)
    if n:
        _nearest_hits_kernel(
            np.ascontiguousarray(origin, np.float64),
            np.ascontiguousarray(direction, np.float64),
            np.ascontiguousarray(skip, np.int32),
            scene.center,
            scene.normal,
            scene.axis_u,
            scene.axis_v,
            scene.half_size,
            t,
            idx,
        )
    return t, idx


@dataclass(frozen=True, slots=True)
class _MaterialTable:
    """Per-material arrays, indexed by ``Scene.material``."""

    kind: NDArray[np.int8]
    rho: FloatArray  # diffuse reflectivity; dust of a mirror or pane
    back_rho: FloatArray  # the back of a mirror
    reflectance: FloatArray  # mirror
    ior: FloatArray  # glass
    lobe: FloatArray  # specular spread σ, radians
    r0: FloatArray  # glass given by its reflectance at normal incidence (Schlick); -1: by ior

    @classmethod
    def of(cls, scene: Scene) -> _MaterialTable:
        rows = []
        for m in scene.materials:
            if isinstance(m, Diffuse):
                rows.append((_DIFFUSE, m.reflectivity, m.reflectivity, 0.0, 1.0, 1.0, -1.0))
            elif isinstance(m, Mirror):
                lobe = np.deg2rad(m.lobe_deg)
                rows.append((_MIRROR, m.dust, m.back_reflectivity, m.reflectance, 1.0, lobe, -1.0))
            elif isinstance(m, Glass):
                lobe = np.deg2rad(m.lobe_deg)
                r0 = -1.0 if m.reflectance is None else m.reflectance
                rows.append((_GLASS, m.dust, m.dust, 0.0, m.refractive_index, lobe, r0))
        a = np.array(rows, dtype=np.float64).reshape(-1, 7)
        return cls(a[:, 0].astype(np.int8), a[:, 1], a[:, 2], a[:, 3], a[:, 4], a[:, 5], a[:, 6])


def fresnel_pane(cos_i: FloatArray, ior: FloatArray) -> FloatArray:
    """Reflectance of a clear pane (both surfaces, incoherent, no absorption), unpolarised."""
    sin_t = np.sqrt(np.clip(1.0 - cos_i**2, 0.0, 1.0)) / ior
    cos_t = np.sqrt(np.clip(1.0 - sin_t**2, 0.0, 1.0))
    rs = ((cos_i - ior * cos_t) / (cos_i + ior * cos_t)) ** 2
    rp = ((cos_t - ior * cos_i) / (cos_t + ior * cos_i)) ** 2
    r = 0.5 * (rs + rp)
    return 2.0 * r / (1.0 + r)


def schlick(cos_i: FloatArray, r0: FloatArray) -> FloatArray:
    """Reflectance at incidence ``arccos(cos_i)`` of a pane of normal reflectance ``r0``."""
    out: FloatArray = r0 + (1.0 - r0) * (1.0 - cos_i) ** 5
    return out


def specular_strength(reflectance: FloatArray, theta: FloatArray, lobe: FloatArray) -> FloatArray:
    """Back-scatter of a specular lobe relative to a white Lambertian surface (module doc)."""
    return reflectance * np.exp(-0.5 * (theta / lobe) ** 2) / (8.0 * lobe**2)


class TracingSensor(Protocol):
    """What :func:`trace` needs of a sensor (the rotating scanner or the spinning lidar)."""

    @property
    def max_interactions(self) -> int: ...

    @property
    def min_path_energy(self) -> float: ...

    def intensity_curve(self, d: FloatArray) -> FloatArray: ...


def trace(
    scene: Scene,
    sensor: TracingSensor,
    origin: FloatArray,
    direction: FloatArray,
    weight: FloatArray,
    beam: IntArray,
) -> Returns:
    """All returns of the given sub-rays (all starting at ``origin``), over all generations."""
    mt = _MaterialTable.of(scene)
    n = direction.shape[0]
    o = np.broadcast_to(np.asarray(origin, np.float64), (n, 3))
    d = direction
    energy = weight.astype(np.float64)
    length = np.zeros(n)
    skip = np.full(n, -1, np.int32)
    reflected = np.zeros(n, bool)  # the path has a specular reflection: what it sees is a phantom
    through = np.zeros(n, bool)  # the path went through glass
    refl_obj = np.full(n, -1, np.int32)  # the first mirror (or pane) that reflected it
    pass_obj = np.full(n, -1, np.int32)  # the first pane it went through
    out: dict[str, list[NDArray[np.generic]]] = {k: [] for k in Returns.__slots__}
    for _ in range(sensor.max_interactions):
        if d.shape[0] == 0:
            break
        t, p = nearest_hits(scene, o, d, skip)
        ok = p >= 0  # rays that leave the scene return nothing
        o, d, t, p = o[ok], d[ok], t[ok], p[ok]
        energy, length, beam = energy[ok], length[ok], beam[ok]
        reflected, through, refl_obj, pass_obj = (
            reflected[ok],
            through[ok],
            refl_obj[ok],
            pass_obj[ok],
        )
        pos = o + t[:, None] * d
        length = length + t
        m = scene.material[p]
        kind = mt.kind[m]
        nrm = scene.normal[p]
        dn = np.einsum("ij,ij->i", d, nrm)
        cos_i = np.minimum(np.abs(dn), 1.0)
        theta = np.arccos(cos_i)
        mirror_front = (kind == _MIRROR) & (dn < 0.0)
        glass = kind == _GLASS
        r_spec = np.where(mirror_front, mt.reflectance[m], 0.0)
        r_spec[glass] = fresnel_pane(cos_i[glass], mt.ior[m[glass]])
        coated = glass & (mt.r0[m] >= 0.0)
        if coated.any():
            r_spec[coated] = schlick(cos_i[coated], mt.r0[m[coated]])
        rho = np.where((kind == _MIRROR) & ~mirror_front, mt.back_rho[m], mt.rho[m])
        s = rho * cos_i + specular_strength(r_spec, theta, mt.lobe[m])

        obj = scene.object_id[p]
        own = mirror_front | glass
        cls = np.full(t.size, TruthClass.REAL, np.uint8)
        cls[through] = TruthClass.BEHIND_GLASS
        cls[mirror_front] = TruthClass.ON_MIRROR
        cls[glass] = TruthClass.ON_GLASS
        cls[reflected] = TruthClass.PHANTOM
        oid = np.where(through, pass_obj, -1)
        oid = np.where(own, obj, oid)
        oid = np.where(reflected, refl_obj, oid)
        out["beam"].append(beam)
        out["path"].append(length)
        out["signal"].append(energy * s * sensor.intensity_curve(length))
        out["kind"].append(cls)
        out["object_id"].append(oid.astype(np.int32))
        out["point"].append(pos)
        out["surface"].append(p)

        # Children: the reflected part of a mirror or pane, the transmitted part of a pane.
        refl_energy = energy * r_spec**2
        trans_energy = energy * (1.0 - r_spec) ** 2
        go_r = np.flatnonzero(own & (refl_energy >= sensor.min_path_energy))
        go_t = np.flatnonzero(glass & (trans_energy >= sensor.min_path_energy))
        pick = np.concatenate([go_r, go_t])
        is_r = np.arange(pick.size) < go_r.size
        d_ref = d[go_r] - 2.0 * dn[go_r, None] * nrm[go_r]
        o = pos[pick]
        d = np.concatenate([d_ref, d[go_t]])
        energy = np.concatenate([refl_energy[go_r], trans_energy[go_t]])
        length, beam, skip = length[pick], beam[pick], p[pick]
        refl_obj = np.where(is_r & (refl_obj[pick] < 0), obj[pick], refl_obj[pick])
        pass_obj = np.where(~is_r & (pass_obj[pick] < 0), obj[pick], pass_obj[pick])
        reflected = reflected[pick] | is_r
        through = through[pick] | ~is_r
    if not out["beam"]:
        return Returns(
            np.zeros(0, np.int64),
            np.zeros(0),
            np.zeros(0),
            np.zeros(0, np.uint8),
            np.zeros(0, np.int32),
            np.zeros((0, 3)),
            np.zeros(0, np.int32),
        )
    return Returns(
        beam=np.concatenate(out["beam"]).astype(np.int64),
        path=np.concatenate(out["path"]).astype(np.float64),
        signal=np.concatenate(out["signal"]).astype(np.float64),
        kind=np.concatenate(out["kind"]).astype(np.uint8),
        object_id=np.concatenate(out["object_id"]).astype(np.int32),
        point=np.concatenate(out["point"]).astype(np.float64),
        surface=np.concatenate(out["surface"]).astype(np.int32),
    )


def sensor_rays(
    sensor: SensorModel, pose: Pose
) -> tuple[FloatArray, FloatArray, FloatArray, IntArray]:
    """Central directions ``(B, 3)`` of all beams in the scene frame, and the footprint sub-rays
    of the beams the mount does not block: directions ``(K·b, 3)``, energy weights, beam ids."""
    rot = pose.rotation_matrix()
    direction, tangent, normal = (a @ rot.T for a in sensor.beam_frames())
    free = np.flatnonzero(np.tile(sensor.unblocked_steps(), sensor.lines))
    d, tg, nm = direction[free], tangent[free], normal[free]
    offsets, weights = sensor.footprint()
    subs = []
    for a, c in offsets:  # a handful of sub-rays: centre and ring
        r = float(np.hypot(a, c))
        # Exactly r off the centre, towards (a, c) in the (line tangent, scan-plane normal) frame.
        subs.append(d if r == 0.0 else np.cos(r) * d + np.sin(r) * (a / r * tg + c / r * nm))
    sub_w = np.repeat(weights, free.size)
    sub_beam = np.tile(free.astype(np.int64), len(subs))
    return direction, np.concatenate(subs), sub_w, sub_beam


def simulate(
    scene: Scene, sensor: SensorModel | None = None, pose: Pose | None = None, seed: int = 0
) -> SimulatedScan:
    """One multi-echo scan of ``scene`` and its ground truth.

    ``pose`` is the turntable's pose in the scene frame (default: the scene's sensor pose); the
    scan's points are in the scene frame with that pose as viewpoint. Same inputs and seed, same
    scan.
    """
    sensor = sensor or SensorModel()
    pose = pose or scene.sensor_pose
    rng = np.random.default_rng(seed)
    origin = pose.translation
    central, sub_dirs, sub_w, sub_beam = sensor_rays(sensor, pose)
    ret = trace(scene, sensor, origin, sub_dirs, sub_w, sub_beam)
    ech = form_echoes(ret, sensor, rng)

    dirs = central[ech.beam]
    xyz = origin + ech.range[:, None] * dirs
    cls = ret.kind[ech.source].copy()
    # A further echo of an ordinary surface in a pulse that already has one: the footprint
    # straddled an edge (echoes are sorted by beam, then range).
    real = np.flatnonzero(cls == TruthClass.REAL)
    cls[real[rank_within(ech.beam[real]) > 0]] = TruthClass.EDGE
    phantom = cls == TruthClass.PHANTOM
    true_xyz = np.where(
        phantom[:, None], ret.point[ech.source], origin + ech.true_range[:, None] * dirs
    )
    scan = ScanTuple(xyz, ech.intensity, ech.echo, ech.beam, {}, pose)
    truth = GroundTruth(
        cls=cls,
        true_xyz=true_xyz,
        object_id=ret.object_id[ech.source].astype(np.int32),
        objects=list(scene.objects),
        scene=scene.name,
        seed=seed,
        sensor=sensor.model_dump(),
    )
    return SimulatedScan(scan, truth)
