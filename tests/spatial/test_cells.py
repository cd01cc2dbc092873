"""The cell grid's build against cells computed by hand."""

import numpy as np
import pytest

from reflectfilter.spatial.cells import build_grid


@pytest.mark.parametrize("order", ["runs", "shuffled"])
def test_grid_groups_every_point_by_its_cell(order: str) -> None:
    # Many points per cell (the hash table is sized by the runs of equal cells, far fewer
    # than the points): each cell's points, as sorted by the grid, are those of its cell.
    rng = np.random.default_rng(3)
    cell = 0.25
    centres = rng.integers(-20, 20, (300, 3)) * cell + cell / 2
    ref = np.repeat(centres, 40, axis=0) + rng.uniform(-0.4, 0.4, (12_000, 3)) * cell
    if order == "shuffled":
        ref = ref[rng.permutation(ref.shape[0])]
    query = rng.uniform(-3, 3, (500, 3))
    sel = np.arange(500)
    lo, hi = np.full(3, -6.0), np.full(3, 6.0)
    table, _ids, keys, ref_sorted, r_start, q_start, q_order, r_index = build_grid(
        ref, query, sel, cell, lo, hi
    )
    assert keys.size == np.unique(np.floor(np.r_[ref, query] / cell), axis=0).shape[0]
    assert table.size >= 2 * keys.size
    assert np.array_equal(np.sort(r_index), np.arange(ref.shape[0]))
    assert np.array_equal(ref_sorted.T, ref[r_index])
    ref_cell = np.floor(ref[r_index] / cell)
    q_cell = np.floor(query[q_order] / cell)
    for c in range(keys.size):
        own = ref_cell[r_start[c] : r_start[c + 1]]
        mine = q_cell[q_start[c] : q_start[c + 1]]
        both = np.r_[own, mine]
        assert both.size and (both == both[0]).all()
    # No two cells alike.
    firsts = [
        (ref_cell[r_start[c]] if r_start[c + 1] > r_start[c] else q_cell[q_start[c]]).tolist()
        for c in range(keys.size)
    ]
    assert len({tuple(f) for f in firsts}) == keys.size
