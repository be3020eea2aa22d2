"""Appendices A and B of Nori & Frezza (2005), eqs. (46)-(51).

Appendix A: on a non-redundant chain the end-effector force fields of the primitives,
F^k = J^-T Phi^k (eq. (46)), superpose under the combinators: the field of the
combined controller is sum_k lambda_k F^k, provided sum_k lambda_k = 1.

Appendix B: n open-loop controls u^k, each driving 0 to a basis vector b^k = e_k
(eq. (47)), reach any z_f from any z0 (Prop. 10, eqs. (48)-(50)), but their
combinators depend on z0 (eq. (51)), so they are not motion primitives; the n + 1
primitives of a `PrimitiveSet` reach z_f with combinators lambda(z_f) alone.

Propagation in Appendix B is exact: the minimum-energy controls (eq. (11)) are the
outputs of the autonomous exosystem w' = -A^T w, v = B^T w, so z(T) is read off the
matrix exponential of the augmented system [[A, B B^T], [0, -A^T]]
(`scipy.linalg.expm`, in numpy so that nothing compiles). The library's controls
(`gains`, `PrimitiveSet.control` / `feedforward`) are checked equal to the exosystem
input on a time grid, and the adaptive reference (`reachkit.sim.reference_solution`,
diffrax Dopri8 to 1e-12 per step, jitted) of those library controls cross-checks every
end state to 1e-10 (its global error over these short linear reaches; 6e-13 measured).
Appendix A needs no propagation: it compares force fields pointwise on a grid of states
and times.
"""

import functools

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest
from scipy.linalg import expm as scipy_expm

import reachkit  # noqa: F401  (enables float64)
from reachkit import plants
from reachkit.control.baselines.feedback_linearization import state_linearizing_torque
from reachkit.control.optimal.lq import controllability_gramian, integrator_chain, minimum_energy
from reachkit.control.primitives.primitive_set import PrimitiveSet
from reachkit.sim import reference_solution

T = 0.8


def fast_jit(fn):
    """`fn` jitted over the arrays and floats of its (pytree) arguments, the rest static,
    with XLA's backend optimisation off (compiling dominates these tests; see
    `jit_chain_function` in tests/conftest.py)."""

    @functools.partial(
        jax.jit, static_argnums=0, compiler_options={"xla_backend_optimization_level": 0}
    )
    def run(static, arrays):
        return fn(*eqx.combine(arrays, static))

    @functools.wraps(fn)
    def call(*args):
        arrays, static = eqx.partition(args, lambda a: eqx.is_array(a) or isinstance(a, float))
        return run(static, arrays)

    return call


# --------------------------------------------------------------------- helpers
def exosystem_final_state(A, B, z0, w0):
    """z(T) of z' = A z + B v, v(t) = B^T w(t), w' = -A^T w, z(0) = z0, w(0) = w0,
    exactly: z(T) = [I 0] expm([[A, B B^T], [0, -A^T]] T) [z0; w0] (scipy's expm, in
    numpy: nothing to compile). Batched over the leading axis of z0 and w0."""
    A, B = np.asarray(A), np.asarray(B)
    n = A.shape[0]
    augmented = np.block([[A, B @ B.T], [np.zeros((n, n)), -A.T]])
    flow = scipy_expm(augmented * T)[:n]
    return np.concatenate(np.broadcast_arrays(z0, w0), -1) @ flow.T


def exosystem_input(A, B, w0, t):
    """v(t) = B^T e^{-A^T t} w0, the input the exosystem above feeds the plant."""
    A, B = np.asarray(A), np.asarray(B)
    return np.asarray(w0) @ (B.T @ scipy_expm(-A.T * float(t))).T


def minimum_energy_seed(A, B, displacement):
    """w0 = e^{A^T T} W_T^-1 d: then v(t) = B^T e^{A^T (T - t)} W_T^-1 d (eq. (11)),
    the minimum-energy control that adds d to the free response e^{A T} z0. Batched
    over the leading axis of d; W_T from `controllability_gramian`."""
    W = np.asarray(controllability_gramian(A, B, T))
    return np.linalg.solve(W, np.asarray(displacement).T).T @ scipy_expm(np.asarray(A) * T)


def free_response(A, z0):
    """e^{A T} z0, batched over the leading axis of z0."""
    return np.asarray(z0) @ scipy_expm(np.asarray(A) * T).T


class BasisCombination(eqx.Module):
    """The open-loop input sum_k lambda_k u^k(t) = H2(t) B_basis lambda, u^k = H2 b^k."""

    problem: eqx.Module
    displacement: jax.Array

    def __call__(self, z, t):
        return self.problem.gains(t)[1] @ self.displacement


class CombinedPrimitives(eqx.Module):
    """The primitive set's control sum_k lambda_k(target) phi^k(z0, z, t), eq. (9)."""

    primitive_set: PrimitiveSet
    z0: jax.Array
    target: jax.Array

    def __call__(self, z, t):
        return self.primitive_set.control(self.z0, z, t, self.target)


@fast_jit
def reference_final_state(A, B, control, z0):
    """z(T) of z' = A z + B control(z, t) by the adaptive reference."""

    def f(z, t):
        return A @ z + B @ control(z, t)

    return reference_solution(f, z0, T)


def joint_space_primitives(nq, base, gain=None):
    """n + 1 = 2 nq + 1 minimum-energy primitives of the joint double integrator
    qdd = v (eq. (29)): convergence points base and base + 0.4 e_k (affinely
    independent, condition (17))."""
    A, B = integrator_chain(2, nq)
    points = np.vstack([base + 0.4 * np.eye(2 * nq), base])
    return PrimitiveSet(minimum_energy(A, B, T), points, feedback=gain)


# ------------------------------------------------------------- Appendix A
@fast_jit
def force_fields(chain, primitive_set, z0, states, times, lam):
    """On every (state, time): the field F of the combined controller, sum lambda_k F^k
    and the bias field J^-T (C qd + N), each (states, times, p).

    Phi^k = M phi^k + C qd + N (eq. (28) applied to each primitive phi^k of eq. (26)),
    F^k = J^-T Phi^k (eq. (46)); the combined controller applies eq. (28) once to
    v = sum_k lambda_k phi^k.
    """
    nq = chain.nq

    def at(x, t):
        q, qd = x[:nq], x[nq:]
        phi = primitive_set.primitives(z0, x, t)  # (K, m)
        Phi = jax.vmap(lambda v: state_linearizing_torque(chain, x, v))(phi)
        JT = chain.output_jacobian(q).T
        F_k = jnp.linalg.solve(JT, Phi.T).T  # (K, p)
        F = jnp.linalg.solve(JT, state_linearizing_torque(chain, x, lam @ phi))
        return F, lam @ F_k, jnp.linalg.solve(JT, chain.bias(q, qd))

    return jax.vmap(lambda x: jax.vmap(lambda t: at(x, t))(times))(states)


def state_grid(q1, q2, velocities):
    """States [q, qd] on the product of the joint-angle grids and the velocities."""
    return jnp.array([[a, b, *qd] for a in q1 for b in q2 for qd in velocities])


@pytest.fixture(scope="module")
def arm_case():
    """The Nori-Frezza arm (Table 1; no gravity, no friction, so N = 0) with five
    joint-space primitives (n = 4) under a constant PD feedback gain, and a grid of
    states away from the elbow singularity (sin q2 != 0): a third with qd = 0 (the
    isometric condition x0 = [q0, 0] of eq. (46)), the rest with qd != 0."""
    chain = plants.get("nori_frezza_arm")
    gain = np.hstack([-20.0 * np.eye(2), -8.0 * np.eye(2)])
    primitive_set = joint_space_primitives(2, np.array([0.6, 1.2, 0.0, 0.0]), gain)
    velocities = [(0.0, 0.0), (1.5, -2.0), (-1.0, 0.7)]
    states = state_grid(np.linspace(-0.5, 1.5, 4), np.linspace(0.4, 2.4, 4), velocities)
    resting = np.all(np.asarray(states[:, 2:]) == 0.0, axis=1)
    return chain, primitive_set, states, resting


def _combinator_sets(primitive_set, rng):
    """Combinators summing to one: those of eq. (19) for two targets and a random
    affine combination with negative entries. The same, rescaled so that they sum to
    1.5, 0 and -1, do not."""
    K, n = primitive_set.convergence_points.shape
    targets = [np.array([0.8, 1.0, 0.3, -0.2]), np.array([0.2, 1.7, -0.5, 0.4])]
    lam = [np.asarray(primitive_set.combinators(jnp.asarray(y))) for y in targets]
    raw = rng.normal(size=K)
    lam.append(raw / raw.sum())
    off = [1.5 * lam[0], lam[0] - lam[1], -lam[2]]
    return lam, off


@fast_jit
def _bias_and_coriolis(chain, states):
    """(Chain.bias, C(q, qd) qd, g(q) + F qd) at each state [q, qd]."""
    nq = chain.nq

    def at(x):
        q, qd = x[:nq], x[nq:]
        return (
            chain.bias(q, qd),
            chain.coriolis_matrix(q, qd) @ qd,
            chain.gravity(q) + chain.friction * qd,
        )

    return jax.vmap(at)(states)


def test_bias_is_coriolis_plus_N(arm_case):
    """C qd + N of eq. (28) is `Chain.bias`; on this arm N = 0, so it is C(q, qd) qd."""
    chain, _, states, _ = arm_case
    bias, coriolis, N = _bias_and_coriolis(chain, states)
    np.testing.assert_array_equal(N, 0.0)
    np.testing.assert_allclose(bias, coriolis, rtol=0, atol=1e-12)


def test_force_fields_superpose_when_combinators_sum_to_one(arm_case):
    """Eq. (46): J^-T (M sum lambda_k phi^k + C qd + N) = sum_k lambda_k J^-T Phi^k on a
    grid of states and times, whenever sum_k lambda_k = 1 (then
    sum_k lambda_k (C qd + N) = C qd + N). Holds with and without velocity."""
    chain, primitive_set, states, _ = arm_case
    z0 = jnp.array([0.3, 0.9, 0.0, 0.0])
    times = jnp.linspace(0.0, T, 4)
    lam_one, _ = _combinator_sets(primitive_set, np.random.default_rng(1))
    for lam in lam_one:
        assert abs(lam.sum() - 1.0) < 1e-12
        F, summed, _ = force_fields(chain, primitive_set, z0, states, times, jnp.asarray(lam))
        scale = float(jnp.abs(F).max())
        assert scale > 1.0  # the fields are not trivially zero
        np.testing.assert_allclose(F, summed, rtol=0, atol=1e-11 * scale)


def test_force_fields_fail_to_superpose_otherwise(arm_case):
    """What fails when the combinators do not sum to one: each Phi^k carries its own
    copy of C qd + N, so sum_k lambda_k Phi^k = M sum_k lambda_k phi^k
    + (sum_k lambda_k)(C qd + N) counts the state-dependent terms sum(lambda) times,
    while the combined controller applies them once. The fields then differ by exactly

        F - sum_k lambda_k F^k = (1 - sum_k lambda_k) J^-T (C qd + N),

    which is nonzero wherever C qd + N is. On this arm N = 0 and C qd vanishes at rest,
    so at the isometric states x0 = [q0, 0] of eq. (46) superposition still holds for
    any lambda; it fails at states with velocity."""
    chain, primitive_set, states, resting = arm_case
    z0 = jnp.array([0.3, 0.9, 0.0, 0.0])
    times = jnp.linspace(0.0, T, 4)
    _, lam_off = _combinator_sets(primitive_set, np.random.default_rng(1))
    for lam in lam_off:
        total = lam.sum()
        assert abs(total - 1.0) > 0.4
        F, summed, bias_field = force_fields(
            chain, primitive_set, z0, states, times, jnp.asarray(lam)
        )
        F, summed, bias_field = (np.asarray(a) for a in (F, summed, bias_field))
        scale = np.abs(F).max()
        # The closed form of the discrepancy, everywhere on the grid.
        np.testing.assert_allclose(F - summed, (1.0 - total) * bias_field, atol=1e-11 * scale)
        # At rest (C qd = 0, N = 0) the fields still superpose ...
        np.testing.assert_allclose(F[resting], summed[resting], rtol=0, atol=1e-11 * scale)
        # ... with velocity they do not: the error is of the order of the C qd field.
        miss = np.linalg.norm(F - summed, axis=-1)[~resting]
        assert miss.min() > 1e-3
        assert miss.max() > 0.1


def vertical_arm(chain):
    """The same arm moved into a vertical plane (gravity -9.81 m/s^2 along -y) with
    viscous joint friction F = 0.3 N m s: N(q, qd) = g(q) + F qd != 0."""
    chain = eqx.tree_at(lambda c: c.gravity_vector, chain, jnp.asarray(np.array([0.0, -9.81, 0.0])))
    return eqx.tree_at(lambda c: c.friction, chain, jnp.asarray(np.full(2, 0.3)))


def test_bias_of_vertical_arm_is_coriolis_plus_N(arm_case):
    """With gravity and friction, C qd + N = C(q, qd) qd + g(q) + F qd."""
    chain, _, states, _ = arm_case
    chain = vertical_arm(chain)
    bias, coriolis, N = _bias_and_coriolis(chain, states)
    assert float(jnp.linalg.norm(N, axis=1).min()) > 0.1
    np.testing.assert_allclose(bias, coriolis + N, rtol=0, atol=1e-12)


def test_superposition_fails_at_rest_under_gravity(arm_case):
    """With gravity N(q) != 0 even at rest, so the failure for sum lambda != 1 shows in
    the isometric experiment itself (qd = 0), whereas sum lambda = 1 still superposes."""
    chain, primitive_set, states, resting = arm_case
    chain = vertical_arm(chain)
    z0 = jnp.array([0.3, 0.9, 0.0, 0.0])
    times = jnp.linspace(0.0, T, 4)
    lam_one, lam_off = _combinator_sets(primitive_set, np.random.default_rng(1))
    for weights, sums_to_one in ((lam_one[0], True), (lam_off[0], False), (lam_off[1], False)):
        F, summed, bias_field = (
            np.asarray(a)
            for a in force_fields(chain, primitive_set, z0, states, times, jnp.asarray(weights))
        )
        scale = np.abs(F).max()
        np.testing.assert_allclose(
            F - summed, (1.0 - weights.sum()) * bias_field, rtol=0, atol=1e-11 * scale
        )
        miss = np.linalg.norm(F - summed, axis=-1)
        if sums_to_one:
            assert miss.max() <= 1e-11 * scale
        else:
            assert miss[resting].min() > 1e-2


# ------------------------------------------------------------- Appendix B
_, B2 = integrator_chain(2, 2)
SYSTEMS = {
    # the joint-space double integrator of eq. (29) for m = 2 (n = 4)
    "double integrator": np.asarray(integrator_chain(2, 2)[0]),
    # a damped oscillator per coordinate (state [y, y']): e^{AT} mixes z0 further
    "damped oscillator": np.block(
        [[np.zeros((2, 2)), np.eye(2)], [-4.0 * np.eye(2), -0.5 * np.eye(2)]]
    ),
}
START_STATES = np.array([[0.5, -0.3, 1.0, 0.2], [-1.2, 0.4, -0.6, 0.9], [0.0, 0.0, 0.0, 2.0]])
TARGET = np.array([0.7, -0.4, 0.1, 0.3])


@pytest.fixture(scope="module", params=list(SYSTEMS))
def linear_case(request):
    A = SYSTEMS[request.param]
    return A, np.asarray(B2), minimum_energy(A, B2, T)


def test_basis_controls_are_minimum_energy_from_rest(linear_case):
    """u^k(t) = H2(t) e_k (eq. (47) with b^k = e_k, from z0 = 0) is the exosystem input
    B^T e^{A^T (T - t)} W_T^-1 e_k, and H1(t) = -H2(t) e^{AT} (eq. (11)); the exact
    (expm) and the reference propagations both drive 0 to e_k."""
    A, B, problem = linear_case
    n = A.shape[0]
    eye = np.eye(n)
    seeds = minimum_energy_seed(A, B, eye)  # row k seeds u^k
    times = np.linspace(0.0, T, 5)
    H1, H2 = (np.stack(h) for h in zip(*map(problem.gains, times), strict=True))
    closed = np.stack([exosystem_input(A, B, seeds, t).T for t in times])  # (t, m, n)
    scale = np.abs(closed).max()
    np.testing.assert_allclose(H2, closed, rtol=0, atol=1e-10 * scale)
    np.testing.assert_allclose(H1, -H2 @ scipy_expm(A * T), rtol=0, atol=1e-10 * scale)
    np.testing.assert_allclose(exosystem_final_state(A, B, 0.0, seeds), eye, rtol=0, atol=1e-10)
    for k in range(n):
        control = BasisCombination(problem, jnp.asarray(eye[k]))
        reference = reference_final_state(A, B, control, jnp.zeros(n))
        np.testing.assert_allclose(reference, eye[k], rtol=0, atol=1e-10)


def test_basis_controls_are_not_primitives(linear_case):
    """Eqs. (48)-(51). v = sum_k lambda_k u^k drives z0 to e^{AT} z0 + sum lambda_k b^k
    (eq. (49)), so the combinators that reach z_f solve eq. (50),
    [b^1 ... b^n] lambda(z_f; z0) = z_f - e^{AT} z0: they depend on z0. The
    z0-independent choice lambda(z_f; 0) reaches z_f only from z0 = 0 and otherwise
    misses it by exactly the free response e^{AT} z0. Each u^k alone converges to
    e^{AT} z0 + b^k, a point that moves with z0: not a motion primitive (definition 1).
    Note also that sum_k lambda_k(z_f; z0) need not be 1."""
    A, B, problem = linear_case
    n = A.shape[0]
    basis = np.eye(n)  # b^k = e_k, the columns
    free = free_response(A, START_STATES)  # e^{AT} z0, one row per start
    assert np.linalg.norm(free, axis=1).min() > 0.1

    def reached(z0s, lams):
        """z(T) from each z0 under sum_k lambda_k u^k: exact, checked by the reference."""
        displacement = lams @ basis.T
        exact = exosystem_final_state(A, B, z0s, minimum_energy_seed(A, B, displacement))
        for z0, d, z in zip(z0s, displacement, exact, strict=True):
            control = BasisCombination(problem, jnp.asarray(d))
            reference = reference_final_state(A, B, control, jnp.asarray(z0))
            np.testing.assert_allclose(reference, z, rtol=0, atol=1e-10)
        return exact

    lam_rest = np.linalg.solve(basis, TARGET)  # lambda(z_f; 0)
    np.testing.assert_allclose(reached(np.zeros((1, n)), lam_rest[None]), TARGET[None], atol=1e-10)
    # eq. (49) for each basis control alone, from each start
    for z0, z_free in zip(START_STATES, free, strict=True):
        ends = exosystem_final_state(A, B, z0, minimum_energy_seed(A, B, basis.T))
        np.testing.assert_allclose(ends, z_free + basis.T, rtol=0, atol=1e-10)
    # eq. (50): lambda(z_f; z0) reaches z_f, and differs from lambda(z_f; 0) by -e^{AT} z0
    lam = np.linalg.solve(basis, (TARGET - free).T).T
    np.testing.assert_allclose(reached(START_STATES, lam), np.tile(TARGET, (3, 1)), atol=1e-10)
    np.testing.assert_allclose(lam - lam_rest, -np.linalg.solve(basis, free.T).T, atol=1e-12)
    assert np.linalg.norm(lam - lam_rest, axis=1).min() > 0.1
    # the z0-independent combinators miss z_f by exactly e^{AT} z0
    misses = reached(START_STATES, np.tile(lam_rest, (3, 1))) - TARGET
    np.testing.assert_allclose(misses, free, rtol=0, atol=1e-10)


def test_primitive_set_combinators_do_not_depend_on_start(linear_case):
    """The contrast: n + 1 = 5 primitives zeta^k(z0, t) = H1(t) z0 + H2(t) z_f^k
    (eq. (23)) each drive any z0 to z_f^k; the combinators lambda(z_f) of eq. (19)
    involve z_f only and sum to one, so sum_k lambda_k H1 z0 = H1 z0 keeps the free
    response cancelled and the same lambda reaches z_f from every z0."""
    A, B, problem = linear_case
    n = A.shape[0]
    points = np.vstack([np.eye(n), np.full((1, n), -0.5)])  # e_1 .. e_n and a fifth
    primitive_set = PrimitiveSet(problem, points)
    lam = np.asarray(primitive_set.combinators(jnp.asarray(TARGET)))
    assert lam.shape == (n + 1,)
    assert abs(lam.sum() - 1.0) < 1e-12
    starts = np.vstack([np.zeros((1, n)), START_STATES])
    # the combined feedforward is the exosystem input seeded by z_f - e^{AT} z0 ...
    seeds = minimum_energy_seed(A, B, TARGET - free_response(A, starts))
    for z0, seed in zip(starts, seeds, strict=True):
        for t in np.linspace(0.0, T, 3):
            v = primitive_set.control(z0, z0, t, jnp.asarray(TARGET))
            np.testing.assert_allclose(v, exosystem_input(A, B, seed, t), atol=1e-9)
    # ... which reaches z_f from every start with the same lambda(z_f)
    np.testing.assert_allclose(
        exosystem_final_state(A, B, starts, seeds), np.tile(TARGET, (4, 1)), atol=1e-10
    )
    for z0 in map(jnp.asarray, starts):
        control = CombinedPrimitives(primitive_set, z0, jnp.asarray(TARGET))
        reference = reference_final_state(A, B, control, z0)
        np.testing.assert_allclose(reference, TARGET, rtol=0, atol=1e-10)
    # every primitive converges to its own point z_f^k, whatever z0
    for z0 in starts:
        seeds_k = minimum_energy_seed(A, B, points - free_response(A, z0))
        np.testing.assert_allclose(exosystem_final_state(A, B, z0, seeds_k), points, atol=1e-10)
        np.testing.assert_allclose(
            primitive_set.feedforward(z0, 0.3 * T),
            exosystem_input(A, B, seeds_k, 0.3 * T),
            atol=1e-9,
        )
