"""Hersch-Billard Figs. 7-9 (experiment hb-fig7): the failure-ratio sweep, recomputed
from the stored arrays, and its resumable full-size run."""

from __future__ import annotations

import json

import numpy as np
import pytest

import reachkit.experiments.hersch_billard.hb_fig7  # noqa: F401  (registers hb-fig7)
from reachkit.experiments import ExperimentConfig
from reachkit.experiments.hersch_billard.hb_fig7 import FIG8_NAME, HBFig7

#: The experiment's quick run takes over 15 s on the 2-core CI machine (-m slow).
pytestmark = pytest.mark.slow

ID = "hb-fig7"
INVARIANTS = {
    "failures at gamma = 0 (pure joint control)",
    "finite states",
    "failed trajectories end on an eq. (36) fixed point",
    "failures with decaying gamma <= with constant gamma",
}
SEEDS = {
    "Fig. 7 onset of failures, metres",
    "Fig. 7 onset of failures, centimetres",
    "Fig. 7 onset of failures, metres, base 0.1 / lever lengths",
    "decaying gamma removes the failures",
    "eq. (36) holds with J^T at the failures",
    "Fig. 8: unreached targets around the downward stretched arm",
}


def test_invariants_pass_and_checks_json_has_the_documented_keys(outcome):
    assert outcome.passed, outcome.failed_invariants
    records = json.loads((outcome.folder / "checks.json").read_text())
    kinds = {r["name"]: r["kind"] for r in records}
    assert {n for n, k in kinds.items() if k == "invariant"} == INVARIANTS
    assert {n for n, k in kinds.items() if k == "seed"} == SEEDS
    erratum = [r for r in records if r["name"] == "eq. (36) holds with J^T at the failures"]
    assert "J^T" in erratum[0]["erratum"]
    assert [p.name for p in outcome.figures] == ["fig7.png", "fig8.png", "fig9.png"]


def test_failure_ratios_recomputed_from_the_reached_flags(arrays):
    """failures = count of unreached problems per run; gamma = 0 (pure joint control)
    reaches everything; a reached trajectory took fewer than max_steps steps and a
    failed one all of them; targets lie within the arm's reach l1 + l2 = 0.201 m."""
    reached, steps = arrays["reached"], arrays["steps"]
    n = reached.shape[0]
    np.testing.assert_array_equal(arrays["failures"], (~reached).sum(axis=0))
    np.testing.assert_allclose(arrays["failure_ratio"], (~reached).mean(axis=0))
    assert reached[:, list(arrays["run_variant"]).index("joint")].all()
    max_steps = int(arrays["max_steps"])
    assert np.all(steps[reached] < max_steps) and np.all(steps[~reached] == max_steps)
    assert np.all(np.linalg.norm(arrays["targets"], axis=1) <= 0.201 + 1e-12)
    assert arrays["starts"].shape == (n, 4)
    # the criterion leaves room: max_steps is over 10 lone-VITE settling times
    assert max_steps > 10 * int(arrays["settling_steps"])


def test_fig8_check_measures_where_the_unreached_targets_lie(arrays):
    """With the attractor variant's failures replaced by the targets nearest the
    downward stretched hand (0, 0, -0.201) m, the measured fraction is 1 and the check
    passes; with the farthest ones it is 0 and fails; with none it is NaN."""
    experiment = HBFig7()
    distance = np.linalg.norm(arrays["targets"] - [0.0, 0.0, -0.201], axis=1)
    rows = [row for _, row in experiment._fig8_rows(arrays, experiment.attractor_variant)]
    assert rows  # the quick run holds some of fig8_gammas
    order = np.argsort(distance)
    for chosen, measured in ((order[:5], 1.0), (order[-5:], 0.0), (order[:0], None)):
        reached = arrays["reached"].copy()
        reached[:, rows] = True
        reached[np.ix_(chosen, rows)] = False
        check = experiment._fig8_check(dict(arrays, reached=reached))
        assert check.name == FIG8_NAME
        if measured is None:
            assert np.isnan(check.measured) and not check.passed
        else:
            assert check.measured == measured and check.passed == (measured == 1.0)


def test_runs_cover_every_variant_and_the_decay():
    experiment = HBFig7()
    runs = experiment.runs("default")
    assert runs[0] == ("joint", 0.0, 1.0)
    assert {r[0] for r in runs} == {"joint", "m", "cm", "authors"}
    assert runs[-1] == ("cm", experiment.decay_gamma, experiment.decay)
    assert len([r for r in runs if r[0] == "cm" and r[2] == 1.0]) == 10
    with pytest.raises(ValueError, match="gammas"):
        HBFig7(gammas=(0.0, 0.02)).run(ExperimentConfig(size="quick"))


@pytest.mark.slow
def test_full_run_resumes_with_identical_results(full_run_resumes, tmp_path_factory):
    """A tiny "full" run (32 problems in two chunks) written chunk by chunk; a lost chunk
    is recomputed alone and the result is identical (run_chunks's contract, with the
    problems drawn per chunk from fold_in(key, first index))."""
    experiment = HBFig7(full_problems=32, full_chunk=16, gammas=(0.0, 0.05, 0.1))
    folder = tmp_path_factory.mktemp("reference")
    expected = experiment.run(ExperimentConfig(size="full", out=folder))
    full_run_resumes(experiment, expected, 2)
