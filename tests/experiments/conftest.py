"""Shared fixtures of the experiment tests: a test module names its experiment by a
module-level ``ID``; `outcome` runs it once (quick) into a temporary folder and
`arrays` loads its arrays.npz.

`outcome` also requires of every experiment what resuming a run needs: its checks
recomputed from the arrays.npz it wrote equal its checks.json (`load_outcome`), so
`reachkit reproduce` can reuse a finished run.
"""

from __future__ import annotations

import numpy as np
import pytest


@pytest.fixture(scope="module")
def outcome(request, tmp_path_factory):
    from reachkit.report import load_outcome, run_experiment

    experiment_id = request.module.ID
    folder = tmp_path_factory.mktemp("results")
    outcome = run_experiment(experiment_id, folder, size="quick")
    if outcome.error is not None:  # contained by the runner; a test must see it
        pytest.fail(f"{experiment_id} raised:\n{outcome.error}", pytrace=False)
    if outcome.plot_error is None and load_outcome(experiment_id, folder, "quick") is None:
        pytest.fail(
            f"{experiment_id}: its checks recomputed from arrays.npz differ from checks.json "
            "(or a file is missing), so reproduce could never reuse its run",
            pytrace=False,
        )
    return outcome


@pytest.fixture(scope="module")
def arrays(outcome):
    with np.load(outcome.arrays) as stored:
        return dict(stored)


def _assert_same_arrays(result, expected) -> None:
    assert set(result) == set(expected)
    for key, value in expected.items():
        np.testing.assert_array_equal(np.asarray(result[key]), value, err_msg=key)


@pytest.fixture
def full_run_resumes(tmp_path):
    """check(experiment, expected, n_chunks): a full run of `experiment` into a temporary
    folder writes `n_chunks` resumable chunks and equals `expected` (arrays) bit for bit;
    after the loss of its second chunk a rerun recomputes that chunk alone (the others'
    files untouched) and equals `expected` again."""
    from reachkit.experiments import ExperimentConfig

    def check(experiment, expected, n_chunks: int) -> None:
        config = ExperimentConfig(size="full", out=tmp_path)
        _assert_same_arrays(experiment.run(config), expected)
        chunks = sorted(config.chunks.glob("chunk_*.npz"))
        assert len(chunks) == n_chunks
        lost = chunks.pop(1)
        stamps = {chunk: chunk.stat().st_mtime_ns for chunk in chunks}
        lost.unlink()
        _assert_same_arrays(experiment.run(config), expected)
        assert lost.exists()
        assert {chunk: chunk.stat().st_mtime_ns for chunk in chunks} == stamps

    return check
