"""Packaging: one version, no generic top-level modules, supported dependency ranges."""

from __future__ import annotations

import importlib.metadata
import importlib.util
import tomllib
from pathlib import Path

import pytest

import reachkit

PYPROJECT = Path(__file__).resolve().parents[1] / "pyproject.toml"


def test_the_version_has_one_source():
    """pyproject.toml reads the version from reachkit._version; the installed
    metadata and reachkit.__version__ agree."""
    project = tomllib.loads(PYPROJECT.read_text())
    assert "version" not in project["project"] and "version" in project["project"]["dynamic"]
    attr = project["tool"]["setuptools"]["dynamic"]["version"]["attr"]
    assert attr == "reachkit._version.__version__"
    assert importlib.metadata.version("reachkit") == reachkit.__version__


@pytest.mark.parametrize("name", ["benchmarks", "rollouts"])
def test_no_generic_top_level_module_is_importable(name):
    assert importlib.util.find_spec(name) is None


def test_the_benchmarks_are_part_of_the_package():
    from reachkit.benchmarks import runner

    assert callable(runner.main)


def test_every_dependency_declares_a_range():
    """A lower bound on every dependency, an upper bound where a release can break
    the API (all but the test tools' linter); no exact pins."""
    project = tomllib.loads(PYPROJECT.read_text())["project"]
    requirements = project["dependencies"] + project["optional-dependencies"]["test"]
    for requirement in requirements:
        assert "==" not in requirement, requirement
        assert ">=" in requirement, requirement
        if not requirement.startswith("ruff"):
            assert "<" in requirement, requirement
