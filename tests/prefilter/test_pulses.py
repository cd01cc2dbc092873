import numpy as np

from reflectfilter.prefilter.pulses import azimuth_step, pulse_ids
from reflectfilter.scan import ScanTuple


def _dual_return(step_deg: float, with_ring: bool) -> tuple[ScanTuple, np.ndarray]:
    az = np.deg2rad(np.arange(-180, 180, step_deg))
    rings = np.arange(4)
    A, R = np.meshgrid(az, rings)
    A, R = A.ravel(), R.ravel()
    elev = np.deg2rad(R * 2.0 - 3.0)
    dirs = np.c_[np.cos(elev) * np.cos(A), np.cos(elev) * np.sin(A), np.sin(elev)]
    n = dirs.shape[0]
    xyz = np.vstack([dirs * 3.0, dirs * 5.0])
    fields = {"ring": np.r_[R, R].astype(np.float32)} if with_ring else {}
    scan = ScanTuple.from_arrays(
        xyz, intensity=np.ones(2 * n), echo=np.r_[np.ones(n), 2 * np.ones(n)], fields=fields
    )
    truth = np.r_[np.arange(n), np.arange(n)]
    return scan, truth


def _same_partition(a: np.ndarray, b: np.ndarray) -> bool:
    _, ia = np.unique(a, return_inverse=True)
    _, ib = np.unique(b, return_inverse=True)
    pairs = set(zip(ia.tolist(), ib.tolist(), strict=True))
    return len(pairs) == len(set(ia.tolist())) == len(set(ib.tolist()))


def test_pairing_by_ring_and_azimuth_bin_derived_from_data() -> None:
    scan, truth = _dual_return(0.6, with_ring=True)
    assert _same_partition(pulse_ids(scan), truth)


def test_pairing_by_nearest_direction_without_ring() -> None:
    scan, truth = _dual_return(0.6, with_ring=False)
    assert _same_partition(pulse_ids(scan), truth)


def test_beam_id_wins() -> None:
    scan = ScanTuple.from_arrays(np.ones((3, 3)), beam=[4, 4, 9])
    assert pulse_ids(scan).tolist() == [4, 4, 9]


def test_azimuth_step() -> None:
    az = np.deg2rad(np.arange(0, 360, 0.2))
    assert np.isclose(np.rad2deg(azimuth_step(az, np.zeros(az.size, np.int64))), 0.2)


def test_pairing_follows_a_firing_phase_that_drifts_along_the_ring() -> None:
    # A channel's azimuths drift against any fixed grid of bins (3DRef QT64: over
    # 0.6 of a step within one ring) while consecutive firings stay one step apart. Here the
    # phase drifts by 0.9 step over the turn; each second return lies within 0.2 step of its
    # first return.
    step = np.deg2rad(0.6)
    k = np.arange(600)
    az = -np.pi + (k + 0.9 * k / 600) * step * (600 / 600.9)
    ring = np.zeros(600)
    dirs = np.c_[np.cos(az), np.sin(az), np.zeros(600)]
    later = k[::7]
    jitter = 0.2 * step * np.sin(later)
    dirs2 = np.c_[np.cos(az[later] + jitter), np.sin(az[later] + jitter), np.zeros(later.size)]
    scan = ScanTuple.from_arrays(
        np.vstack([dirs * 3.0, dirs2 * 6.0]),
        echo=np.r_[np.ones(600), np.full(later.size, 2)],
        fields={"ring": np.r_[ring, np.zeros(later.size)]},
    )
    ids = pulse_ids(scan)
    assert np.unique(ids[:600]).size == 600  # no two first returns in one pulse
    assert (ids[600:] == ids[later]).all()


def test_ring_pairing_and_step_equal_the_kdtree_forms() -> None:
    # Several rings with jittered firing azimuths across the ±180° seam, second returns near
    # (and some beyond half a step from) a first return, a ring with no first return, a
    # non-finite point, and sparse ring numbers; the step from rounded azimuths (ties).
    from reflectfilter.prefilter.pulses import (
        _pair_in_rings,
        azimuth_step_reference,
        pair_in_rings_reference,
    )

    rng = np.random.default_rng(3)
    step = np.deg2rad(0.6)
    for rings in (np.arange(4), np.array([0, 7, 1000, 5000])):
        k = np.arange(600)
        az = np.concatenate([-np.pi + (k + rng.uniform(-0.2, 0.2, 600)) * step for _ in rings])
        ring = np.repeat(rings, 600)
        pick = rng.choice(az.size, 500, replace=False)
        az2 = az[pick] + rng.uniform(-0.7, 0.7, 500) * step
        ring2 = ring[pick]
        azimuth = np.arctan2(np.sin(np.r_[az, az2, 0.1]), np.cos(np.r_[az, az2, 0.1]))
        azimuth[5] = np.nan
        ring_all = np.r_[ring, ring2, rings[-1] + 3]
        first = np.r_[np.ones(az.size, bool), np.zeros(501, bool)]
        got = _pair_in_rings(azimuth, ring_all, first)
        assert np.array_equal(got, pair_in_rings_reference(azimuth, ring_all, first))
        paired = got[az.size : az.size + 500] != np.arange(az.size, az.size + 500)
        assert 200 < paired.sum() < 500  # both paired and unpaired second returns
        rounded = np.round(azimuth, 3)
        assert azimuth_step(rounded, ring_all) == azimuth_step_reference(rounded, ring_all)
