"""theta_T kept on the target manifold inside the joint box (Hersch-Billard 3.4, eq. 27):
`box_constrained_step` (the active set for n - m >= 2, the null line for n = m + 1)
against an exact solve of its QP by enumerating active sets;
`box_constrained_target_update` on the HOAP-2 arm against eq. (27) and clipping;
`project_to_manifold`'s quadratic convergence; `MultiReferential.project`,
`resample` and `retarget`.

Bounds used below. K is the arm's hand position, a chain of revolute joints with
unit axes: its second partials a_i x (a_j x (p - o_j)) have norm <= |p - o_j| <= L =
0.201 m (upper arm + forearm), so Taylor's remainder |K(q + d) - K(q) - J d| <=
L |d|_1^2 / 2 <= L n |d|^2 / 2.
"""

from __future__ import annotations

import itertools

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest

from reachkit.control.multiref import analytic_manifold
from reachkit.control.multiref.controller import MultiReferential
from reachkit.control.multiref.target_manifold import (
    PINNED,
    active_set_step,
    box_constrained_step,
    box_constrained_target_update,
    feasible_step,
    line_step,
    null_line,
    project_to_manifold,
    update_target_configuration,
)
from reachkit.plants import get

EPS = np.finfo(float).eps
ARM = get("hoap2_arm")
LOWER, UPPER = np.asarray(ARM.lower), np.asarray(ARM.upper)
#: The reach of the arm [m]: the curvature bound of K (module docstring).
REACH = 0.201
N = ARM.nq
TAU = 1.0

# One jitted function per use, shared by the tests (one compile each).
STEP = jax.jit(jax.vmap(box_constrained_step))
LINE = jax.jit(jax.vmap(line_step))
NULL_LINE = jax.jit(jax.vmap(null_line))
ACTIVE = jax.jit(jax.vmap(active_set_step))
FEASIBLE = jax.jit(jax.vmap(feasible_step))
FK = jax.jit(jax.vmap(lambda q: ARM.fk(q)))
JACOBIAN = jax.jit(jax.vmap(ARM.output_jacobian))
BOX_UPDATE = jax.jit(
    jax.vmap(lambda tt, t, x, xd: box_constrained_target_update(ARM, tt, t, x, xd, TAU))
)
EQ27 = jax.jit(jax.vmap(lambda tt, t, x, xd: update_target_configuration(ARM, tt, t, x, xd, TAU)))
#: One Gauss-Newton iteration (the default two are two calls: a fori_loop).
PROJECT = jax.jit(jax.vmap(lambda q, x: project_to_manifold(ARM, q, x, iterations=1)))
#: The rows of every batched hoap2 call (one shape, one compile).
ROWS = 64


def inside(rng, shape, low=0.1, high=0.9):
    return LOWER + rng.uniform(low, high, (*shape, N)) * (UPPER - LOWER)


def normal_equation_bound(jacobian, scale):
    """The round-off of a right-inverse solve (tests/test_linalg_small_solves.py):
    2 ((m + 1) m + n + m (3m + 1)) eps cond(J)^2 times the size of the result."""
    m, n = jacobian.shape[-2:]
    cond = np.linalg.cond(jacobian)
    return 2 * ((m + 1) * m + n + m * (3 * m + 1)) * EPS * cond**2 * scale


def scale(offset, step):
    """The size a step's round-off is relative to: the right-inverse part J^+ (...) =
    offset + step and the offset subtracted from it."""
    return np.linalg.norm(offset + step) + np.linalg.norm(offset)


# ------------------------------------------------------------ box_constrained_step


def exact_qp(jacobian, offset, correction, lower, upper):
    """min |offset + d|^2 u.c. J d = correction, lower <= d <= upper, exactly: the
    objective is strictly convex, so the minimizer is the best feasible point among the
    equality-constrained minimizers of every face (each joint free, at its lower or at
    its upper bound; 3^n faces), each in closed form. Returns (d, active (n,): -1 at
    the lower bound, 1 at the upper, 0 free) or None when the QP is infeasible."""
    best = None
    for face in itertools.product((0, 1, 2), repeat=len(offset)):
        face = np.asarray(face)
        fixed = face > 0
        d = np.where(face == 1, lower, np.where(face == 2, upper, 0.0))
        free = jacobian[:, ~fixed]
        if free.shape[1]:
            rhs = correction - jacobian[:, fixed] @ d[fixed]
            d[~fixed] = np.linalg.pinv(free) @ (free @ offset[~fixed] + rhs) - offset[~fixed]
        if np.linalg.norm(jacobian @ d - correction) > 1e-9 * (1 + np.linalg.norm(correction)):
            continue
        if np.any(d < lower - 1e-12) or np.any(d > upper + 1e-12):
            continue
        cost = np.sum((offset + d) ** 2)
        if best is None or cost < best[0]:
            best = (cost, d, np.where(face == 2, 1, -fixed.astype(int)))
    return None if best is None else best[1:]


def random_qps(seed, count, m=2, n=4, width=(0.05, 1.5)):
    """count random cases (J (m, n), offset (n,), correction (m,), lower, upper)."""
    rng = np.random.default_rng(seed)
    return (
        rng.standard_normal((count, m, n)),
        rng.standard_normal((count, n)),
        0.3 * rng.standard_normal((count, m)),
        -rng.uniform(*width, (count, n)),
        rng.uniform(*width, (count, n)),
    )


def unconstrained(jacobian, offset, correction):
    """Eq. (18)'s derivation: J^+ (J offset + correction) - offset (batched)."""
    rhs = np.einsum("bmn,bn->bm", jacobian, offset) + correction
    return np.einsum("bnm,bm->bn", np.linalg.pinv(jacobian), rhs) - offset


#: Random QPs (m = 2, n = 4) with bounds of 0.05-1.5: about half leave the box.
QPS = random_qps(1, 300)


def test_step_inside_the_box_is_eq18():
    jacobian, offset, correction, lower, upper = random_qps(0, len(QPS[0]), width=(50, 60))
    d = np.asarray(STEP(jacobian, offset, correction, lower, upper))
    expected = unconstrained(jacobian, offset, correction)
    assert np.all((expected > lower) & (expected < upper))
    for i in range(len(d)):
        bound = normal_equation_bound(jacobian[i], scale(offset[i], expected[i]))
        assert np.linalg.norm(d[i] - expected[i]) <= bound


@pytest.fixture(scope="module")
def qp_cases():
    """(case, its step, the exact minimizer, its active set, the bounds the
    unconstrained step crosses (-1 lower, 1 upper, 0 none)) for the feasible QPS."""
    steps = np.asarray(STEP(*QPS))
    free_steps = unconstrained(*QPS[:3])
    cases = []
    for i in range(len(steps)):
        case = tuple(a[i] for a in QPS)
        exact = exact_qp(*case)
        if exact is not None:
            leaves = (free_steps[i] > case[4]).astype(int) - (free_steps[i] < case[3])
            cases.append((case, steps[i], *exact, leaves))
    return cases


def test_step_stays_in_the_box_with_fixed_joints_at_a_bound(qp_cases):
    """Always inside the box (the final clip); the joints the result holds at a bound
    are fixed, and where the other columns of J have rank m the equality J d =
    correction holds to the right-inverse round-off."""
    held = 0
    for (jacobian, offset, correction, lower, upper), d, *_ in qp_cases:
        assert np.all((d >= lower) & (d <= upper))
        fixed = (d == lower) | (d == upper)
        free = jacobian[:, ~fixed]
        if np.linalg.matrix_rank(free) == len(correction):
            held += 1
            # The residual of the free solve J^+ rhs, rhs = J offset + correction - ...
            size = np.linalg.norm(jacobian, 2) * scale(offset, d) + np.linalg.norm(correction)
            assert np.linalg.norm(jacobian @ d - correction) <= normal_equation_bound(free, size)
    assert held >= len(qp_cases) // 2


def test_step_is_the_qp_minimizer_when_the_passes_find_the_active_set(qp_cases):
    """Where the unconstrained step leaves the box exactly at the minimizer's active
    bounds, the first pass solves the minimizer's face and the result is the minimizer.
    Tolerance: both solve the same face's equality-constrained problem, each to the
    right-inverse round-off of its free columns."""
    checked = 0
    for (jacobian, offset, *_), d, exact, active, leaves in qp_cases:
        if np.array_equal(active, leaves):
            checked += active.any()
            free = jacobian[:, active == 0] if np.any(active == 0) else jacobian
            bound = normal_equation_bound(free, scale(offset, exact))
            assert np.linalg.norm(d - exact) <= bound
    assert checked >= len(qp_cases) // 4


def test_step_is_the_qp_minimizer_from_a_feasible_start(qp_cases):
    """Wherever `feasible_step` finds a start inside the box, the primal active set ends
    at the exact minimizer, whatever its active bounds (two of them included, where the
    earlier fix-the-farthest heuristic cycled): equal to it to the right-inverse
    round-off of the minimizer's face (its free columns)."""
    checked = two = 0
    for case, d, exact, active, _ in qp_cases:
        jacobian, offset, correction, lower, upper = case
        if not bool(FEASIBLE(jacobian[None], correction[None], lower[None], upper[None])[1][0]):
            continue
        checked += 1
        two += np.count_nonzero(active) >= 2
        free = jacobian[:, active == 0] if np.any(active == 0) else jacobian
        bound = normal_equation_bound(free, scale(offset, exact))
        assert np.linalg.norm(d - exact) <= bound
    assert checked >= len(qp_cases) * 3 // 4 and two >= 10


def test_feasible_step_is_in_the_box_on_the_constraint():
    """A found start lies in the box and satisfies J d = correction to the round-off of
    its free solve; the minimum-norm solution itself where that is inside."""
    jacobian, _, correction, lower, upper = QPS
    start, found = (np.asarray(a) for a in FEASIBLE(jacobian, correction, lower, upper))
    assert found.mean() > 0.75
    for i in np.flatnonzero(found):
        assert np.all((start[i] >= lower[i]) & (start[i] <= upper[i]))
        size = np.linalg.norm(jacobian[i], 2) * np.linalg.norm(start[i]) + np.linalg.norm(
            correction[i]
        )
        residual = np.linalg.norm(jacobian[i] @ start[i] - correction[i])
        assert residual <= normal_equation_bound(jacobian[i], size)
    minimum_norm = np.einsum("bnm,bm->bn", np.linalg.pinv(jacobian), correction)
    inside = np.all((minimum_norm >= lower) & (minimum_norm <= upper), axis=1)
    assert inside.any()
    for i in np.flatnonzero(inside):
        bound = normal_equation_bound(jacobian[i], np.linalg.norm(minimum_norm[i]))
        assert np.linalg.norm(start[i] - minimum_norm[i]) <= bound


# ------------------------------------------------------------ the null line (n = m + 1)

#: Random QPs with one redundant joint, m = 1, 2, 3 (hoap2_arm's hand is m = 3).
LINE_QPS = {m: random_qps(10 + m, 300, m=m, n=m + 1) for m in (1, 2, 3)}


def violation(u, v, s, lower, upper):
    """sum_j dist(u_j + s v_j, [lower_j, upper_j])^2 at each s (k,) of one case."""
    d = u + np.multiply.outer(s, v)
    return np.sum(np.maximum(d - upper, 0) ** 2 + np.maximum(lower - d, 0) ** 2, axis=-1)


@pytest.mark.parametrize("m", sorted(LINE_QPS))
def test_line_step_is_the_qp_minimizer_wherever_the_qp_is_feasible(m):
    """The exact minimizer of every feasible case (about 80%, with and without active
    bounds). Tolerance: u carries the right-inverse round-off, and where a bound sets s
    = (bound - u_j) / v_j that round-off is divided by |v_j| (the moving joints have
    |v_j| > PINNED; the smallest of them is used)."""
    qps = LINE_QPS[m]
    d = np.asarray(LINE(*qps))
    u, v, _ = (np.asarray(a) for a in NULL_LINE(*qps))
    feasible = active = 0
    for i in range(len(d)):
        case = tuple(a[i] for a in qps)
        exact = exact_qp(*case)
        if exact is None:
            continue
        feasible += 1
        active += exact[1].any()
        rate = np.abs(v[i][np.abs(v[i]) > 0]).min()
        bound = normal_equation_bound(case[0], scale(case[1], exact[0])) / rate
        assert np.linalg.norm(d[i] - exact[0]) <= bound, (i, np.linalg.norm(d[i] - exact[0]))
    assert feasible >= len(d) * 3 // 4 and active >= len(d) // 4


@pytest.mark.parametrize("m", sorted(LINE_QPS))
def test_line_step_minimizes_the_box_violation_where_the_line_misses_the_box(m):
    """Where no d meets both J d = correction and the box, s minimizes the convex
    violation f(s) (`line_step`): no s of a fine grid around it, nor s +- 1e-6, does
    better beyond f's rounding (its terms are squares of differences of size |s| |v|,
    so 8 eps (1 + |s|)^2 relative to the largest of them); the result is in the box."""
    qps = LINE_QPS[m]
    d = np.asarray(LINE(*qps))
    u, v, s = (np.asarray(a) for a in NULL_LINE(*qps))
    missed = 0
    for i in range(len(d)):
        case = tuple(a[i] for a in qps)
        lower, upper = case[3], case[4]
        assert np.all((d[i] >= lower) & (d[i] <= upper))
        if exact_qp(*case) is not None:
            continue
        missed += 1
        others = np.concatenate([s[i] + np.linspace(-3, 3, 601), s[i] + np.array([-1e-6, 1e-6])])
        best = violation(u[i], v[i], np.array([s[i]]), lower, upper)[0]
        slack = 8 * EPS * (1 + abs(s[i])) ** 2 * (1 + best)
        assert np.all(violation(u[i], v[i], others, lower, upper) >= best - slack)
    assert missed >= len(d) // 20


def test_box_constrained_step_takes_the_line_for_one_redundant_joint_only():
    """n = m + 1: the null line (bit for bit); n - m = 2: the active set."""
    line_case = LINE_QPS[3]
    assert np.array_equal(np.asarray(STEP(*line_case)), np.asarray(LINE(*line_case)))
    assert np.array_equal(np.asarray(STEP(*QPS)), np.asarray(ACTIVE(*QPS)))


def test_line_step_ignores_a_bound_crossed_by_round_off_on_a_joint_the_line_does_not_move():
    """The HOAP-2 elbow: |K| depends on q4 alone, so the null line never moves it (v_4 =
    0 up to round-off). With u_4 a few eps beyond its bound, the exact QP (a feasible
    neighbour) is u itself with q4 clipped; taking the bound literally would ask for
    steps of size (round-off) / v_4. The result equals the active set's there."""
    rng = np.random.default_rng(5)
    theta = inside(rng, (ROWS,), 0.3, 0.7)
    jacobian = np.asarray(JACOBIAN(theta))
    offset = 0.1 * rng.standard_normal((ROWS, N))
    correction = np.zeros((ROWS, 3))
    u, v, _ = (
        np.asarray(a)
        for a in NULL_LINE(jacobian, offset, correction, -np.ones((ROWS, N)), np.ones((ROWS, N)))
    )
    assert np.all(v[:, 3] == 0) and np.all(np.abs(v[:, :3]).max(-1) > 0.1)
    lower, upper = -np.ones((ROWS, N)), np.ones((ROWS, N))
    lower[:, 3] = u[:, 3] + 4 * EPS * np.maximum(np.abs(u[:, 3]), 1e-3)
    d = np.asarray(LINE(jacobian, offset, correction, lower, upper))
    expected = np.clip(u, lower, upper)
    assert np.all(np.abs(d - expected).max(-1) <= 16 * EPS)
    active = np.asarray(ACTIVE(jacobian, offset, correction, lower, upper))
    assert np.all(np.abs(d - active).max(-1) <= 1e-12)
    assert PINNED == np.sqrt(EPS)


# ------------------------------------------------------------ eq. (27) in the box


def test_box_update_is_eq27_while_its_step_stays_inside():
    """Both solve the same right-inverse problem (the box version's passes fix nothing
    here), in different orders of operations: equal to its round-off."""
    rng = np.random.default_rng(2)
    theta_target, theta = inside(rng, (ROWS,), 0.3, 0.7), inside(rng, (ROWS,), 0.3, 0.7)
    x_target = np.asarray(FK(theta_target)) + 0.005 * rng.standard_normal((ROWS, 3))
    xd = 0.002 * rng.standard_normal((ROWS, 3))
    box = np.asarray(BOX_UPDATE(theta_target, theta, x_target, xd))
    eq27 = np.asarray(EQ27(theta_target, theta, x_target, xd))
    assert np.all((eq27 > LOWER) & (eq27 < UPPER))
    jacobians = np.asarray(JACOBIAN(theta_target))
    for i in range(ROWS):
        size = scale(theta_target[i] - theta[i], eq27[i] - theta_target[i])
        assert np.linalg.norm(box[i] - eq27[i]) <= normal_equation_bound(jacobians[i], size)


def near_limit_cases(seed, distance, step):
    """ROWS cases of theta_T on the box's face (one joint `distance` rad inside a
    limit, x_T = K(theta_T), static target) and theta within about `step` rad of it;
    returns them, eq. (27)'s result and which rows it leaves the box on."""
    rng = np.random.default_rng(seed)
    theta_target = inside(rng, (ROWS,))
    joint = rng.integers(0, N, ROWS)
    at_upper = rng.random(ROWS) < 0.5
    theta_target[np.arange(ROWS), joint] = np.where(
        at_upper, UPPER[joint] - distance, LOWER[joint] + distance
    )
    theta = np.clip(theta_target + step * rng.standard_normal((ROWS, N)), LOWER, UPPER)
    x_target, xd = np.asarray(FK(theta_target)), np.zeros((ROWS, 3))
    eq27 = np.asarray(EQ27(theta_target, theta, x_target, xd))
    leaves = np.any((eq27 < LOWER) | (eq27 > UPPER), axis=1)
    assert leaves.sum() >= ROWS // 8
    return theta_target, theta, x_target, xd, eq27, leaves


def test_box_update_stays_inside_and_beats_clipping_eq27_to_first_order():
    """Where eq. (27)'s step d leaves the box: the constrained step satisfies J_T d =
    0 (a static target on the manifold), so its drift is Taylor's remainder <= L
    |d|_1^2 / 2 (second order) plus fk's round-off (a few eps L); clipping eq. (27)'s
    result moves K by J_T times the clipped part (first order), a larger drift at these
    small steps."""
    theta_target, theta, x_target, xd, eq27, leaves = near_limit_cases(3, 1e-4, 0.01)
    box = np.asarray(BOX_UPDATE(theta_target, theta, x_target, xd))
    assert np.all((box >= LOWER) & (box <= UPPER))
    drift_box = drift(box, x_target)[leaves]
    drift_clip = drift(np.clip(eq27, LOWER, UPPER), x_target)[leaves]
    step = np.abs(box - theta_target).sum(axis=1)[leaves]
    assert np.all(drift_box <= REACH * step**2 / 2 + 8 * EPS * REACH)
    assert np.all(drift_box < drift_clip)


def test_box_update_stays_inside_from_anywhere():
    rng = np.random.default_rng(4)
    theta_target, theta = inside(rng, (ROWS,), 0.0, 1.0), inside(rng, (ROWS,), 0.0, 1.0)
    x_target = np.asarray(FK(inside(rng, (ROWS,))))
    xd = 0.01 * rng.standard_normal((ROWS, 3))
    box = np.asarray(BOX_UPDATE(theta_target, theta, x_target, xd))
    assert np.all((box >= LOWER) & (box <= UPPER))


# ------------------------------------------------------------ projection


def drift(theta, x_target):
    """|K(theta) - x_target| [m] of ROWS configurations."""
    return np.linalg.norm(np.asarray(FK(theta)) - x_target, axis=-1)


def test_projection_converges_quadratically_inside_the_box():
    """From theta* + e (drift r_0 from 1e-5 to 1e-2 m): one Gauss-Newton step d solves
    J d = -r (minimum norm, |d| <= r_0 / sigma_min(J)), so r_1 <= L |d|_1^2 / 2 <=
    (L n / (2 sigma_min^2)) r_0^2, plus fk's round-off (a few eps L); the second step
    squares again, with sigma_min at the first step's result."""
    rng = np.random.default_rng(5)
    scales = np.repeat(np.logspace(-5, -2, 4), ROWS // 4)
    star = inside(rng, (ROWS,), 0.2, 0.8)
    x_target = np.asarray(FK(star))
    direction = rng.standard_normal(star.shape)
    moved = np.einsum("bmn,bn->bm", np.asarray(JACOBIAN(star)), direction)
    start = star + scales[:, None] * direction / np.linalg.norm(moved, axis=1)[:, None]
    one = np.asarray(PROJECT(start, x_target))
    two = np.asarray(PROJECT(one, x_target))
    r0, r1, r2 = (drift(theta, x_target) for theta in (start, one, two))
    roundoff = 8 * EPS * REACH
    for before, after, theta in ((r0, r1, start), (r1, r2, one)):
        sigma = np.linalg.svd(np.asarray(JACOBIAN(theta)), compute_uv=False)[:, -1]
        assert np.all(after <= REACH * N / (2 * sigma**2) * before**2 + roundoff)
    # Two steps from a drift up to 1 mm end below the controller's drift_tol.
    assert np.all(r2[scales <= 1e-3] <= CONTROLLER.drift_tol)
    for theta in (one, two):
        assert np.all((theta >= LOWER) & (theta <= UPPER))


def test_projection_stays_in_the_box_at_a_limit():
    theta_target, _, x_target, *_ = near_limit_cases(6, 1e-4, 0.01)
    rng = np.random.default_rng(7)
    start = np.clip(theta_target + 1e-2 * rng.standard_normal(theta_target.shape), LOWER, UPPER)
    projected = np.asarray(PROJECT(np.asarray(PROJECT(start, x_target)), x_target))
    assert np.all((projected >= LOWER) & (projected <= UPPER))
    assert np.all(drift(projected, x_target) < drift(start, x_target))


# ------------------------------------------------------------ the controller

CONTROLLER = MultiReferential(analytic_manifold(ARM))
_INIT = eqx.filter_jit(lambda c, theta, x: c.init(theta, x))


@eqx.filter_jit
def _all_three(controller, state, x_target):
    """(drift before, then (state, drift) after project, resample and retarget): one
    compile for the three."""
    after = (
        controller.project(state, x_target),
        controller.resample(state, x_target),
        controller.retarget(state, x_target),
    )
    return controller.drift(state, x_target), [(s, controller.drift(s, x_target)) for s in after]


def output(theta):
    return np.asarray(FK(np.broadcast_to(theta, (ROWS, N))))[0]


@pytest.fixture(scope="module")
def start():
    rng = np.random.default_rng(8)
    theta0, reach = inside(rng, (), 0.3, 0.7), inside(rng, (), 0.3, 0.7)
    x_target = jnp.asarray(output(reach))
    state = _INIT(CONTROLLER, jnp.asarray(theta0), x_target)
    assert bool(state.found)
    return state, x_target


def test_project_keeps_small_and_large_drifts_and_fixes_those_in_between(start):
    state, x_target = start
    tol, radius = CONTROLLER.drift_tol, CONTROLLER.projection_radius
    jacobian = np.asarray(JACOBIAN(np.broadcast_to(state.theta_target, (ROWS, N))))[0]
    direction = np.linalg.pinv(jacobian) @ np.array([1.0, -1.0, 0.5]) / np.linalg.norm([1, 1, 0.5])
    for size in (0.3 * tol, 1e-3, 3 * radius):
        moved = eqx.tree_at(lambda s: s.theta_target, state, state.theta_target + size * direction)
        before, [(projected, after), *_] = _all_three(CONTROLLER, moved, x_target)
        assert not bool(projected.reinitialized)
        if before <= tol or before > radius:
            np.testing.assert_array_equal(projected.theta_target, moved.theta_target)
        else:
            assert after <= tol
    assert before > radius  # the largest size really left the projection radius


def test_resample_puts_theta_target_on_the_manifold(start):
    """The closest sample to theta is the initial theta_T again (init samples for the
    same theta and target); it lies on the manifold to fk's round-off."""
    state, x_target = start
    moved = eqx.tree_at(
        lambda s: (s.theta_target, s.found), state, (state.theta, jnp.zeros((), bool))
    )
    _, [_, (resampled, after), _] = _all_three(CONTROLLER, moved, x_target)
    assert bool(resampled.reinitialized) and bool(resampled.found)
    assert float(after) <= 8 * EPS * REACH
    np.testing.assert_array_equal(resampled.theta_target, state.theta_target)


@pytest.mark.parametrize(("jump", "reinitialized"), [(0.05, True), (0.001, False)])
def test_retarget_resamples_after_a_sudden_jump_and_projects_after_a_small_one(
    start, jump, reinitialized
):
    state, x_target = start
    toward = output(np.asarray(state.theta)) - np.asarray(x_target)
    new_target = x_target + jump * toward / np.linalg.norm(toward)
    _, [*_, (retargeted, after)] = _all_three(CONTROLLER, state, new_target)
    assert bool(retargeted.reinitialized) == reinitialized
    assert bool(retargeted.found)
    assert float(after) <= CONTROLLER.drift_tol
