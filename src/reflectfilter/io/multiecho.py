"""3D scans from the 2D lines of a rotating multi-echo scanner (MultiEchoLaserScan).

The 3D scan is the lines of half a turn of the scanner's mount, whose pose comes from
:mod:`reflectfilter.io.mount` (``/tf`` or ``/joint_states``). Every pulse is placed with
the mount pose at its own firing time (line stamp + step · ``time_increment``): the mount
turns about 1° during one line, a few centimetres at 3 m. :class:`MultiEchoAssembler` cuts
the stream of posed lines into scans of ``turn_deg`` of accumulated mount rotation, so that
scan ``k`` holds the lines whose rotation since the first line lies in ``[k, k + 1) · turn``.
The beam id is ``line · steps + step``, the viewpoint the mean laser position of the scan's
lines.

Lines and pose data come in the order of the bag (or of a live system): a line whose pose
is not yet known waits (up to ``wait_s`` behind the newest line), so transforms published a
little after a line still place it.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from reflectfilter.errors import ConfigError
from reflectfilter.io.laserscan import MultiEchoLine
from reflectfilter.io.mount import (
    HOKUYO_ON_TURNTABLE,
    FloatArray,
    JointStateMount,
    MountGeometry,
    PoseSource,
    TfMount,
    _rotation_angle,
)
from reflectfilter.scan import Pose, ScanTuple

__all__ = [
    "HOKUYO_ON_TURNTABLE",
    "AssembledScan",
    "JointStateMount",
    "MountGeometry",
    "MultiEchoAssembler",
    "PoseSource",
    "TfMount",
]


# --- the assembler ---------------------------------------------------------------------------


@dataclass(frozen=True, slots=True)
class AssembledScan:
    """One 3D scan cut from the line stream."""

    index: int
    scan: ScanTuple
    frame_id: str
    stamp_ns: int  # stamp of its first line
    end_ns: int  # stamp of its last line
    lines: int
    turn_deg: float  # mount rotation covered by its lines


@dataclass
class _Part:
    xyz: FloatArray
    intensity: NDArray[np.float32]
    echo: NDArray[np.uint8]
    step: NDArray[np.int64]
    t_ns: NDArray[np.int64]
    origin: FloatArray
    steps: int
    stamp: int


class MultiEchoAssembler:
    """Turn MultiEchoLaserScan lines and mount poses into 3D scans of ``turn_deg`` each.

    Feed lines with :meth:`add_line` and pose data to ``mount`` directly (``mount.add``)
    followed by :meth:`poll`; each returns the scans completed so far. :meth:`flush` at the
    end of the stream returns the last one if it covers ``min_fraction`` of a turn.
    Lines that cannot be posed are dropped and described in :attr:`problems`.
    """

    def __init__(
        self,
        mount: PoseSource,
        *,
        turn_deg: float = 180.0,
        per_beam_time: bool = True,
        wait_s: float = 1.0,
        max_lines: int = 4000,
        min_fraction: float = 0.5,
    ) -> None:
        if not 0.0 < turn_deg <= 3600.0:
            raise ConfigError(f"turn_deg must be in (0, 3600], got {turn_deg}")
        self.mount = mount
        self.turn = np.deg2rad(turn_deg)
        self.per_beam_time = per_beam_time
        self.wait_ns = int(wait_s * 1e9)
        self.max_lines = max_lines
        self.min_fraction = min_fraction
        self.problems: list[tuple[int, str]] = []
        self._pending: deque[MultiEchoLine] = deque()
        self._parts: list[_Part] = []
        self._first_angle = 0.0
        self._angle = 0.0  # accumulated mount rotation since the very first line
        self._last_rot: FloatArray | None = None
        self._scan_index = 0
        self._emitted = 0
        self._newest = -(2**62)

    def add_line(self, line: MultiEchoLine) -> list[AssembledScan]:
        self._pending.append(line)
        self._newest = max(self._newest, line.stamp_ns)
        return self.poll()

    def poll(self) -> list[AssembledScan]:
        """Place the waiting lines whose poses are now known."""
        return self._drain(final=False)

    def flush(self) -> list[AssembledScan]:
        """End of stream: place what can be placed, return the last (partial) scan."""
        out = self._drain(final=True)
        if self._parts:
            span = self._angle - self._first_angle
            if span + 1e-9 >= self.min_fraction * self.turn:
                out.append(self._emit())
            else:
                self.problems.append(
                    (
                        self._parts[0].stamp,
                        f"last scan dropped: it covers {np.rad2deg(span):.0f}° of the "
                        f"{np.rad2deg(self.turn):.0f}° turn",
                    )
                )
                self._parts = []
        return out

    def _times(self, line: MultiEchoLine) -> NDArray[np.int64]:
        steps = np.arange(line.steps, dtype=np.int64)
        if not self.per_beam_time or not np.isfinite(line.time_increment):
            return np.full(line.steps, line.stamp_ns, np.int64)
        out: NDArray[np.int64] = line.stamp_ns + np.round(steps * line.time_increment * 1e9).astype(
            np.int64
        )
        return out

    def _drain(self, final: bool) -> list[AssembledScan]:
        out: list[AssembledScan] = []
        while self._pending:
            line = self._pending[0]
            times = self._times(line)
            end = int(times.max()) if times.size else line.stamp_ns
            horizon = self.mount.horizon(line.frame_id)
            waited_out = self._newest - line.stamp_ns > self.wait_ns
            if not final and not waited_out and (horizon is None or horizon < end):
                break
            self._pending.popleft()
            if times.size == 0:
                continue
            poses, ok = self.mount.poses(line.frame_id, times)
            if not ok.all():
                self.problems.append(
                    (line.stamp_ns, f"no mount pose for the line in frame '{line.frame_id}'")
                )
                continue
            out.extend(self._place(line, poses, times))
        if self._pending:
            self.mount.trim(self._pending[0].stamp_ns - self.wait_ns)
        else:
            self.mount.trim(self._newest - self.wait_ns)
        return out

    def _place(
        self, line: MultiEchoLine, poses: FloatArray, times: NDArray[np.int64]
    ) -> list[AssembledScan]:
        out: list[AssembledScan] = []
        rot = poses[0, :3, :3]
        if self._last_rot is not None:
            self._angle += _rotation_angle(self._last_rot, rot)
        self._last_rot = rot
        # A small tolerance: the angle accumulated over a turn is a sum of many steps.
        index = int(np.floor(self._angle / self.turn + 1e-6))
        if self._parts and (index != self._scan_index or len(self._parts) >= self.max_lines):
            if len(self._parts) >= self.max_lines and index == self._scan_index:
                self.problems.append(
                    (line.stamp_ns, f"mount turned less than a turn in {self.max_lines} lines")
                )
            out.append(self._emit())
        if not self._parts:
            self._scan_index = index
            self._first_angle = self._angle
        xyz, inten, echo, step = line.points()
        world = np.einsum("nij,nj->ni", poses[step, :3, :3], xyz) + poses[step, :3, 3]
        self._parts.append(
            _Part(
                world,
                inten,
                echo,
                step,
                times[step],
                poses[0, :3, 3].copy(),
                line.steps,
                line.stamp_ns,
            )
        )
        return out

    def _emit(self) -> AssembledScan:
        parts, self._parts = self._parts, []
        steps = max(p.steps for p in parts)
        line_no = np.concatenate([np.full(p.step.size, i, np.int64) for i, p in enumerate(parts)])
        t = np.concatenate([p.t_ns for p in parts])
        start = parts[0].stamp
        scan = ScanTuple(
            np.concatenate([p.xyz for p in parts]).reshape(-1, 3),
            np.concatenate([p.intensity for p in parts]),
            np.concatenate([p.echo for p in parts]),
            line_no * steps + np.concatenate([p.step for p in parts]),
            {"t": ((t - start) * 1e-9).astype(np.float32)},
            Pose(np.mean([p.origin for p in parts], axis=0)),
        )
        result = AssembledScan(
            self._emitted,
            scan,
            self.mount.frame_id or "",
            parts[0].stamp,
            parts[-1].stamp,
            len(parts),
            float(np.rad2deg(self._angle - self._first_angle)),
        )
        self._emitted += 1
        return result
