"""Shared fixtures. Tests that need ../shared/data skip without it, but fail under CI.

Under CI (the ``CI`` variable set to a true value: ``true``, ``1``, ``yes``, ...; ``.ci/run``
exports it) nothing the test command installs may be missing: the shared data fails when
absent, and so does ``pytest.importorskip`` of a module that ``make test`` installs (the
``dev`` extra and what it pulls in). An extra that it does not install still skips.
"""

from __future__ import annotations

import importlib.metadata
import os
import re
from pathlib import Path
from typing import Any

import pytest

SHARED_DATA = Path(__file__).resolve().parents[1].parent / "shared" / "data"
_FALSE = frozenset({"", "0", "false", "no", "off", "n", "f"})


def under_ci() -> bool:
    """True when ``CI`` is set to a true value (CI services export ``true`` or ``1``)."""
    return os.environ.get("CI", "").strip().lower() not in _FALSE


def _installed_by_make_test() -> set[str]:
    """Import names of the distributions ``pip install -e '.[dev]'`` installs."""
    try:
        lines = importlib.metadata.requires("reflectfilter") or []
    except importlib.metadata.PackageNotFoundError:
        return set()
    by_extra: dict[str, list[str]] = {}
    for line in lines:
        spec, _, marker = line.partition(";")
        found = re.search(r"extra\s*==\s*['\"]([^'\"]+)['\"]", marker)
        by_extra.setdefault(found.group(1) if found else "", []).append(spec.strip())
    names: set[str] = set()
    todo, seen = ["", "dev"], set()
    while todo:
        extra = todo.pop()
        if extra in seen:
            continue
        seen.add(extra)
        for spec in by_extra.get(extra, []):
            name = re.match(r"[A-Za-z0-9_.\-]+", spec)
            if name is None:
                continue
            if name.group(0) == "reflectfilter":
                nested = re.search(r"\[([^\]]*)\]", spec)
                todo.extend(e.strip() for e in (nested.group(1) if nested else "").split(","))
            else:
                names.add(name.group(0).lower().replace("-", "_").replace(".", "_"))
    return names


_REQUIRED_UNDER_CI = _installed_by_make_test()
_importorskip = pytest.importorskip


def _importorskip_unless_ci(modname: str, *args: Any, **kwargs: Any) -> Any:
    """``pytest.importorskip``, but a module ``make test`` installs fails under CI."""
    try:
        return _importorskip(modname, *args, **kwargs)
    except pytest.skip.Exception:
        if under_ci() and modname.split(".")[0].lower() in _REQUIRED_UNDER_CI:
            pytest.fail(
                f"CI is set but '{modname}' is missing; `make test` installs it "
                "(pip install -e '.[dev]')",
                pytrace=False,
            )
        raise


# Test modules call pytest.importorskip at import or at run time, both after this file.
pytest.importorskip = _importorskip_unless_ci


@pytest.fixture(scope="session")
def shared_data() -> Path:
    """The shared real data folder (``../shared/data`` beside the project)."""
    if not SHARED_DATA.is_dir():
        if under_ci():
            pytest.fail(f"CI is set but the shared data folder {SHARED_DATA} is missing")
        pytest.skip(f"shared data folder {SHARED_DATA} is absent (it lives beside the project)")
    return SHARED_DATA
