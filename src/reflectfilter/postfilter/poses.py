"""Sensor poses of a sequence from a pose file (the 3DRef layout: ``t x y z qx qy qz qw``).

Each line holds a timestamp, the sensor position and its orientation as a unit quaternion in
the map frame; a scan's file name (without suffix) is its timestamp. Blank lines and lines
starting with ``#`` are skipped.

>>> import tempfile, os
>>> with tempfile.NamedTemporaryFile("w", suffix=".txt", delete=False) as fh:
...     _ = fh.write("10.5 1 2 3 0 0 0 1\\n11.5 4 5 6 0 0 0.7071068 0.7071068\\n")
>>> table = PoseTable.read(fh.name); os.unlink(fh.name)
>>> table.lookup("11.5").translation.tolist()
[4.0, 5.0, 6.0]
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from reflectfilter.errors import ScanDataError, ScanFormatError
from reflectfilter.scan import Pose


@dataclass(frozen=True, slots=True)
class PoseTable:
    """Timestamped sensor poses, sorted by time."""

    source: str
    times: NDArray[np.float64]
    values: NDArray[np.float64]  #: (n, 7): x y z qx qy qz qw

    @classmethod
    def read(cls, path: str | os.PathLike[str]) -> PoseTable:
        p = Path(path)
        try:
            text = p.read_text(encoding="utf-8")
        except FileNotFoundError:
            raise ScanFormatError(f"{p}: pose file not found") from None
        except (OSError, UnicodeDecodeError) as exc:
            raise ScanFormatError(f"{p}: cannot read pose file ({exc})") from None
        rows: list[list[float]] = []
        for number, line in enumerate(text.splitlines(), start=1):
            s = line.strip()
            if not s or s.startswith("#"):
                continue
            parts = s.split()
            if len(parts) != 8:
                raise ScanFormatError(
                    f"{p}:{number}: expected 8 values 't x y z qx qy qz qw', got {len(parts)}"
                )
            try:
                row = [float(v) for v in parts]
            except ValueError:
                raise ScanFormatError(f"{p}:{number}: not a number in '{s}'") from None
            if not np.isfinite(row).all() or np.linalg.norm(row[4:]) < 1e-9:
                raise ScanFormatError(f"{p}:{number}: non-finite value or zero quaternion")
            rows.append(row)
        if not rows:
            raise ScanFormatError(f"{p}: pose file holds no pose")
        a = np.array(rows)
        order = np.argsort(a[:, 0], kind="stable")
        return cls(str(p), a[order, 0], a[order, 1:])

    def pose_at(self, t: float, tolerance: float = 0.005) -> Pose:
        """The pose whose timestamp is nearest ``t``, within ``tolerance`` seconds."""
        k = int(np.searchsorted(self.times, t))
        best = min(
            (i for i in (k - 1, k) if 0 <= i < self.times.size),
            key=lambda i: abs(self.times[i] - t),
        )
        if abs(self.times[best] - t) > tolerance:
            raise ScanDataError(
                f"{self.source}: no pose within {tolerance * 1e3:.0f} ms of t = {t:.6f}"
            )
        x, y, z, qx, qy, qz, qw = self.values[best]
        return Pose(np.array([x, y, z]), np.array([qw, qx, qy, qz]))

    def lookup(self, name: str, tolerance: float = 0.005) -> Pose:
        """The pose of a scan named by its timestamp (a file stem such as ``1689496219.652560``)."""
        try:
            t = float(name)
        except ValueError:
            raise ScanDataError(
                f"{name}: with a pose file, each scan's file name must be its timestamp"
            ) from None
        return self.pose_at(t, tolerance)
