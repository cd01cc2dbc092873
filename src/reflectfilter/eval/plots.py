"""Pictures of a filtered scan: the paper's intensity plots and views coloured by label."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from reflectfilter.labels import Label
from reflectfilter.prefilter.pipeline import Result
from reflectfilter.scan import ScanTuple

LABEL_COLOURS = {
    Label.VALID: "#b0b0b0",
    Label.MIRROR_SURFACE: "#1f4fd1",
    Label.GLASS_SURFACE: "#17a2b8",
    Label.MIRRORED: "#d62728",
    Label.BEHIND_GLASS: "#2ca02c",
    Label.FILTERED: "#ffbf00",
    Label.UNRESOLVED: "#9467bd",
}


def _pyplot() -> Any:
    import matplotlib

    matplotlib.use("Agg")  # files only: no display needed
    import matplotlib.pyplot as plt

    return plt


def intensity_plots(scan: ScanTuple, result: Result, out: Path, stem: str) -> list[Path]:
    """Per object: on-plane vs behind intensities (Figs. 3/4) and behind only (Figs. 6/7)."""
    plt = _pyplot()
    paths: list[Path] = []
    for i, obj in enumerate(result.objects):
        on_i = scan.intensity[obj.surface]
        be_i = scan.intensity[obj.behind]
        fig, ax = plt.subplots(1, 2, figsize=(11, 3.6))
        ax[0].plot(np.arange(be_i.size), be_i, ".", ms=3, color="#2ca02c", label='behind ("error")')
        ax[0].plot(np.arange(on_i.size), on_i, ".", ms=3, color="#d62728", label="on the plane")
        ax[0].set_title(f"{obj.type.value}: intensities on and behind the plane (Figs. 3/4)")
        ax[0].set_xlabel("point")
        ax[0].set_ylabel("intensity")
        ax[0].legend(loc="upper right")
        med = float(np.median(be_i)) if be_i.size else 0.0
        ax[1].plot(np.arange(be_i.size), be_i, ".", ms=3, color="#2ca02c")
        ax[1].axhline(med, color="k", lw=1, label="median")
        ax[1].axhspan(0.8 * med, 1.2 * med, color="k", alpha=0.1, label="±20 % (thres_similar)")
        ax[1].set_title("intensities behind the plane (Figs. 6/7)")
        ax[1].set_xlabel("point")
        ax[1].legend(loc="upper right")
        fig.tight_layout()
        path = out / f"{stem}-intensity-{i}.png"
        fig.savefig(path, dpi=110)
        plt.close(fig)
        paths.append(path)
    return paths


def label_views(scan: ScanTuple, result: Result, out: Path, stem: str) -> Path:
    """Top and side view of the scan coloured by label, with the found rectangles drawn."""
    plt = _pyplot()
    fig, axes = plt.subplots(1, 2, figsize=(13, 5.5))
    xyz = scan.xyz
    finite = np.isfinite(xyz).all(axis=1)
    for ax, (a, b), name in zip(
        axes, [(0, 1), (0, 2)], ["top view (x, y)", "side view (x, z)"], strict=True
    ):
        for lab, colour in LABEL_COLOURS.items():
            m = finite & (result.labels == lab)
            if not m.any():
                continue
            size = 0.3 if lab == Label.VALID else 3.0
            ax.scatter(
                xyz[m, a],
                xyz[m, b],
                s=size,
                c=colour,
                label=f"{lab.name.lower()} ({m.sum()})",
                linewidths=0,
            )
        for obj in result.objects:
            c = obj.rectangle.corners()
            ring = np.vstack([c, c[:1]])
            ax.plot(ring[:, a], ring[:, b], "-", color="k", lw=1.5)
        o = scan.origin
        ax.plot(o[a], o[b], "k^", ms=8)
        ax.set_title(name)
        ax.set_aspect("equal")
    axes[0].legend(loc="upper left", fontsize=7, markerscale=4)
    fig.tight_layout()
    path = out / f"{stem}-labels.png"
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
