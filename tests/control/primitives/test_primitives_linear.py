"""Motion primitives for linear systems (Nori & Frezza section 4): combinators (eqs.
(15), (19), Note 6), superposition (Props. 3-5, eq. (14)), feedback (eqs. (24)-(27),
Note 7) and the planar minimum-jerk set of Table 4."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st

import reachkit  # noqa: F401  (enables float64)
from reachkit.control.optimal.lq import FixedFinalStateLQ, integrator_chain, minimum_energy
from reachkit.control.primitives.primitive_set import (
    TABLE4_CONVERGENCE_POINTS,
    TABLE4_GAIN,
    ConstantGain,
    PrimitiveSet,
    TerminalGain,
    table4_primitives,
)
from reachkit.sim import reference_solution

T = 1.0
A2, B2 = integrator_chain(2, 2)  # planar double integrator, n = 4, m = 2


@pytest.fixture(scope="session")
def rollout(fast_jit):
    """`rollout(primitive_set, z_start, z0, target, d)`: z(T) of z' = A z + B (v + d),
    v = sum_k lambda_k phi^k(z0, z, t), by the adaptive reference (diffrax Dopri8 to
    1e-12 per step: below 1e-10 at T, 5e-15 measured). The primitives see the nominal
    start z0; the plant starts at z_start. Compiled once per set structure."""
    return fast_jit(_rollout)


def _rollout(primitive_set, z_start, z0, target, disturbance):
    problem = primitive_set.problem

    def f(z, t):
        v = primitive_set.control(z0, z, t, target)
        return problem.A @ z + problem.B @ (v + disturbance)

    return reference_solution(f, z_start, problem.T)


@pytest.fixture(scope="module")
def lq_set():
    """Five LQ primitives (Q = I, R = I) with random convergence points in R^4."""
    rng = np.random.default_rng(0)
    problem = FixedFinalStateLQ(A2, B2, np.eye(4), np.eye(2), T)
    return PrimitiveSet(problem, rng.normal(size=(5, 4)))


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(extra=st.integers(0, 2), seed=st.integers(0, 2**32 - 1))
def test_combinators_sum_to_one_and_solve_eq15(extra, seed):
    rng = np.random.default_rng(seed)
    points = rng.normal(size=(3 + extra, 2))
    Lam = np.vstack([points.T, np.ones(3 + extra)])
    assume(np.linalg.svd(Lam, compute_uv=False)[-1] > 1e-3)
    primitive_set = PrimitiveSet(minimum_energy(*integrator_chain(2, 1), T), points)
    target = rng.normal(size=2)
    lam = np.asarray(primitive_set.combinators(target))
    assert abs(lam.sum() - 1) < 1e-10, f"combinators {lam} sum to {lam.sum()}"
    assert np.abs(points.T @ lam - target).max() < 1e-10
    minimum_norm = np.linalg.lstsq(Lam, np.append(target, 1.0), rcond=None)[0]
    assert np.abs(lam - minimum_norm).max() < 1e-10, "not the minimum-norm solution"


def test_superposition_reaches_target_from_random_starts(lq_set, rollout, close):
    rng = np.random.default_rng(1)
    for _ in range(3):
        z0, target = rng.normal(size=4), rng.normal(size=4)
        end = rollout(lq_set, z0, z0, target, jnp.zeros(2))
        close("z(T) under sum_k lambda_k zeta^k", end, target, rtol=1e-10)
        close("z_d(T), eq. (25)", lq_set.trajectory(z0, T, target), target, rtol=1e-10)
    # eq. (14): the superposed trajectory is the combination of the primitives' ones
    lam = lq_set.combinators(target)
    nominal = jnp.stack(
        [lq_set.problem.nominal_state(z0, zf, 0.4) for zf in lq_set.convergence_points]
    )
    close("eq. (14)", lq_set.trajectory(z0, 0.4, target), lam @ nominal, rtol=1e-10)


def test_each_primitive_reaches_its_convergence_point(lq_set, close):
    z0 = np.array([0.3, -0.2, 0.5, 0.1])
    for k, zf in enumerate(np.asarray(lq_set.convergence_points)):
        close(f"z_d^{k}(T)", lq_set.nominal(z0, T)[k], zf, rtol=1e-10)
        close(f"lambda(zf^{k}), eq. (19)", lq_set.combinators(zf), np.eye(5)[k], rtol=1e-10)


def test_free_term_that_drives_zero_to_zero_keeps_convergence(rollout, close):
    """eq. (11): w = (LQ - minimum-energy control) between the same states drives 0 to 0."""
    lq = FixedFinalStateLQ(A2, B2, np.eye(4), np.eye(2), T)
    energy = minimum_energy(A2, B2, T)
    c = jnp.array([0.4, 0.1, -0.3, 0.2])

    def free_term(z0, t):
        w = lq.control(z0, c, t) - energy.control(z0, c, t)
        return w, lq.nominal_state(z0, c, t) - energy.nominal_state(z0, c, t)

    points = np.random.default_rng(2).normal(size=(5, 4))
    with_w = PrimitiveSet(energy, points, free_term=free_term)
    z0, target = np.array([1.0, -1.0, 0.0, 0.5]), np.array([0.2, 0.3, -0.1, 0.0])
    without_w = PrimitiveSet(energy, points)
    assert np.abs(with_w.feedforward(z0, 0.3) - without_w.feedforward(z0, 0.3)).max() > 1e-3
    end = rollout(with_w, z0, z0, target, jnp.zeros(2))
    close("z(T) with a free term", end, target, rtol=1e-10)


def test_table4_combinators_are_eq42(close):
    primitive_set = table4_primitives(T)
    assert primitive_set.convergence_points.tolist() == TABLE4_CONVERGENCE_POINTS.tolist()
    y_f = np.array([0.3, 0.45])
    Lam = np.array([[1.0, 0.0, 1.0], [0.0, 1.0, 1.0], [1.0, 1.0, 1.0]])
    close("lambda(y_f)", primitive_set.combinators(y_f), np.linalg.solve(Lam, np.append(y_f, 1)))
    close("G", primitive_set.feedback.G, TABLE4_GAIN, rtol=0)


@pytest.mark.slow
def test_feedback_corrects_perturbed_start_and_disturbance(rollout):
    """Eqs. (24)-(26): Table 4's constant G, and Note 7's time-varying gain more so,
    bring the error at T below that of the feedforward primitives alone."""
    feedforward = table4_primitives(T, feedback=ConstantGain(jnp.zeros((2, 4))))
    constant = table4_primitives(T)
    terminal = table4_primitives(T, feedback=TerminalGain(minimum_energy(A2, B2, T)))
    z0, y_f = jnp.array([0.1, 0.2, 0.0, 0.0]), jnp.array([0.4, 0.5])
    goal = jnp.append(y_f, jnp.zeros(2))
    cases = {
        "perturbed start": (z0 + jnp.array([0.05, -0.04, 0.1, 0.0]), jnp.zeros(2)),
        "constant disturbance": (z0, jnp.array([0.5, -0.3])),
    }
    for name, (z_start, d) in cases.items():
        errors = [
            float(jnp.linalg.norm(rollout(s, z_start, z0, y_f, d) - goal))
            for s in (feedforward, constant, terminal)
        ]
        assert errors[0] > 1e-2, f"{name}: the test perturbation is too small ({errors})"
        assert errors[1] < 0.7 * errors[0], f"{name}: constant G does not help ({errors})"
        assert errors[2] < min(0.05 * errors[0], 0.3 * errors[1]), f"{name}: Note 7 ({errors})"


def test_nonnegative_combinators_inside_the_hull(lq_set):
    rng = np.random.default_rng(4)
    points = np.asarray(lq_set.convergence_points)
    weights = rng.dirichlet(np.ones(5))
    target = weights @ points
    lam = lq_set.nonnegative_combinators(target)
    assert np.all(lam >= 0), lam
    assert abs(lam.sum() - 1) < 1e-9
    assert np.abs(lam @ points - target).max() < 1e-9


def test_nonnegative_combinators_outside_the_hull_raise():
    primitive_set = table4_primitives(T)
    with pytest.raises(ValueError, match="outside the convex hull"):
        primitive_set.nonnegative_combinators([2.0, 2.0])
    assert np.all(primitive_set.nonnegative_combinators([0.6, 0.7]) >= 0)


def test_affinely_dependent_points_violate_eq17():
    problem = minimum_energy(*integrator_chain(2, 1), T)
    with pytest.raises(ValueError, match=r"solvability condition \(17\)"):
        PrimitiveSet(problem, [[0.0, 0.0], [1.0, 1.0], [2.0, 2.0]])


def test_fewer_than_n_plus_one_points_are_rank_deficient():
    problem = minimum_energy(A2, B2, T)
    with pytest.raises(ValueError, match="rank-deficient"):
        PrimitiveSet(problem, np.eye(4))


def test_wrong_shapes_raise():
    problem = minimum_energy(A2, B2, T)
    with pytest.raises(ValueError, match="convergence_points"):
        PrimitiveSet(problem, np.zeros((5, 3)))
    with pytest.raises(ValueError, match="feedback"):
        PrimitiveSet(problem, np.random.default_rng(0).normal(size=(5, 4)), feedback=np.eye(4))


def test_control_jit_vmap_without_nans(lq_set):
    z0 = jnp.ones((3, 4))
    v = jax.jit(jax.vmap(lambda z: lq_set.control(z, z, 0.5, jnp.zeros(4))))(z0)
    assert v.shape == (3, 2) and np.all(np.isfinite(v))
