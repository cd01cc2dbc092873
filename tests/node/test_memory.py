"""The heap figure of ``/diagnostics`` follows what the process holds."""

from __future__ import annotations

import numpy as np
import pytest

from reflectfilter.node.memory import heap_in_use


def test_heap_in_use_counts_an_array_while_it_lives() -> None:
    before = heap_in_use()
    if before is None:
        pytest.skip("no glibc mallinfo2 on this machine")
    block = np.ones(10_000_000)  # 80 MB
    held = heap_in_use()
    del block
    after = heap_in_use()
    assert held is not None and after is not None
    assert held - before >= 80_000_000
    assert abs(after - before) < 8_000_000
