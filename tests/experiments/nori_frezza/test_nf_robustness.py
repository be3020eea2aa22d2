"""nf-robustness: feedback on the nominal trajectory (Nori-Frezza 4.2, Note 7) under noise,
a force pulse and a mass mismatch.

The pieces are the library's, tested there against closed forms: the zero-order-hold
error map and the error dynamics (27) in tests/control/primitives/test_error_dynamics.py,
Note 7's gain in tests/control/primitives/test_table4_variants.py, the scaled chain in
tests/plants/test_mismatch.py. Here: the experiment's parameters, and its quick run
(about a minute of compiling).
"""

from __future__ import annotations

import json

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import reachkit.experiments.nori_frezza.nf_robustness  # noqa: F401  (registers nf-robustness)
from reachkit import plants
from reachkit.control.primitives.error_dynamics import terminal_error
from reachkit.experiments.nori_frezza.nf_robustness import CONDITIONS, VARIANTS, NFRobustness

ID = "nf-robustness"
T, DT = 0.5, 1e-3
CHECK_KINDS = {
    "nominal: feedforward only reaches [mm]": "invariant",
    "nominal: Table 4 constant G reaches [mm]": "invariant",
    "nominal: Note 7 time-varying G(t) reaches [mm]": "invariant",
    **{
        f"{c}: {v} beats feedforward": "invariant"
        for c in ("control noise", "force pulse", "mass mismatch")
        for v in ("Table 4 constant G", "Note 7 time-varying G(t)")
    },
    "control noise: time-varying gain reaches [mm]": "invariant",
    "force pulse: time-varying gain reaches [mm]": "invariant",
    "mass mismatch: time-varying gain reaches [mm]": "invariant",
    "pulse: eq. (27) predicts the feedforward only deviation": "invariant",
    "pulse: eq. (27) predicts the Table 4 constant G deviation": "invariant",
    "time-varying gain stable at dt": "invariant",
    "finite states": "invariant",
    "4.2: feedforward primitives are not robust": "seed",
    "section 8: Table 4's constant G makes the primitives robust": "seed",
    "Note 7: a time-varying gain annihilates the error at T": "seed",
    "Note 7: a time-varying gain is preferable to Table 4's constant G": "seed",
}


@pytest.fixture(scope="module")
def arm():
    return plants.get("nori_frezza_arm")


# ------------------------------------------------------------ the experiment's parameters


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"dt": 0.0}, "dt must be"),
        ({"noise": 0.0}, "noise must be"),
        ({"noise_keys": 0}, "noise_keys must be"),
        ({"pulse_center": 1.5}, "pulse_center"),
        ({"pulse_duration": 0.4, "pulse_center": 0.2}, "does not fit"),
        ({"mass_scale": -1.0}, "mass_scale must be"),
        ({"pulse_force": (0.0, 0.0)}, "pulse_force must be"),
        ({"pulse_force": (1.0, 2.0, 3.0)}, "pulse_force must be"),
    ],
)
def test_experiment_refuses_bad_parameters(kwargs, message):
    with pytest.raises(ValueError, match=message):
        NFRobustness(**kwargs)


#: The quick run of nf-robustness compiles 3 variants x 2 rollouts (over a minute on 2
#: cores, the largest item of the default test run): the tests of its result are in the
#: slow set. Its library parts (eq. (27) error dynamics, the terminal gain, the pulse)
#: have their own fast tests, and `reachkit reproduce` runs it with its checks gating.
SLOW_RUN = pytest.mark.slow


def test_the_pulse_lies_on_the_step_grid_around_T_over_3():
    experiment = NFRobustness()
    pulse = experiment.pulse()
    times = DT * jnp.arange(500)
    active = np.flatnonzero(np.any(np.asarray(jax.vmap(pulse.at)(times)) != 0, axis=-1))
    assert len(active) == 50
    assert abs(DT * (active[0] + active[-1] + 1) / 2 - T / 3) <= DT
    np.testing.assert_allclose(pulse.start / DT, round(pulse.start / DT), atol=1e-9)


# ------------------------------------------------------------ the experiment


@SLOW_RUN
def test_invariants_pass_and_checks_json_has_the_documented_names_and_kinds(outcome):
    assert outcome.passed, outcome.failed_invariants
    records = json.loads((outcome.folder / "checks.json").read_text())
    assert {r["name"]: r["kind"] for r in records} == CHECK_KINDS
    assert all(r["passed"] for r in records if r["kind"] == "invariant")
    assert [p.name for p in outcome.figures] == ["robustness.png"]
    assert outcome.figures[0].stat().st_size > 50_000


@SLOW_RUN
def test_endpoint_errors_are_the_distances_to_the_targets(arrays):
    for variant in VARIANTS:
        for condition in CONDITIONS:
            goals = arrays["noise_targets" if condition == "noise" else "targets"]
            final = arrays[f"{variant}/{condition}/outputs"][:, -1]
            np.testing.assert_allclose(
                arrays[f"{variant}/{condition}/endpoint_error"],
                np.linalg.norm(final - goals, axis=-1),
            )


@SLOW_RUN
def test_mismatch_deviation_follows_the_error_dynamics_with_the_mismatch_disturbance(arrays, arm):
    # Independent of the pulse check: d_k = (1 - 1/s) J M^-1 u_k from the mismatch run's
    # own states and torques drives eq. (27); its eta(T) must be the simulated deviation
    # from the nominal run, for G = 0 and for Table 4's G.
    from reachkit.control.primitives.primitive_set import TABLE4_GAIN

    s = float(arrays["mass_scale"])

    @jax.jit
    def disturbance(x, u):
        q = x[:2]
        return (1 - 1 / s) * arm.output_jacobian(q) @ jnp.linalg.solve(arm.mass_matrix(q), u)

    for variant, G in (("feedforward", np.zeros((2, 4))), ("constant_gain", TABLE4_GAIN)):
        states = arrays[f"{variant}/mismatch/states"][:, :-1]
        controls = arrays[f"{variant}/mismatch/controls"]
        measured = (
            arrays[f"{variant}/mismatch/outputs"][:, -1]
            - arrays[f"{variant}/nominal/outputs"][:, -1]
        )

        for k in range(len(states)):
            d = jax.vmap(disturbance)(jnp.asarray(states[k]), jnp.asarray(controls[k]))
            predicted = np.asarray(terminal_error(G, d, DT))[:2]
            # d is held over each 1 ms step: first order in dt, about 1e-3 relative.
            miss = np.linalg.norm(predicted - measured[k])
            assert miss < 5e-3 * np.linalg.norm(measured[k]), (variant, k, miss)
    # The mismatch moves the feedforward endpoint by far more than the hold error does.
    ratio = (
        arrays["feedforward/mismatch/endpoint_error"] / arrays["feedforward/nominal/endpoint_error"]
    )
    assert ratio.min() > 100


@SLOW_RUN
def test_table_lists_every_condition_for_every_variant(outcome, arrays):
    table = NFRobustness().tables(arrays)["endpoint error at T"]
    assert len(table["variant"]) == len(VARIANTS)
    assert len(table) == 1 + 2 * len(CONDITIONS)
    for column in table.values():
        assert len(column) == len(VARIANTS)


@pytest.mark.slow  # tens of seconds; the chunking itself is nf-growth's fast test
def test_a_full_run_is_resumable_and_equals_the_in_memory_run(arrays, full_run_resumes):
    # The quick run's 4 targets and 4 noise keys as a full run, one variant per chunk:
    # chunked on disk, it must equal the quick run in memory.
    experiment = NFRobustness(n_targets=4, full_keys=4)
    full_run_resumes(experiment, arrays, n_chunks=len(VARIANTS))
