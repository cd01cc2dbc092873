"""``python -m benchmarks.object_types``: why an object gets the type it gets, scene by scene.

For every scene of the families (the split's seeds, as ``reflectfilter eval --family``) and
every object the pre-filter finds: the true type of the object it lies on (``-`` on none),
each check's value, vote and margin, the vote's score and the type decided. A true object
that is observable but not found is listed too (type ``none``), so that a scene whose type is
wrong because nothing was found is told from one whose vote went wrong. At the end, per family
and sensor: the scenes typed right, typed wrong (and of those, the ones whose mistyped objects
are mostly not the reflector: less than half of what lies behind them is its), with nothing
found; and per check how often its vote agreed with the truth on the objects that lie on a
true one.

Simulated scans can be kept in ``--cache`` (pickles, one per scene) so that a second run
only filters. ``--json`` writes every row.
"""

from __future__ import annotations

import argparse
import json
import pickle
from collections import defaultdict
from pathlib import Path
from typing import Any

import numpy as np
from rich.console import Console
from rich.table import Table

from reflectfilter import Config, PreFilter
from reflectfilter.eval.families import (
    family_list,
    observable_objects,
    plane_matches,
    split_seeds,
)
from reflectfilter.prefilter.checks import CHECK_NAMES, check_weights, vote_score
from reflectfilter.profiles import apply_profile
from reflectfilter.sim.families import draw
from reflectfilter.sim.truth import SimulatedScan

#: What the reflection tests report beside their value.
_DETAILS = ("lands", "decided", "n", "median_ratio")


def _simulated(family: str, seed: int, cache: Path | None) -> tuple[str, SimulatedScan]:
    fs = draw(family, seed)
    if cache is None:
        return fs.sensor_name, fs.simulate()
    path = cache / f"{family}-{seed}.pkl"
    if path.exists():
        with path.open("rb") as f:
            name, sim = pickle.load(f)
        return str(name), sim
    sim = fs.simulate()
    cache.mkdir(parents=True, exist_ok=True)
    with path.open("wb") as f:
        pickle.dump((fs.sensor_name, sim), f)
    return fs.sensor_name, sim


def scene_rows(
    family: str, seed: int, base: Config, cache: Path | None = None
) -> list[dict[str, Any]]:
    """One row per found object (and per observable true object nothing was found on)."""
    sensor, sim = _simulated(family, seed, cache)
    cfg = base if sensor == "hokuyo-utm30lx-ew" else apply_profile(base, sensor)
    result = PreFilter(cfg).process(sim.scan)
    seen = set(observable_objects(sim.truth))
    true_objs = [o.to_dict() for o in sim.truth.objects if o.id in seen]
    every = [o.to_dict() for o in sim.truth.objects]
    rows: list[dict[str, Any]] = []
    matched = [False] * len(true_objs)
    for obj in result.objects:
        d = obj.to_dict()
        on = [k for k, t in enumerate(true_objs) if plane_matches(t, d)]
        for k in on:
            matched[k] = True
        on_any = [t for t in every if plane_matches(t, d)]
        truth = true_objs[on[0]]["type"] if on else (on_any[0]["type"] if on_any else "-")
        # How much of what lies behind it the true object made (phantoms, points seen
        # through it): a found object on the reflector's plane may be mostly the wall
        # around it or an opening beside it.
        ids = sim.truth.object_id[obj.behind]
        own = float(np.mean(ids == true_objs[on[0]]["id"])) if on and ids.size else None
        checks = obj.checks
        row: dict[str, Any] = {
            "family": family,
            "seed": seed,
            "sensor": sensor,
            "truth": truth,
            "observable": bool(on),
            "type": obj.type.value,
            "n_surface": int(obj.surface.size),
            "n_behind": int(obj.behind.size),
            "behind_own": own,
            "size": [round(float(obj.rectangle.width), 2), round(float(obj.rectangle.height), 2)],
            "score": vote_score(checks.results(), cfg.checks.vote, check_weights(cfg.checks)),
        }
        for name, check in zip(CHECK_NAMES, checks.results(), strict=True):
            row[name] = {
                "value": check.value,
                "vote": check.vote.value,
                "margin": check.margin,
                **{f: getattr(check, f) for f in _DETAILS if hasattr(check, f)},
            }
        tr = checks.transformation
        row["transformation"].update(
            fitness=tr.fitness,
            converged=tr.converged,
            translation_m=list(tr.translation_m),
            rotation_deg=list(tr.rotation_deg),
        )
        rows.append(row)
    for k, t in enumerate(true_objs):
        if not matched[k]:
            rows.append(
                {
                    "family": family,
                    "seed": seed,
                    "sensor": sensor,
                    "truth": t["type"],
                    "observable": True,
                    "type": "none",
                }
            )
    if not rows:
        rows.append(
            {
                "family": family,
                "seed": seed,
                "sensor": sensor,
                "truth": "-",
                "observable": False,
                "type": "none",
            }
        )
    return rows


def _fmt(v: Any) -> str:
    if v is None:
        return "-"
    if isinstance(v, float):
        return f"{v:.3g}"
    return str(v)


def rows_table(rows: list[dict[str, Any]]) -> Table:
    t = Table(title="Objects and their checks", title_justify="left")
    for col in ("family", "seed", "sensor", "truth", "type", "score", "behind"):
        t.add_column(col)
    for name in CHECK_NAMES:
        t.add_column(name[:14])
    t.add_column("fit / |t|")
    for r in rows:
        cells = [r["family"], str(r["seed"]), r["sensor"][:6], r["truth"], r["type"]]
        cells += [_fmt(r.get("score")), _fmt(r.get("n_behind"))]
        for name in CHECK_NAMES:
            c = r.get(name)
            text = "" if c is None else f"{_fmt(c['value'])} {c['vote'][:1]} {c['margin']:.2f}"
            cells.append(text)
        tr = r.get("transformation")
        cells.append("" if tr is None else f"{tr['fitness']:.2f} {tr['converged']!s:.1}")
        style = None
        if r["observable"] and r["type"] != r["truth"]:
            style = "red"
        t.add_row(*cells, style=style)
    return t


def summary(rows: list[dict[str, Any]]) -> Table:
    """Per family and sensor: scenes right / wrong / nothing found; per check, agreement."""
    scenes: dict[tuple[str, str], dict[int, list[dict[str, Any]]]] = defaultdict(dict)
    for r in rows:
        scenes[(r["family"], r["sensor"])].setdefault(r["seed"], []).append(r)
    t = Table(title="Type per family and sensor (observable true objects)", title_justify="left")
    for col in (
        "family",
        "sensor",
        "scenes",
        "right",
        "wrong type",
        "of which not it",
        "none found",
    ):
        t.add_column(col)
    for name in CHECK_NAMES:
        t.add_column(f"{name[:14]} agrees")
    for (fam, sensor), by_seed in sorted(scenes.items()):
        right = wrong = other = 0
        none = 0
        agree: dict[str, list[int]] = {n: [0, 0] for n in CHECK_NAMES}
        for objs in by_seed.values():
            obs = [o for o in objs if o["observable"]]
            if not obs:
                continue
            found = [o for o in obs if o["type"] != "none"]
            if not found:
                none += 1
            elif all(o["type"] == o["truth"] for o in found):
                right += 1
            else:
                wrong += 1
                # Mistyped objects of which less than half of what lies behind is the true
                # object's: a wall or an opening taken for the reflector, not a wrong vote.
                bad = [o for o in found if o["type"] != o["truth"]]
                other += all((o.get("behind_own") or 0.0) < 0.5 for o in bad)
            for o in found:
                for n in CHECK_NAMES:
                    v = o[n]["vote"]
                    if v != "abstain":
                        agree[n][0] += v == o["truth"]
                        agree[n][1] += 1
        cells = [fam, sensor, str(len(by_seed)), str(right), str(wrong), str(other), str(none)]
        cells += [f"{a}/{n}" for a, n in agree.values()]
        t.add_row(*cells)
    return t


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m benchmarks.object_types", description=__doc__)
    p.add_argument("--family", default="all", help="a family's name or 'all'")
    p.add_argument("--scenes", type=int, default=20, help="scenes a family")
    p.add_argument("--split", default="dev", help="'dev' or 'test' seeds")
    p.add_argument("--config", type=Path, default=None, help="a configuration YAML")
    p.add_argument("--cache", type=Path, default=None, help="keep simulated scans here")
    p.add_argument("--json", type=Path, default=None, help="write every row as JSON")
    p.add_argument("--quiet", action="store_true", help="the summary only")
    a = p.parse_args(argv)
    base = Config.load(a.config) if a.config else Config()
    rows: list[dict[str, Any]] = []
    for fam in family_list(a.family):
        for seed in split_seeds(a.split, a.scenes):
            rows.extend(scene_rows(fam, seed, base, a.cache))
    console = Console(width=200)
    if not a.quiet:
        console.print(rows_table(rows))
    console.print(summary(rows))
    if a.json is not None:
        a.json.write_text(json.dumps(rows, indent=1, default=float), encoding="utf-8")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
