"""`colcon test` runs this suite: colcon.meta hands each package's pytest the root test files of
that package (`colcon test` runs pytest in src/<pkg>, where no tests live).  Every test file is
assigned to exactly one package, so `colcon test` and `make test` run the same tests."""

from __future__ import annotations

import json
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent


def _assigned() -> dict[str, list[str]]:
    meta = json.loads((ROOT / "colcon.meta").read_text())
    out: dict[str, list[str]] = {}
    for pkg, settings in meta["names"].items():
        out[pkg] = [a for a in settings.get("pytest-args", []) if a.endswith(".py")]
    return out


def test_every_test_file_runs_under_colcon_test_once() -> None:
    assigned = _assigned()
    files = [Path(a).name for args in assigned.values() for a in args]
    assert len(files) == len(set(files)), "a test file is assigned to two packages"
    on_disk = sorted(p.name for p in (ROOT / "test").glob("test_*.py"))
    assert sorted(files) == on_disk, ("colcon.meta and test/ differ: add each new test file to the "
                                      "pytest-args of the package it tests")


def test_the_paths_are_relative_to_each_package_directory() -> None:
    for pkg, args in _assigned().items():
        assert (ROOT / "src" / pkg / "package.xml").exists(), pkg
        for a in args:
            assert (ROOT / "src" / pkg / a).resolve().parent == ROOT / "test", (pkg, a)
