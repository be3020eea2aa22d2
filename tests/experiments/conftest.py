"""Shared fixtures of the experiment tests: a test module names its experiment by a
module-level ``ID``; `outcome` runs it once (quick) into a temporary folder and
`arrays` loads its arrays.npz."""

from __future__ import annotations

import io

import numpy as np
import pytest
from rich.console import Console


@pytest.fixture(scope="module")
def outcome(request, tmp_path_factory):
    from reachkit.report import run_experiment

    console = Console(file=io.StringIO(), width=150)
    folder = tmp_path_factory.mktemp("results")
    return run_experiment(request.module.ID, folder, quick=True, console=console)


@pytest.fixture(scope="module")
def arrays(outcome):
    with np.load(outcome.arrays) as stored:
        return dict(stored)
