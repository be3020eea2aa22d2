"""Properties and errors of `Chain`: consistency between its algorithms, autodiff
and finite differences, energy, closed forms, transformations and validation."""

from __future__ import annotations

import dataclasses
import warnings

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from reachkit.plants.chain import Chain, planar_chain
from reachkit.sim import rk4_step

SEEDS = st.integers(0, 2**32 - 1)
EXAMPLES = settings(max_examples=25, deadline=None)
R, P = "revolute", "prismatic"
# Each joint-type pattern compiles anew (seconds): one for the identities, one small
# one for the rollout and the transformations.
STRUCTURES = {"PRRP": (P, R, R, P), "PR": (P, R)}
FD_STEP = 1e-5


def random_state(rng, n):
    q = rng.uniform(-np.pi, np.pi, n)
    qd, tau = rng.normal(0.0, 2.0, (2, n))
    return q, qd, tau


def explicit_forward_dynamics(chain, q, qd, tau):
    """qdd = M^-1 (tau - bias) written out, differentiated by plain autodiff."""
    return jnp.linalg.solve(chain.mass_matrix(q), tau - chain.bias(q, qd))


def energy(chain, q, qd):
    return chain.kinetic_energy(q, qd) + chain.potential_energy(q)


def properties(chain, q, qd, tau, force):
    """Pairs (ours, what it must equal) for the identities below, and the eigenvalues of M."""
    n = chain.nq
    zero = jnp.zeros(n)
    m = chain.mass_matrix(q)
    mdot = jax.jvp(chain.mass_matrix, (q,), (qd,))[1]
    c = chain.coriolis_matrix(q, qd)
    qdd = chain.forward_dynamics(q, qd, tau)
    # M e_j = rnea(q, 0, e_j) - rnea(q, 0, 0): the columns of M from inverse dynamics.
    rnea_columns = jax.vmap(lambda e: chain.inverse_dynamics(q, zero, e))(jnp.eye(n)).T
    rnea_columns = rnea_columns - chain.inverse_dynamics(q, zero, zero)[:, None]
    jdot_fd = (chain.jacobian(q + FD_STEP * qd) - chain.jacobian(q - FD_STEP * qd)) @ qd
    de_dt = jax.jvp(lambda q_, qd_: energy(chain, q_, qd_), (q, qd), (qd, qdd))[1]
    x = jnp.concatenate([q, qd])
    force_qdd = jnp.linalg.solve(m, chain.output_jacobian(q).T @ force)
    pairs = {
        "Mdot - 2C skew-symmetric": (mdot - 2 * c, -(mdot - 2 * c).T),
        "C qd + g + F qd": (c @ qd + chain.gravity(q) + chain.friction * qd, chain.bias(q, qd)),
        "M symmetric": (m, m.T),
        "M (CRBA) vs RNEA columns": (m, rnea_columns),
        "jacobian vs jacfwd(fk)": (chain.jacobian(q), jax.jacfwd(chain.fk)(q)),
        "output_force_jacobian vs jacfwd(J^T f)": (
            chain.output_force_jacobian(q, force),
            jax.jacfwd(lambda p: chain.output_jacobian(p).T @ force)(q),
        ),
        "jacobian6 angular vs rotation derivative": (
            chain.jacobian6(q)[3:] @ qd,
            _angular_velocity(chain, q, qd),
        ),
        "jdot_qdot vs finite difference": (chain.jdot_qdot(q, qd), jdot_fd / (2 * FD_STEP)),
        "dE/dt vs qd . (tau - F qd)": (de_dt, qd @ (tau - chain.friction * qd)),
        "grad V vs gravity": (jax.grad(chain.potential_energy)(q), chain.gravity(q)),
        "inverse_dynamics(forward_dynamics)": (chain.inverse_dynamics(q, qd, qdd), tau),
        "M qdd + bias": (m @ qdd + chain.bias(q, qd), tau),
        # forward_dynamics' implicit derivative against autodiff of M^-1 (tau - bias)
        "jacfwd forward_dynamics": (
            jax.jacfwd(chain.forward_dynamics, (0, 1, 2))(q, qd, tau),
            jax.jacfwd(explicit_forward_dynamics, (1, 2, 3))(chain, q, qd, tau),
        ),
        "jacrev forward_dynamics": (
            jax.jacrev(chain.forward_dynamics, (0, 1, 2))(q, qd, tau),
            jax.jacrev(explicit_forward_dynamics, (1, 2, 3))(chain, q, qd, tau),
        ),
        "d forward_dynamics / dtau alone = M^-1": (
            jax.jacfwd(lambda t: chain.forward_dynamics(q, qd, t))(tau),
            jnp.linalg.inv(m),
        ),
        "forward_dynamics along the link parameters": (
            jax.jvp(lambda c: c.forward_dynamics(q, qd, tau), (chain,), (chain,))[1],
            jax.jvp(lambda c: explicit_forward_dynamics(c, q, qd, tau), (chain,), (chain,))[1],
        ),
        "regressor @ p": (
            chain.regressor(q, qd, qdd) @ chain.inertial_parameters(),
            chain.inverse_dynamics(q, qd, qdd),
        ),
        "dynamics vs drift + B u": (
            chain.dynamics(x, tau),
            chain.drift(x) + chain.control_matrix(x) @ tau,
        ),
        "dynamics vs [qd, qdd]": (chain.dynamics(x, tau), jnp.concatenate([qd, qdd])),
        "external_force_effect": (
            chain.external_force_effect(x, force),
            jnp.concatenate([zero, force_qdd]),
        ),
        "output vs fk": (chain.output(x), chain.fk(q)[jnp.asarray(chain.task_axes)]),
        "output_and_jacobian vs fk, jacfwd": (
            jnp.column_stack(chain.output_and_jacobian(q)),
            jnp.column_stack([chain.output(x), jax.jacfwd(lambda q_: chain.output(q_))(q)]),
        ),
    }
    return pairs, jnp.linalg.eigvalsh(m)


def _angular_velocity(chain, q, qd):
    """omega from Rdot R^T of the tip rotation, by forward-mode autodiff."""
    rotation, rdot = jax.jvp(lambda q_: chain.tip_pose(q_)[0], (q,), (qd,))
    w = rdot @ rotation.T
    return jnp.stack([w[2, 1], w[0, 2], w[1, 0]])


@pytest.mark.slow
@EXAMPLES
@given(seed=SEEDS, massless=st.booleans())
def test_chain_identities(random_chain, close, fast_jit, seed, massless):
    """Also with massless intermediate links (as in a spherical shoulder): M stays PD."""
    rng = np.random.default_rng(seed)
    chain = random_chain(rng, STRUCTURES["PRRP"], massless=(1, 2) if massless else ())
    q, qd, tau = random_state(rng, chain.nq)
    force = rng.normal(0.0, 5.0, chain.ny)
    pairs, eigenvalues = fast_jit(properties)(chain, q, qd, tau, force)
    assert float(eigenvalues.min()) > 0, f"M is not positive definite: eigenvalues {eigenvalues}"
    for name, (ours, expected) in pairs.items():
        rtol = 1e-6 if "finite difference" in name else 1e-9
        close(name, ours, expected, rtol=rtol)


def mass_matrix(chain, q):
    return chain.mass_matrix(q)


# ------------------------------------------------------------------ energy
RK4_DT, RK4_STEPS = 1e-4, 2000


def rk4_energies(chain, x0, tau):
    """E(0), then E and KE after each RK4 step of x' = dynamics(x, tau), and V(0)."""
    n = chain.nq

    def step(x, _):
        x = rk4_step(lambda x, t: chain.dynamics(x, tau), x, 0.0, RK4_DT)
        return x, (energy(chain, x[:n], x[n:]), chain.kinetic_energy(x[:n], x[n:]))

    _, (energies, kinetic) = jax.lax.scan(step, x0, None, length=RK4_STEPS)
    q, qd = x0[:n], x0[n:]
    return energy(chain, q, qd), energies, kinetic, chain.potential_energy(q)


def test_rk4_rollout_conserves_energy(random_chain, fast_jit):
    rng = np.random.default_rng(7)
    chain = random_chain(rng, STRUCTURES["PR"], friction=False)
    q, qd, _ = random_state(rng, chain.nq)
    x0, tau = jnp.concatenate([q, qd]), jnp.zeros(chain.nq)
    e0, energies, kinetic, potential = fast_jit(rk4_energies)(chain, x0, tau)
    kinetic = np.asarray(kinetic)
    scale = float(e0 - potential) + abs(float(potential))  # KE(0) + |V(0)|
    drift = float(np.abs(np.asarray(energies) - float(e0)).max())
    assert drift <= 1e-8 * scale, f"energy drift {drift:.3e} J over {RK4_STEPS} steps"
    # The motion is not trivial: energy moves between its kinetic and potential parts.
    assert kinetic.max() - kinetic.min() > 1e-3 * scale


@pytest.mark.slow
def test_friction_dissipates_energy(random_chain, fast_jit):
    """With tau = 0 and friction, dE/dt = -qd^T F qd < 0."""
    rng = np.random.default_rng(8)
    chain = random_chain(rng, STRUCTURES["PRRP"])
    q, qd, _ = random_state(rng, chain.nq)
    pairs, _ = fast_jit(properties)(chain, q, qd, jnp.zeros(chain.nq), jnp.zeros(chain.ny))
    de_dt, _ = pairs["dE/dt vs qd . (tau - F qd)"]
    assert float(de_dt) < 0
    np.testing.assert_allclose(float(de_dt), -float(qd @ (chain.friction * qd)), rtol=1e-9)


# ------------------------------------------------------------------ transformations
def batched(chain, qs, qds, taus):
    """Batched dynamics, a gradient in the states and the parameters, a family of chains."""

    def loss(arguments):
        c, q, qd, tau = arguments
        qdd = jax.vmap(c.forward_dynamics)(q, qd, tau)
        return jnp.mean(qdd**2) + jnp.mean(jax.vmap(c.fk)(q) ** 2), qdd

    gradient, qdd = eqx.filter_grad(loss, has_aux=True)((chain, qs, qds, taus))

    def with_masses(masses):  # a chain built under vmap: validation is skipped on tracers
        return dataclasses.replace(chain, masses=masses).mass_matrix(qs[0])

    return {
        "forward_dynamics": qdd,
        "inverse_dynamics(forward_dynamics)": jax.vmap(chain.inverse_dynamics)(qs, qds, qdd),
        "mass_matrix": jax.vmap(chain.mass_matrix)(qs),
        "gradient": gradient,
        "family": jax.vmap(with_masses)(chain.masses * jnp.linspace(0.5, 2.0, 4)[:, None]),
    }


@pytest.mark.slow
def test_jit_vmap_grad_without_nan(random_chain, close, fast_jit):
    rng = np.random.default_rng(9)
    chain = random_chain(rng, STRUCTURES["PR"])
    batch, n = 8, chain.nq
    qs = rng.uniform(-np.pi, np.pi, (batch, n))
    qs[0] = 0.0
    qds, taus = rng.normal(0.0, 2.0, (2, batch, n))
    qds[1] = 0.0
    out = fast_jit(batched)(chain, qs, qds, taus)
    for name, value in out.items():
        for leaf in jax.tree.leaves(value):
            assert np.all(np.isfinite(np.asarray(leaf))), f"{name} is not finite"
    assert out["forward_dynamics"].shape == (batch, n)
    chain_gradient, q_gradient, _, tau_gradient = out["gradient"]
    assert q_gradient.shape == tau_gradient.shape == (batch, n)
    assert np.abs(tau_gradient).min() > 0 and np.abs(chain_gradient.masses).max() > 0
    close("vmapped id(fd)", out["inverse_dynamics(forward_dynamics)"], taus)
    close("vmapped mass_matrix", out["mass_matrix"][3], fast_jit(mass_matrix)(chain, qs[3]))
    # The last member of the family has twice the masses.
    heavy = dataclasses.replace(chain, masses=2.0 * chain.masses)
    close("vmapped family of chains", out["family"][-1], fast_jit(mass_matrix)(heavy, qs[0]))


# ------------------------------------------------------------------ closed forms
def planar_quantities(chain, q, qd):
    return chain.mass_matrix(q), chain.fk(q), chain.coriolis_matrix(q, qd), chain.gravity(q)


@EXAMPLES
@given(seed=SEEDS)
def test_two_link_planar_closed_form(close, fast_jit, seed):
    rng = np.random.default_rng(seed)
    l1, l2 = rng.uniform(0.1, 1.0, 2)
    m1, m2 = rng.uniform(0.1, 3.0, 2)
    c1, c2 = rng.uniform(0.0, 1.0, 2) * (l1, l2)
    i1, i2 = rng.uniform(0.01, 0.3, 2)
    chain = planar_chain([l1, l2], [m1, m2], [c1, c2], [i1, i2])
    q1, q2 = q = rng.uniform(-np.pi, np.pi, 2)
    qd1, qd2 = qd = rng.normal(0.0, 2.0, 2)
    m, fk, c, g = fast_jit(planar_quantities)(chain, q, qd)

    m11 = i1 + i2 + m1 * c1**2 + m2 * (l1**2 + c2**2) + 2 * m2 * l1 * c2 * np.cos(q2)
    m12 = i2 + m2 * c2**2 + m2 * l1 * c2 * np.cos(q2)
    m22 = i2 + m2 * c2**2
    close("planar M", m, [[m11, m12], [m12, m22]])
    close(
        "planar fk",
        fk,
        [l1 * np.cos(q1) + l2 * np.cos(q1 + q2), l1 * np.sin(q1) + l2 * np.sin(q1 + q2), 0.0],
    )
    h = -m2 * l1 * c2 * np.sin(q2)
    close("planar C", c, [[h * qd2, h * (qd1 + qd2)], [-h * qd1, 0.0]])
    close("planar gravity", g, [0.0, 0.0])
    assert chain.ny == 2 and chain.task_axes == (0, 1)


def test_planar_chain_tensor_and_scalar_inertias_agree(close, fast_jit):
    q = np.array([0.3, -1.1, 0.7])
    scalar = planar_chain([1.0, 0.8, 0.5], [2.0, 1.0, 0.5], [0.5, 0.4, 0.2], [0.1, 0.05, 0.02])
    tensor = planar_chain(
        [1.0, 0.8, 0.5],
        [2.0, 1.0, 0.5],
        [0.5, 0.4, 0.2],
        np.array([0.1, 0.05, 0.02])[:, None, None] * np.eye(3),
    )
    close(
        "scalar vs tensor inertia",
        fast_jit(mass_matrix)(scalar, q),
        fast_jit(mass_matrix)(tensor, q),
    )


def frame_poses(chain, q):
    """Frame poses 0..n and fk."""
    frames = [chain.frame_pose(q, i) for i in range(chain.nq + 1)]
    return frames, chain.fk(q)


def test_frame_poses_of_a_planar_chain(close, fast_jit):
    chain = planar_chain([1.0, 0.8, 0.5], [2.0, 1.0, 0.5], [0.5, 0.4, 0.2], [0.1, 0.05, 0.02])
    q = np.array([0.3, -1.1, 0.7])
    frames, fk = fast_jit(frame_poses)(chain, q)
    expected_origins = [[0.0, 0.0], [np.cos(0.3), np.sin(0.3)]]
    expected_origins.append([np.cos(0.3) + 0.8 * np.cos(-0.8), np.sin(0.3) + 0.8 * np.sin(-0.8)])
    for i, origin in enumerate(expected_origins):
        rotation, position = frames[i]
        close(f"frame {i} origin", position[:2], origin)
        angle = np.sum(q[: i + 1])
        planar_rotation = [[np.cos(angle), -np.sin(angle)], [np.sin(angle), np.cos(angle)]]
        close(f"frame {i} rotation", rotation[:2, :2], planar_rotation)
    close("frame n is the tip", frames[3][1], fk)
    angles = np.cumsum(q)
    lengths = np.array([1.0, 0.8, 0.5])
    expected_fk = [lengths @ np.cos(angles), lengths @ np.sin(angles), 0.0]
    close("fk", fk, expected_fk)


# ------------------------------------------------------------------ errors
def chain_arguments(**changes):
    """Arguments of a valid 2-joint chain, with `changes`."""
    arguments = {
        "joint_types": (R, P),
        "axes": [[0.0, 0.0, 1.0], [1.0, 0.0, 0.0]],
        "placement_rotations": np.stack([np.eye(3)] * 2),
        "placement_translations": [[0.0, 0.0, 0.0], [0.5, 0.0, 0.0]],
        "masses": [1.0, 2.0],
        "coms": [[0.1, 0.0, 0.0], [0.2, 0.0, 0.0]],
        "inertias": np.stack([0.01 * np.eye(3)] * 2),
    }
    arguments.update(changes)
    return arguments


def _inertias(first):
    return np.stack([np.asarray(first, dtype=float), 0.01 * np.eye(3)])


def _rotations(first):
    return np.stack([np.asarray(first, dtype=float), np.eye(3)])


BAD_CHAINS = {
    "unknown joint type": ({"joint_types": (R, "spherical")}, "joint types must be one of"),
    "no joint": ({"joint_types": ()}, "at least one joint"),
    "axes shape": ({"axes": [[0.0, 0.0, 1.0]]}, r"axes must have shape \(2, 3\), got \(1, 3\)"),
    "masses shape": ({"masses": [1.0, 2.0, 3.0]}, r"masses must have shape \(2\)"),
    "coms shape": ({"coms": [0.1, 0.2]}, r"coms must have shape \(2, 3\)"),
    "inertias shape": ({"inertias": np.eye(3)}, r"inertias must have shape \(2, 3, 3\)"),
    "rotations shape": ({"placement_rotations": np.eye(3)}, "placement_rotations must have shape"),
    "translations shape": ({"placement_translations": [0.0, 0.0, 0.0]}, "placement_translations"),
    "NaN mass": ({"masses": [np.nan, 2.0]}, "masses must be finite"),
    "infinite mass": ({"masses": [np.inf, 2.0]}, "masses must be finite"),
    "NaN translation": (
        {"placement_translations": [[0.0, np.nan, 0.0], [0.5, 0.0, 0.0]]},
        "placement_translations must be finite",
    ),
    "infinite rotation": (
        {"placement_rotations": _rotations(np.diag([1.0, 1.0, np.inf]))},
        "placement_rotations must be finite",
    ),
    "NaN com": ({"coms": [[np.nan, 0.0, 0.0], [0.2, 0.0, 0.0]]}, "coms must be finite"),
    "negative mass": ({"masses": [-1.0, 2.0]}, "link masses must be non-negative"),
    "all massless": (
        {"masses": [0.0, 0.0], "inertias": np.zeros((2, 3, 3))},
        "positive sum",
    ),
    "massless with inertia": ({"masses": [0.0, 2.0]}, "zero mass but non-zero inertia"),
    "non-symmetric inertia": (
        {"inertias": _inertias([[0.01, 0.001, 0.0], [0.0, 0.01, 0.0], [0.0, 0.0, 0.01]])},
        r"inertias\[0\] must be symmetric",
    ),
    "indefinite inertia": (
        {"inertias": _inertias(np.diag([0.01, 0.01, -0.01]))},
        r"inertias\[0\] must be positive definite",
    ),
    "singular inertia": (
        {"inertias": _inertias(np.diag([0.01, 0.01, 0.0]))},
        r"inertias\[0\] must be positive definite",
    ),
    "non-unit axis": ({"axes": [[0.0, 0.0, 2.0], [1.0, 0.0, 0.0]]}, "unit vectors"),
    "zero axis": ({"axes": [[0.0, 0.0, 0.0], [1.0, 0.0, 0.0]]}, "unit vectors"),
    "reflection placement": (
        {"placement_rotations": _rotations(np.diag([1.0, 1.0, -1.0]))},
        "placement_rotations must be rotation matrices",
    ),
    "scaled placement": (
        {"placement_rotations": _rotations(2.0 * np.eye(3))},
        "placement_rotations must be rotation matrices",
    ),
    "sheared placement": (
        {"placement_rotations": _rotations([[1.0, 0.1, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]])},
        "placement_rotations must be rotation matrices",
    ),
    "reflection tip": ({"tip_rotation": -np.eye(3)}, "tip_rotation must be rotation matrices"),
    "tip translation shape": ({"tip_translation": [0.0, 0.0]}, "tip_translation must have"),
    "lower > upper": ({"lower": [-1.0, 0.5], "upper": [1.0, 0.2]}, r"lower <= upper; joints \[1\]"),
    "NaN lower limit": ({"lower": [np.nan, 0.0]}, "joint limits must not be NaN"),
    "NaN upper limit": ({"upper": [1.0, np.nan]}, "joint limits must not be NaN"),
    "limits shape": ({"lower": [0.0]}, r"lower must have shape \(2\)"),
    "negative friction": ({"friction": [0.1, -0.1]}, "friction must be non-negative"),
    "NaN friction": ({"friction": [0.1, np.nan]}, "friction must be finite"),
    "friction shape": ({"friction": [0.1]}, r"friction must have shape \(2\)"),
    "NaN gravity": ({"gravity_vector": [0.0, np.nan, -9.81]}, "gravity_vector must be finite"),
    "gravity shape": ({"gravity_vector": [0.0, -9.81]}, r"gravity_vector must have shape \(3\)"),
    "task axis 3": ({"task_axes": (0, 3)}, "task_axes must be a non-empty subset"),
    "no task axis": ({"task_axes": ()}, "task_axes must be a non-empty subset"),
}


@pytest.mark.parametrize("case", list(BAD_CHAINS))
def test_invalid_chain_is_refused(case):
    changes, match = BAD_CHAINS[case]
    with pytest.raises(ValueError, match=match):
        Chain(**chain_arguments(**changes))


def test_valid_chain_arguments_are_accepted():
    chain = Chain(**chain_arguments())
    assert (chain.nq, chain.nx, chain.nu, chain.ny) == (2, 4, 2, 3)
    assert chain.inertial_parameters().shape == (22,)
    # A massless link with zero inertia is allowed (a spherical shoulder's inner links).
    Chain(**chain_arguments(masses=[0.0, 2.0], inertias=_inertias(np.zeros((3, 3)))))


@pytest.fixture(scope="module")
def two_joint_chain():
    return Chain(**chain_arguments())


BAD_CALLS = {
    "fk, q too long": (lambda c: c.fk(np.zeros(3)), r"q must have shape \(2\), got \(3,\)"),
    "fk, q scalar": (lambda c: c.fk(0.0), r"q must have shape \(2\), got \(\)"),
    "fk, NaN q": (lambda c: c.fk(np.array([0.0, np.nan])), "q must be finite"),
    "mass_matrix, q 2-D": (lambda c: c.mass_matrix(np.zeros((2, 1))), r"q must have shape \(2\)"),
    "jacobian, q short": (lambda c: c.jacobian(np.zeros(1)), r"q must have shape \(2\)"),
    "inverse_dynamics, q": (
        lambda c: c.inverse_dynamics(np.zeros(3), np.zeros(2), np.zeros(2)),
        r"q must have shape \(2\)",
    ),
    "inverse_dynamics, qd": (
        lambda c: c.inverse_dynamics(np.zeros(2), np.zeros(3), np.zeros(2)),
        r"qd must have shape \(2\)",
    ),
    "inverse_dynamics, qdd": (
        lambda c: c.inverse_dynamics(np.zeros(2), np.zeros(2), np.zeros(1)),
        r"qdd must have shape \(2\)",
    ),
    "forward_dynamics, tau": (
        lambda c: c.forward_dynamics(np.zeros(2), np.zeros(2), np.zeros(3)),
        r"tau must have shape \(2\)",
    ),
    "regressor, qdd": (
        lambda c: c.regressor(np.zeros(2), np.zeros(2), np.zeros(4)),
        r"qdd must have shape \(2\)",
    ),
    "frame_pose, index n + 1": (lambda c: c.frame_pose(np.zeros(2), 3), "frame index"),
    "frame_pose, index -(n + 2)": (lambda c: c.frame_pose(np.zeros(2), -4), "frame index"),
    "frame_pose, float index": (lambda c: c.frame_pose(np.zeros(2), 1.0), "frame index"),
    "external force shape": (
        lambda c: c.external_force_effect(np.zeros(4), np.zeros(2)),
        r"force must have shape \(3\)",
    ),
}


@pytest.mark.parametrize("case", list(BAD_CALLS))
def test_invalid_call_is_refused(two_joint_chain, case):
    call, match = BAD_CALLS[case]
    with pytest.raises(ValueError, match=match):
        call(two_joint_chain)


@pytest.mark.parametrize("index", [-1, -2, 4, 1.0])
def test_frame_index_outside_0_to_n_is_refused(index):
    chain = planar_chain([1.0, 0.8, 0.5], [2.0, 1.0, 0.5], [0.5, 0.4, 0.2], [0.1, 0.05, 0.02])
    with pytest.raises(ValueError, match=r"frame index must be an integer in \[0, 3\]"):
        chain.frame_pose(np.zeros(3), index)


def test_a_joint_that_moves_no_mass_is_refused():
    with pytest.raises(ValueError, match=r"joints \[1\] move no mass"):
        planar_chain([1.0, 1.0], [1.0, 0.0], [0.5, 0.5], [0.1, 0.0])


def test_numpy_joint_types_become_strings():
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        chain = Chain(**chain_arguments(joint_types=np.array([R, P])))
    assert all(type(t) is str for t in chain.joint_types)


BAD_PLANAR = {
    "no lengths": (([], [], [], []), "lengths must be a non-empty 1-D sequence"),
    "2-D lengths": (([[1.0]], [1.0], [0.5], [0.1]), "lengths must be a non-empty 1-D sequence"),
    "zero length": (([1.0, 0.0], [1.0, 1.0], [0.5, 0.5], [0.1, 0.1]), "lengths must be positive"),
    "coms shape": (([1.0, 1.0], [1.0, 1.0], [0.5], [0.1, 0.1]), r"coms must have shape \(2\)"),
    "inertias shape": (([1.0, 1.0], [1.0, 1.0], [0.5, 0.5], [0.1]), "inertias must have shape"),
    "negative mass": (([1.0, 1.0], [1.0, -1.0], [0.5, 0.5], [0.1, 0.1]), "non-negative"),
}


@pytest.mark.parametrize("case", list(BAD_PLANAR))
def test_invalid_planar_chain_is_refused(case):
    arguments, match = BAD_PLANAR[case]
    with pytest.raises(ValueError, match=match):
        planar_chain(*arguments)
