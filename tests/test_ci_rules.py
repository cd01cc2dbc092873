"""Under CI nothing may skip for want of what the test command installs (tests/conftest.py)."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

TESTS = """
import sys

import pytest


def test_extra_that_make_test_installs(monkeypatch):
    monkeypatch.setitem(sys.modules, "laspy", None)  # as if it were not installed
    pytest.importorskip("laspy")


def test_extra_that_make_test_does_not_install():
    pytest.importorskip("surely_no_such_module_here")


def test_shared(shared_data):
    pass
"""


def _run(tmp_path: Path, ci: str | None) -> str:
    folder = tmp_path / "project" / "tests"  # ../shared/data beside "project" is absent
    folder.mkdir(parents=True, exist_ok=True)
    shutil.copy(Path(__file__).with_name("conftest.py"), folder / "conftest.py")
    (folder / "test_rules.py").write_text(TESTS, encoding="utf-8")
    env = {k: v for k, v in os.environ.items() if k != "CI"}
    if ci is not None:
        env["CI"] = ci
    done = subprocess.run(
        [sys.executable, "-m", "pytest", "-v", "-p", "no:cacheprovider", str(folder)],
        capture_output=True,
        text=True,
        env=env,
        cwd=folder,
        timeout=120,
    )
    return done.stdout


def _outcomes(out: str) -> dict[str, str]:
    """Outcome of each test from pytest -v lines ``test_rules.py::name OUTCOME``."""
    got = {}
    for line in out.splitlines():
        if line.startswith("test_rules.py::test_"):
            name, outcome = line.split("::test_")[1].split()[:2]
            got[name] = outcome
    return got


@pytest.mark.parametrize("ci", ["true", "1", "TRUE", "yes"])
def test_under_ci_missing_installed_extras_and_data_fail(tmp_path: Path, ci: str) -> None:
    got = _outcomes(_run(tmp_path, ci))
    assert got == {
        "extra_that_make_test_installs": "FAILED",
        "extra_that_make_test_does_not_install": "SKIPPED",
        "shared": "ERROR",
    }, got


@pytest.mark.parametrize("ci", [None, "", "false", "0"])
def test_outside_ci_they_skip(tmp_path: Path, ci: str | None) -> None:
    got = _outcomes(_run(tmp_path, ci))
    assert got == {
        "extra_that_make_test_installs": "SKIPPED",
        "extra_that_make_test_does_not_install": "SKIPPED",
        "shared": "SKIPPED",
    }, got
