"""Parameter-invariant primitives (Nori-Frezza Prop. 7, Appendix E, Note 8) on the
growing Table 1 arm: checked against the closed-form base parameters of the planar
2-link arm (eq. (64)), against each grown arm's own primitives (section 5.1), and
by simulation."""

from __future__ import annotations

import itertools

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from reachkit import plants
from reachkit.control import ChainPrimitives
from reachkit.control.primitives.parameter_invariant import (
    ParameterInvariantPrimitives,
    design_states,
    dynamics_coordinates,
    spanning_vertices,
)
from reachkit.plants import planar_chain
from reachkit.sim import Task, simulate

T, DT = 0.5, 1e-3
# Feedback on the nominal trajectory (eq. (26)) removes most of the error of holding
# the feedforward acceleration over each step.
GAIN = jnp.hstack([-400.0 * jnp.eye(2), -40.0 * jnp.eye(2)])
# What is left at T, 1e-4 to 1.3e-3 (rad, rad/s) on these 1 rad moves, is that hold;
# it shrinks with dt.
REACH_TOLERANCE = 2e-3
SCALES = (0.6, 1.2)
TABLE1 = {"l1": 0.33, "m": (1.93, 1.52), "c": (0.165, 0.19), "I": (0.0141, 0.0188)}


def grown(scales):
    length_scale, mass_scale = scales[:2], scales[2:]
    return plants.get("nori_frezza_arm", length_scale=length_scale, mass_scale=mass_scale)


def base_parameters(scales) -> np.ndarray:
    """(a1, a2, a3) of the planar 2-link arm, M = [[a1 + 2 a2 cos q2, a3 + a2 cos q2],
    [a3 + a2 cos q2, a3]], from Table 1 and the growth scales (independent of Chain)."""
    sl1, sl2, sm1, sm2 = scales
    m1, m2 = sm1 * TABLE1["m"][0], sm2 * TABLE1["m"][1]
    c1, c2 = sl1 * TABLE1["c"][0], sl2 * TABLE1["c"][1]
    I1, I2 = sm1 * sl1**2 * TABLE1["I"][0], sm2 * sl2**2 * TABLE1["I"][1]
    l1 = sl1 * TABLE1["l1"]
    return np.array([I1 + I2 + m1 * c1**2 + m2 * (l1**2 + c2**2), m2 * l1 * c2, I2 + m2 * c2**2])


CORNERS = list(itertools.product(SCALES, repeat=4))


@pytest.fixture(scope="module")
def family():
    design = design_states(2)
    theta = np.stack([np.asarray(dynamics_coordinates(grown(s), design)) for s in CORNERS])
    chosen = spanning_vertices(theta)
    vertex_scales = [CORNERS[i] for i in chosen]
    primitives = ParameterInvariantPrimitives([grown(s) for s in vertex_scales], T, feedback=GAIN)
    return {"theta": theta, "vertex_scales": vertex_scales, "primitives": primitives}


def test_the_growing_arms_dynamics_span_three_dimensions_as_eq64_says(family):
    # M and C of the planar arm are linear in (a1, a2, a3): the 16 corners of the
    # growth box span a 3-dimensional affine space, so H = 4 vertices.
    theta = family["theta"]
    singular = np.linalg.svd(theta - theta.mean(0), compute_uv=False)
    assert singular[2] > 1e-3 * singular[0] and singular[3] < 1e-12 * singular[0]
    assert len(family["vertex_scales"]) == 4


@settings(max_examples=25, deadline=None)
@given(st.lists(st.floats(0.5, 1.5), min_size=4, max_size=4))
def test_parameter_combinators_equal_those_of_the_closed_form_base_parameters(family, scales):
    vertex_a = np.stack([base_parameters(s) for s in family["vertex_scales"]])
    system = np.vstack([vertex_a.T, np.ones(4)])
    expected = np.linalg.solve(system, np.append(base_parameters(scales), 1.0))
    mu = family["primitives"].parameter_combinators(grown(scales))
    np.testing.assert_allclose(mu, expected, rtol=1e-8, atol=1e-10)
    assert mu.sum() == pytest.approx(1.0, abs=1e-12)


def test_combined_vertex_dynamics_equal_the_grown_arms_at_fresh_states(family):
    arm = grown((0.8, 0.7, 1.1, 0.65))
    mu = family["primitives"].parameter_combinators(arm)
    vertices = family["primitives"].vertices
    rng = np.random.default_rng(7)
    q, qd = jnp.asarray(rng.uniform(-3, 3, (20, 2))), jnp.asarray(rng.normal(size=(20, 2)))

    @eqx.filter_jit
    def dynamics(chain):
        return jax.vmap(chain.mass_matrix)(q), jax.vmap(chain.bias)(q, qd)

    M, bias = dynamics(arm)
    combined = [
        sum(w * d[i] for w, d in zip(mu, map(dynamics, vertices), strict=True)) for i in (0, 1)
    ]
    np.testing.assert_allclose(combined[0], M, rtol=1e-12, atol=1e-14)
    np.testing.assert_allclose(combined[1], bias, rtol=1e-12, atol=1e-14)


def rollout(plant, controller, x0, xf):
    task = Task.reach(xf, T, space="joint")
    return simulate(plant, controller, x0, task, DT, round(T / DT))


X0 = jnp.array([0.3, 1.2, 0.0, 0.0])
XF = jnp.array([1.0, 0.6, 0.0, 0.0])


@pytest.mark.slow  # 14 s; the same claim gates `reachkit reproduce` (nf-growth's checks)
def test_grown_arms_follow_their_own_primitives_and_the_same_joint_trajectory(family):
    # Note 8: only mu is recomputed, and each grown arm is driven exactly as by the
    # primitives synthesized for it (section 5.1), along the reference trajectory.
    primitives = family["primitives"]
    reference = rollout(grown((1, 1, 1, 1)), primitives.for_chain(grown((1, 1, 1, 1))), X0, XF)
    for scales in [(0.6, 0.6, 0.6, 0.6), (1.2, 0.7, 0.9, 1.15)]:
        arm = grown(scales)
        invariant = rollout(arm, primitives.for_chain(arm), X0, XF)
        own = rollout(arm, ChainPrimitives(arm, T, feedback=GAIN), X0, XF)
        np.testing.assert_allclose(invariant.states, own.states, atol=1e-10)
        # The continuous closed loops are the same; the held controls differ by O(dt).
        np.testing.assert_allclose(invariant.states, reference.states, atol=REACH_TOLERANCE)
        np.testing.assert_allclose(invariant.states[-1], XF, atol=REACH_TOLERANCE)


@pytest.mark.slow
def test_the_reference_combinators_on_a_grown_arm_miss(family):
    # Without recomputing mu, a grown arm receives the reference arm's torques.
    primitives = family["primitives"].for_chain(grown((1, 1, 1, 1)))
    missed = rollout(grown((0.6, 0.6, 0.6, 0.6)), primitives, X0, XF)
    assert np.abs(missed.states[-1, :2] - XF[:2]).max() > 10 * REACH_TOLERANCE


@pytest.mark.slow
@pytest.mark.parametrize("h", [0, 3])
def test_each_vertex_primitive_is_its_vertex_s_chain_primitive_and_reaches(family, h):
    # Prop. 7: Phi^{k,h} is the section 5.1 primitive of chain p^h, so alone
    # (lambda = e_k, mu = e_h) it drives p^h to x_f^k.
    primitives = family["primitives"]
    vertex = primitives.vertices[h]
    own = ChainPrimitives(vertex, T, feedback=GAIN)
    x, t = jnp.array([0.5, 1.0, -0.4, 0.8]), jnp.asarray(0.2)
    np.testing.assert_allclose(
        primitives.primitives(X0, x, t)[:, h], own.primitives(X0, x, t), rtol=1e-12
    )
    only_h = eqx.tree_at(lambda c: c.mu, primitives, jnp.eye(4)[h])
    for k in (0, 4):  # points at rest: e_1 (1 rad on joint 1) and 0
        point = primitives.linear.convergence_points[k]
        final = rollout(vertex, only_h, X0, point).states[-1]
        np.testing.assert_allclose(final, point, atol=REACH_TOLERANCE)


def test_a_chain_outside_the_family_is_refused(family):
    with_friction = planar_chain(
        [0.33, 0.34], [1.93, 1.52], [0.165, 0.19], [0.0141, 0.0188], friction=[0.1, 0.1]
    )
    with pytest.raises(ValueError, match="not an affine combination"):
        family["primitives"].parameter_combinators(with_friction)


def test_bad_vertices_are_refused(family):
    vertices = family["primitives"].vertices
    with pytest.raises(ValueError, match="at least 2 vertex"):
        ParameterInvariantPrimitives(vertices[:1], T)
    with pytest.raises(ValueError, match="same joints"):
        ParameterInvariantPrimitives([vertices[0], plants.get("planar_family", n=3)], T)
    with pytest.raises(ValueError, match="affinely dependent"):
        ParameterInvariantPrimitives([*vertices, grown((1, 1, 1, 1))], T)
