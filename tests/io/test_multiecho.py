"""3D scans assembled from the lines of a rotating mount."""

from __future__ import annotations

import numpy as np

from reflectfilter.io.laserscan import MultiEchoLine
from reflectfilter.io.multiecho import JointStateMount, MultiEchoAssembler


def test_assembler_waits_for_late_joint_states_and_cuts_half_turns() -> None:
    mount = JointStateMount()
    asm = MultiEchoAssembler(mount, turn_deg=180.0)
    omega = np.deg2rad(60.0)
    ranges = np.full((3, 1), 2.0, np.float32)
    scans = []
    for k in range(250):  # 250 lines of 25 ms: two half turns and a bit
        t = k * 25_000_000
        line = MultiEchoLine(t, "laser", -0.1, 0.1, 0.0, 0.1, 30.0, ranges, ranges * np.nan)
        scans += asm.add_line(line)
        mount.add(t - 10_000_000, ["spin"], [omega * (t - 10_000_000) / 1e9])  # lags the line
        scans += asm.poll()
    assert [s.lines for s in scans] == [120, 120]
    assert scans[1].stamp_ns == 120 * 25_000_000
    mount.add(250 * 25_000_000, ["spin"], [omega * 250 * 0.025])
    scans += asm.flush()
    assert [s.lines for s in scans] == [120, 120]  # the last 10 lines: too little of a turn
    assert asm.problems and "last scan dropped" in asm.problems[-1][1]
    first = scans[0].scan
    assert len(first) == 360 and first.beam is not None and first.beam.max() == 359
