"""Time-scaled task-oriented primitives (Nori & Frezza Note 9): Prop. 6's time-scaled
primitives (Appendix D, eqs. (62)-(63)) on the input-output linearized chain y'' = v
(eqs. (34)-(36)), `TimeScaledTaskController`. One fixed set of 2p + 2 primitives drives
the Table 1 arm's hand to z_f = [y_f, y'_f] in T / alpha for every alpha; re-planning
at target jumps is tested with the other primitive controllers (test_replanning).

Rollouts are continuous-time (`primitive_rollouts`: the adaptive reference, diffrax
Dopri8 to 1e-12, with the control at every instant), saved SAMPLES times per movement,
whatever its duration. The laws are exact on the arm's own model, so what is left at
T / alpha is the reference's error (REFERENCE).
"""

from __future__ import annotations

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest

import reachkit  # noqa: F401  (enables float64)
from primitive_rollouts import planned_reference
from reachkit import plants
from reachkit.control.baselines.feedback_linearization import io_linearization, output_state
from reachkit.control.optimal.lq import integrator_chain, minimum_energy
from reachkit.control.primitives.chain_primitives import ChainPrimitives
from reachkit.control.primitives.task_primitives import TaskPrimitiveController, task_primitive_set
from reachkit.control.primitives.time_scaling import (
    TimeScaledPrimitives,
    TimeScaledTaskController,
    normalize_state,
)
from reachkit.task import Task

T = 0.5  # the primitives' (unscaled) movement time [s]
SAMPLES = 8  # saved states per movement, every T / (8 alpha)
ALPHAS = (0.5, 1.0, 2.0)
GAIN = np.hstack([-100.0 * np.eye(2), -20.0 * np.eye(2)])  # G on the hand error [y, y']
ARM = plants.get("nori_frezza_arm")  # p = m = 2
PLANAR3 = plants.get("planar_family", n=3)  # p = 2 < m = 3
PRIMITIVES = TimeScaledPrimitives(minimum_energy(*integrator_chain(2, 2), T), feedback=GAIN)
X0 = np.array([0.6, 1.7, 0.3, -0.2])  # elbow bent, moving [rad, rad/s]
TARGETS = {  # z_f = [y_f, y'_f] [m, m/s] of the Table 1 arm, inside its workspace
    "rest": np.array([0.12, 0.42, 0.0, 0.0]),
    "moving": np.array([-0.05, 0.55, 0.1, -0.1]),
}
# [m, m/s] (z) or [rad, rad/s] (x): the reference's error over a movement, at most its
# steps (SAMPLES = 8 intervals of at most MAX_STEPS = 16 steps: 128, enforced by
# planned_reference) times the per-step tolerance 1e-12 (1 + |x|) in the RMS norm (a
# component: sqrt(nx) <= 2.5 times it), |x|_inf <= STATE_BOUND (enforced), times the
# error growth along the flow and into z (< 5): 128 x 1e-12 x 4.1 x 2.5 x 5 = 6.6e-9.
STATE_BOUND = 3.1
REFERENCE = 6.6e-9


def _reach_task(z_f, duration) -> Task:
    """The output task met at `duration` by z_f: a target at y_f - y'_f duration moving
    with y'_f (a fixed one when y'_f = 0)."""
    return Task.moving(z_f[:2] - z_f[2:] * duration, z_f[2:], duration)


def _scaled_run(pair, x0, z_f, alpha):
    """States (SAMPLES + 1, nx) under `TimeScaledTaskController(model, primitives, alpha)`
    toward z_f in T / alpha; alpha is traced (one compilation for every alpha)."""
    plant, model, primitives = pair
    controller = TimeScaledTaskController(model, primitives, alpha)
    duration = controller.movement_time
    task = _reach_task(z_f, duration)
    return planned_reference(
        controller, plant, x0, task, duration / SAMPLES, SAMPLES, state_bound=STATE_BOUND
    )


def _unscaled_run(pair, x0, z_f):
    """States (SAMPLES + 1, nx) under section 6.1.2's `TaskPrimitiveController` (a
    `PrimitiveSet` of 2p + 1 primitives, independent code) toward z_f in T."""
    plant, controller = pair
    return planned_reference(
        controller, plant, x0, _reach_task(z_f, T), T / SAMPLES, SAMPLES, state_bound=STATE_BOUND
    )


@pytest.fixture(scope="module")
def runs(fast_jit):
    """{(target, alpha): states} of the arm under the one set `PRIMITIVES`."""
    run = fast_jit(_scaled_run)
    return {
        (name, alpha): np.asarray(
            run((ARM, ARM, PRIMITIVES), jnp.asarray(X0), jnp.asarray(z_f), alpha)
        )
        for name, z_f in TARGETS.items()
        for alpha in ALPHAS
    }


_output_state = eqx.filter_jit(jax.vmap(output_state, in_axes=(None, 0)))


@pytest.mark.slow
@pytest.mark.parametrize("name", list(TARGETS))
def test_the_same_primitives_reach_the_hand_target_in_T_over_alpha(runs, name):
    """z(T / alpha) = z_f for alpha in {0.5, 1, 2}, a fixed target and a moving one (a
    nonzero final hand velocity), with `PRIMITIVES` unchanged: only the combinators
    lambda(z_f, alpha) differ."""
    z_f = TARGETS[name]
    for alpha in ALPHAS:
        z = np.asarray(_output_state(ARM, jnp.asarray(runs[name, alpha])))
        assert np.all(np.isfinite(z))
        np.testing.assert_allclose(z[-1], z_f, rtol=0, atol=REFERENCE, err_msg=f"alpha = {alpha}")
    combinators = [TimeScaledTaskController(ARM, PRIMITIVES, a).combinators(z_f) for a in ALPHAS]
    assert np.abs(combinators[0] - combinators[2]).max() > 0.1
    controllers = [TimeScaledTaskController(ARM, PRIMITIVES, a) for a in ALPHAS]
    assert all(c.primitives is PRIMITIVES for c in controllers)


@pytest.mark.slow
@pytest.mark.parametrize("name", list(TARGETS))
def test_the_run_is_the_unscaled_task_reach_time_compressed(runs, fast_jit, name):
    """Appendix D's observation through the output linearization: the run at alpha is
    the T-long reach of section 6.1.2's `TaskPrimitiveController` (2p + 1 primitives,
    the same G on z - z_d) between the velocity-rescaled states D_alpha x0, D_alpha z_f,
    compressed in time: q_alpha(t) = q_1(alpha t), qd_alpha(t) = alpha qd_1(alpha t).
    Sample k is the normalized time k T / SAMPLES in both runs; each is the exact law to
    the reference's error, so they agree to twice it, alpha + 1 times it on the scaled
    velocities."""
    reference = TaskPrimitiveController(ARM, task_primitive_set(2, T, feedback=GAIN))
    run = fast_jit(_unscaled_run)
    z_f = TARGETS[name]
    for alpha in (0.5, 2.0):
        unscaled = np.asarray(
            run(
                (ARM, reference),
                normalize_state(jnp.asarray(X0), alpha, 2),
                normalize_state(jnp.asarray(z_f), alpha, 2),
            )
        )
        scaled = runs[name, alpha]
        np.testing.assert_allclose(scaled[:, :2], unscaled[:, :2], rtol=0, atol=2 * REFERENCE)
        np.testing.assert_allclose(
            scaled[:, 2:], alpha * unscaled[:, 2:], rtol=0, atol=(1 + alpha) * REFERENCE
        )


def _probe(pair, x0, x, t, z_f, alpha):
    """The controller's torque at (x, t), eq. (34) of eq. (63)'s v, and eq. (36)'s
    task-oriented primitives Phi^k = alpha(x) phi^k + beta(x) weighted as Appendix D
    (K + 1 weights, sum one, the last primitive beta(x) alone)."""
    model, primitives = pair
    controller = TimeScaledTaskController(model, primitives, alpha)
    state = controller.init(x0, _reach_task(z_f, controller.movement_time))
    z0, z = output_state(model, x0), output_state(model, x)
    gain, bias = io_linearization(model, x)
    v = primitives.control(z0, z, t, z_f, alpha)
    phi = jnp.vstack([primitives.primitives(z0, z, alpha * t), jnp.zeros((1, 2))])
    weights = primitives.chain_combinators(z_f, alpha)
    superposed = weights @ (phi @ gain.T + bias)
    return controller.step(state, x, t)[0], gain @ v + bias, superposed, jnp.sum(weights)


def test_the_torque_is_eq34_of_eq63_and_a_superposition_of_eq36_primitives(fast_jit):
    rng = np.random.default_rng(3)
    x = jnp.asarray(X0 + rng.normal(scale=0.1, size=4))
    probe = fast_jit(_probe)
    for alpha in map(jnp.asarray, ALPHAS):
        t = 0.3 * T / alpha
        z_f = jnp.asarray(TARGETS["moving"])
        u, linearized, superposed, total = probe(
            (ARM, PRIMITIVES), jnp.asarray(X0), x, t, z_f, alpha
        )
        np.testing.assert_allclose(total, 1.0, atol=1e-12)
        np.testing.assert_allclose(u, linearized, rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(u, superposed, rtol=1e-10, atol=1e-10)
        assert np.abs(u).max() > 0.1


@pytest.mark.slow
def test_a_redundant_chain_reaches_with_null_space_damping(fast_jit):
    """planar_family(3), p = 2 < m = 3 (Note 10): the same construction with 2p + 2 = 6
    primitives on y'' = v reaches z_f in T / alpha, the null-space motion damped."""
    primitives = TimeScaledPrimitives(minimum_energy(*integrator_chain(2, 2), T), feedback=GAIN)
    controller = TimeScaledTaskController(PLANAR3, primitives, 2.0, null_damping=10.0)
    x0 = jnp.array([0.1, 0.8, 0.9, 0.3, -0.2, 0.4])
    z_f = jnp.array([0.5, 0.5, 0.1, -0.1])
    duration = float(controller.movement_time)

    def run(pair, x0, z_f):
        controller, plant = pair
        task = _reach_task(z_f, duration)
        return planned_reference(
            controller, plant, x0, task, duration / SAMPLES, SAMPLES, state_bound=STATE_BOUND
        )

    states = np.asarray(fast_jit(run)((controller, PLANAR3), x0, z_f))
    z_T = np.asarray(_output_state(PLANAR3, jnp.asarray(states[-1:])))[0]
    np.testing.assert_allclose(z_T, z_f, rtol=0, atol=REFERENCE)


def test_bad_inputs_are_refused():
    with pytest.raises(TypeError, match="TimeScaledPrimitives"):
        TimeScaledTaskController(ARM, ChainPrimitives(ARM, T), 1.0)
    three = TimeScaledPrimitives(minimum_energy(*integrator_chain(2, 3), T))
    with pytest.raises(ValueError, match="nq = 3.*p = 2"):
        TimeScaledTaskController(ARM, three, 1.0)
    for alpha in (0.0, -1.0, np.nan, [1.0, 2.0]):
        with pytest.raises(ValueError, match="alpha"):
            TimeScaledTaskController(ARM, PRIMITIVES, alpha)
    with pytest.raises(ValueError, match="p <= m"):
        TimeScaledTaskController(plants.get("planar_family", n=1), PRIMITIVES, 1.0)
    with pytest.raises(ValueError, match="not redundant"):
        TimeScaledTaskController(ARM, PRIMITIVES, 1.0, secondary=lambda q: q[:1])
    controller = TimeScaledTaskController(ARM, PRIMITIVES, 2.0)
    x0 = jnp.asarray(X0)
    with pytest.raises(ValueError, match="T / alpha"):
        controller.init(x0, Task.reach([0.1, 0.4], T))  # T, not T / alpha = 0.25 s
    with pytest.raises(ValueError, match="output-space task"):
        controller.init(x0, Task.reach([0.1, 0.4], T / 2, space="joint"))
    with pytest.raises(ValueError, match="x0"):
        controller.init(jnp.zeros(3), Task.reach([0.1, 0.4], T / 2))
    assert float(controller.movement_time) == 0.25
