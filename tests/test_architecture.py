"""Import directions (docs/architecture.md), lint and types, checked on every test run."""

from __future__ import annotations

import ast
import importlib.util
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("calibration", "controller", "hw", "sim", "trex")
# What each package must never import (docs/architecture.md draws the arrows).
FORBIDDEN = {
    "controller": {"sim", "hw", "calibration", "trex", "mujoco", "dynamixel_sdk", "serial"},
    "sim": {"hw", "calibration", "trex", "dynamixel_sdk", "serial"},
    "hw": {"sim", "calibration", "trex", "mujoco"},
    "calibration": {"sim", "hw", "trex", "mujoco", "dynamixel_sdk", "serial"},
    "trex": set(),
}
TYPED = ("controller", "calibration", "trex")  # the type checker's floor (pyproject.toml)


def imported_roots(path: Path) -> set[str]:
    tree = ast.parse(path.read_text())
    roots = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            roots |= {a.name.split(".")[0] for a in node.names}
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            roots.add(node.module.split(".")[0])
    return roots


@pytest.mark.parametrize("package", sorted(FORBIDDEN))
def test_import_direction(package):
    bad = {}
    for path in (ROOT / package).rglob("*.py"):
        hits = imported_roots(path) & FORBIDDEN[package]
        if hits:
            bad[str(path.relative_to(ROOT))] = sorted(hits)
    assert not bad, f"{package} must not import {sorted(FORBIDDEN[package])}: {bad}"


def test_no_imports_by_name_below_trex():
    """importlib would slip past the ast check above; below the composition root, nothing
    imports a module by a string."""
    for package in ("calibration", "controller", "hw", "sim"):
        for path in (ROOT / package).rglob("*.py"):
            text = path.read_text()
            assert "import_module" not in text and "__import__" not in text, path


def test_five_top_level_packages():
    import tomllib

    pyproject = tomllib.loads((ROOT / "pyproject.toml").read_text())
    include = pyproject["tool"]["setuptools"]["packages"]["find"]["include"]
    assert sorted(i.rstrip("*") for i in include) == list(PACKAGES)
    assert pyproject["project"]["scripts"]["trex"] == "trex.cli:main"


def test_library_exports_the_commands():
    import trex

    for name in ("evolve", "replay", "deploy", "parity", "emulate", "read_genome"):
        assert name in trex.__all__ and callable(getattr(trex, name)), name


@pytest.mark.skipif(importlib.util.find_spec("ruff") is None, reason="ruff is in the test extra")
def test_ruff_clean():
    r = subprocess.run([sys.executable, "-m", "ruff", "check", str(ROOT)],
                       capture_output=True, text=True)
    assert r.returncode == 0, r.stdout + r.stderr


@pytest.mark.skipif(importlib.util.find_spec("mypy") is None, reason="mypy is in the test extra")
def test_types_clean():
    r = subprocess.run([sys.executable, "-m", "mypy", *TYPED], capture_output=True, text=True,
                       cwd=ROOT)
    assert r.returncode == 0, r.stdout[-4000:] + r.stderr
