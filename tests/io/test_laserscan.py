"""MultiEchoLaserScan lines decoded from their bytes, as rosbags serializes them."""

from __future__ import annotations

from types import ModuleType

import numpy as np
import pytest

from reflectfilter.io.laserscan import parse_multi_echo
from reflectfilter.io.ros import MessageDecodeError


@pytest.mark.parametrize("fmt", ["ros1", "ros2"])
def test_multi_echo_parser_matches_rosbags(kit: ModuleType, fmt: str) -> None:
    pytest.importorskip("rosbags")
    bag = kit.BagMaker.__new__(kit.BagMaker)
    bag.fmt, bag.ts, bag.seq = fmt, kit.store_for(fmt), 0
    sw = kit.make_sweep(0)
    k = kit.LINES // 2  # a line across the mirror: some pulses have two echoes
    raw = bag.serialize(bag.multi_echo(1_234_567_890_123, sw.ranges[k], sw.intensities[k]))
    line = parse_multi_echo(raw, cdr=fmt == "ros2")
    assert line.stamp_ns == 1_234_567_890_123 and line.frame_id == "laser"
    assert line.ranges.shape == (kit.STEPS, 2)
    np.testing.assert_allclose(line.ranges, sw.ranges[k].astype(np.float32), equal_nan=True)
    np.testing.assert_allclose(line.intensities, sw.intensities[k], equal_nan=True)
    for cut in (10, len(raw) // 2, len(raw) - 1):
        with pytest.raises(MessageDecodeError):
            parse_multi_echo(raw[:cut], cdr=fmt == "ros2")
