"""The primitive controllers follow a task's target schedule: at a jump they restart
the primitives from the current state, x0 := x(t), t0 := t, with the combinators of the
new target (Note 1's primitives Phi^k(x(t0), x(t), t - t0)), and reach it at t0 + T.

Every controller is rolled out in continuous time with a jump at mid-movement
(`primitive_rollouts`, beside this file: the adaptive reference, diffrax Dopri8 to 1e-12,
integrating the plan of the segment in force, re-planned at the jump, which is a saved
time). The laws are exact on their plants, so a reach's error at t_jump + T is the
reference's alone, and a re-planned movement equals a fresh controller started at the
jump's state to the reference's tolerance.
"""

from __future__ import annotations

from dataclasses import dataclass

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest

import reachkit  # noqa: F401  (enables float64)
from primitive_rollouts import planned_reference
from reachkit import plants
from reachkit.control.baselines.feedback_linearization import output_state
from reachkit.control.optimal.lq import integrator_chain, minimum_energy
from reachkit.control.primitives.chain_primitives import ChainPrimitives
from reachkit.control.primitives.parameter_invariant import ParameterInvariantPrimitives
from reachkit.control.primitives.task_primitives import (
    TaskPrimitiveController,
    task_primitive_set,
    workspace_convergence_points,
)
from reachkit.control.primitives.time_scaling import (
    TimeScaledController,
    TimeScaledPrimitives,
    TimeScaledTaskController,
)
from reachkit.sim import simulate
from reachkit.task import Task

T = 0.5  # the primitives' movement time [s]
SAMPLES = 8  # saved states per movement, every T / 8 (/ alpha): exact in binary
JUMP = SAMPLES // 2  # the target jumps at mid-movement, a saved time
HORIZON = JUMP + SAMPLES  # the rollout ends when the re-planned movement does
STEPS = 128  # `simulate`'s steps per movement, dt = 2^-8 s, in the test through it
ROUND_OFF = 1e-12  # [rad, rad/s]: the same arithmetic (bit-identical seen)
# [rad, rad/s] or [m, m/s]: the reference's error over a rollout, at most its steps
# (HORIZON = 12 intervals of at most MAX_STEPS = 16 steps: 192, enforced by
# planned_reference) times the per-step tolerance 1e-12 (1 + |x|) in the RMS norm (a
# component: sqrt(nx) = 2 times it), |x|_inf <= STATE_BOUND (enforced), times the error
# growth along the flow (< 5): 192 x 1e-12 x 17 x 2 x 5 = 3.3e-8. At t_jump + T only the
# re-planned movement's error is left: the plan starts from the state the reference
# reached at the jump.
STATE_BOUND = 16.0
REFERENCE = 3.3e-8
GAIN = np.hstack([-100.0 * np.eye(2), -20.0 * np.eye(2)])  # G = [-Kp I, -Kd I], eq. (26)

ARM = plants.get("nori_frezza_arm")
GROWN = plants.get("nori_frezza_arm", length_scale=(0.8, 0.9), mass_scale=(1.1, 0.7))


def _vertices():
    """Four grown arms whose dynamics affinely span the planar arm's (eq. (64): base
    parameters a1, a2, a3): each scale moves a different subset of them."""
    scales = [((1, 1), (1, 1)), ((0.6, 1), (1, 1)), ((1, 0.6), (1, 1)), ((1, 1), (0.6, 1))]
    return [plants.get("nori_frezza_arm", length_scale=ls, mass_scale=ms) for ls, ms in scales]


@dataclass(frozen=True)
class Case:
    """A controller on its plant, a start x0, the first target and the target it jumps
    to (fixed, or moving with `velocity`). Every controller's law is exact on its plant
    (the model is the plant, or the parameter-invariant set's chain), so one bound,
    REFERENCE, holds for all."""

    controller: object
    plant: object
    space: str
    x0: tuple
    first: tuple
    second: tuple
    velocity: tuple

    @property
    def movement_time(self) -> float:
        """T, or T / alpha for the time-scaled controllers [s]."""
        scaled = getattr(self.controller, "movement_time", None)
        return float(self.controller.T if scaled is None else scaled)


JOINT = {"space": "joint", "x0": (0.3, 1.2, 0.0, 0.0), "first": (1.0, 0.6), "second": (0.2, 1.0)}
JOINT_VELOCITY = (0.4, -0.3)  # [rad/s]
HAND = {"space": "output", "x0": (0.6, 1.7, 0.0, 0.0), "first": (-0.05, 0.55)}
HAND_TARGETS = {"second": (0.12, 0.42), "velocity": (0.1, -0.1)}  # [m], [m/s]
ENERGY = minimum_energy(*integrator_chain(2, 2), T)  # y'' = v or qdd = v, p = m = 2

CASES = {
    "chain": lambda: Case(ChainPrimitives(ARM, T), ARM, **JOINT, velocity=JOINT_VELOCITY),
    "time_scaled": lambda: Case(
        TimeScaledController(ARM, TimeScaledPrimitives(ENERGY), 2.0),
        ARM,
        **JOINT,
        velocity=JOINT_VELOCITY,
    ),
    "parameter_invariant": lambda: Case(
        ParameterInvariantPrimitives(_vertices(), T).for_chain(GROWN),
        GROWN,
        **JOINT,
        velocity=JOINT_VELOCITY,
    ),
    "task": lambda: Case(
        TaskPrimitiveController(
            ARM,
            task_primitive_set(
                2, T, convergence_points=workspace_convergence_points((0.0, 0.45), 0.1, 0.5)
            ),
        ),
        ARM,
        **HAND,
        **HAND_TARGETS,
    ),
    "time_scaled_task": lambda: Case(
        TimeScaledTaskController(ARM, TimeScaledPrimitives(ENERGY), 2.0),
        ARM,
        **HAND,
        **HAND_TARGETS,
    ),
}


#: The cases of the default run; the parameter-invariant and joint time-scaled ones
#: (ChainPrimitives' re-planning with other combinators) compile the longest: slow.
CASE_PARAMS = [
    pytest.param(name, marks=pytest.mark.slow)
    if name in ("time_scaled", "parameter_invariant")
    else name
    for name in CASES
]


def _tasks(case: Case) -> dict[str, Task]:
    """The task with the jump (to a fixed and to a moving target), the first target alone,
    and what a fresh controller started at the jump is given (the second target alone).

    A target alone is a schedule whose second segment starts after the rollout has
    ended: within it a single target, and the jump task's array shapes, so that one
    compilation serves every run (Task.reach itself is pinned by the other tests)."""
    duration, space = case.movement_time, case.space
    first, second = np.array([case.first, case.second])
    velocity, rest = np.asarray(case.velocity), np.zeros_like(first)
    jump, never = JUMP * duration / SAMPLES, 2 * HORIZON * duration / SAMPLES

    def schedule(targets, velocities, switch):
        return Task(
            jnp.asarray(targets),
            jnp.asarray(switch),
            jnp.asarray(velocities),
            jnp.asarray(duration),
            space,
        )

    return {
        "jump": schedule([first, second], [rest, rest], [0.0, jump]),
        "jump_moving": schedule([first, second], [rest, velocity], [0.0, jump]),
        "first": schedule([first, first], [rest, rest], [0.0, never]),
        "fresh": schedule([second, second], [rest, rest], [0.0, never]),
        "fresh_moving": schedule([second, second], [velocity, velocity], [0.0, never]),
    }


def _rollout(pair, x0, task, dt):
    controller, plant = pair
    return planned_reference(controller, plant, x0, task, dt, HORIZON, state_bound=STATE_BOUND)


def _case_runs(run, name: str):
    """The case and its rollouts (HORIZON + 1, nx) as NumPy, keyed as `_tasks`."""
    case = CASES[name]()
    tasks = _tasks(case)
    dt = jnp.asarray(case.movement_time / SAMPLES)
    pair = (case.controller, case.plant)
    x0 = jnp.asarray(case.x0)
    states = {key: np.asarray(run(pair, x0, tasks[key], dt)) for key in ("jump", "jump_moving")}
    states["first"] = np.asarray(run(pair, x0, tasks["first"], dt))
    for fresh, jump in (("fresh", "jump"), ("fresh_moving", "jump_moving")):
        states[fresh] = np.asarray(run(pair, jnp.asarray(states[jump][JUMP]), tasks[fresh], dt))
    return case, states


@pytest.fixture(scope="module")
def runs(fast_jit):
    """`runs(name)`: (case, rollouts), computed once a module; one compilation per
    controller and number of task segments."""
    run, cache = fast_jit(_rollout), {}

    def get(name: str):
        if name not in cache:
            cache[name] = _case_runs(run, name)
        return cache[name]

    return get


_output_state = eqx.filter_jit(output_state)


def _task_state(case: Case, x) -> np.ndarray:
    """What the task asks for of the state: x itself in joint space, z = [y, y']."""
    return np.asarray(x if case.space == "joint" else _output_state(case.plant, jnp.asarray(x)))


@pytest.mark.slow
@pytest.mark.parametrize("name", CASE_PARAMS)
def test_before_the_jump_the_run_is_the_single_target_run(runs, name):
    """Until the jump both runs integrate the same plan by the same compiled reference:
    the same arithmetic."""
    _, states = runs(name)
    for key in ("jump", "jump_moving"):
        np.testing.assert_allclose(
            states[key][: JUMP + 1], states["first"][: JUMP + 1], rtol=0, atol=ROUND_OFF
        )


@pytest.mark.parametrize("name", CASE_PARAMS)
def test_after_the_jump_the_run_is_a_fresh_controller_started_at_the_jump(runs, name):
    """From the jump on, the trajectory is that of a fresh controller given the jump's
    state at t = 0 and the second target alone (the times shifted by t_jump)."""
    _, states = runs(name)
    for key, fresh in (("jump", "fresh"), ("jump_moving", "fresh_moving")):
        np.testing.assert_allclose(
            states[key][JUMP:], states[fresh][: SAMPLES + 1], rtol=0, atol=2 * REFERENCE
        )


@pytest.mark.parametrize("name", CASE_PARAMS)
def test_the_jump_reaches_the_second_target_at_t_jump_plus_T(runs, name):
    """At t_jump + T the task state is the second target, at rest; for the moving
    second target it is where the target is then, with its velocity (interception).
    Mid-movement at the jump the first target had not been reached, and the first
    target's run misses the second."""
    case, states = runs(name)
    second, velocity = np.asarray(case.second), np.asarray(case.velocity)
    rest = np.concatenate([second, np.zeros_like(second)])
    intercept = np.concatenate([second + velocity * case.movement_time, velocity])
    np.testing.assert_allclose(_task_state(case, states["jump"][-1]), rest, rtol=0, atol=REFERENCE)
    np.testing.assert_allclose(
        _task_state(case, states["jump_moving"][-1]), intercept, rtol=0, atol=REFERENCE
    )
    first = np.concatenate([case.first, np.zeros_like(second)])
    assert np.abs(_task_state(case, states["jump"][JUMP]) - first).max() > 0.05
    assert np.abs(_task_state(case, states["first"][-1]) - rest).max() > 0.05


@eqx.filter_jit
def _steps(controller, state0, x, t_jump, second):
    """`step` just before the switch, at it, and later from the re-planned state; the
    plan's own control before the switch; a fresh plan's control and combinators."""
    before = controller.step(state0, x, t_jump - 1e-3)
    at = controller.step(state0, x, t_jump)
    later = controller.step(at[1], x + 0.1, t_jump + 0.1)
    planned = controller.planned_control(state0, x, t_jump - 1e-3)
    fresh = controller.control(x, x, 0.0, second), controller.combinators(second)
    return before, at, later, planned, fresh


def test_step_replans_at_the_switch_and_keeps_the_plan_between():
    """`step` = `planned_control` after `follow`: before the switch the state is kept;
    at the switch x0 := x, t0 := t and the combinators become the new target's, and the
    torque is the fresh primitives' at elapsed time 0; later the new plan is kept."""
    controller = ChainPrimitives(ARM, T, feedback=GAIN)
    case = Case(controller, ARM, **JOINT, velocity=JOINT_VELOCITY)
    task = _tasks(case)["jump"]
    state0 = controller.init(jnp.asarray(case.x0), task)
    t_jump, x = task.switch_times[1], jnp.array([0.5, 1.0, 0.8, -0.4])
    before, at, later, planned, (u_fresh, lam_fresh) = _steps(
        controller, state0, x, t_jump, jnp.asarray(case.second)
    )
    for old, kept in zip(jax.tree.leaves(state0), jax.tree.leaves(before[1]), strict=True):
        np.testing.assert_array_equal(old, kept)
    np.testing.assert_array_equal(before[0], planned)
    u, replanned = at
    assert int(replanned.segment) == 1 and float(replanned.t0) == float(t_jump)
    np.testing.assert_array_equal(replanned.x0, x)
    np.testing.assert_array_equal(replanned.combinators, lam_fresh)
    np.testing.assert_allclose(u, u_fresh, rtol=0, atol=ROUND_OFF)
    for new, kept in zip(jax.tree.leaves(replanned), jax.tree.leaves(later[1]), strict=True):
        np.testing.assert_array_equal(new, kept)


def test_a_single_segment_task_is_never_replanned():
    """One segment (a static shape) cannot switch: `follow` returns the state itself, so
    a single-target reach runs the plan's step alone, as before jumps were followed."""
    controller = ChainPrimitives(ARM, T)
    state = controller.init(jnp.asarray(JOINT["x0"]), Task.reach(JOINT["first"], T, space="joint"))
    assert controller.follow(state, jnp.zeros(4), 10 * T) is state


def test_simulate_replans_at_the_jump():
    """Through `simulate` (`step` at the start of each step, the control held over it):
    from the jump on, the rollout is a fresh controller's from the jump's state."""
    controller = ChainPrimitives(ARM, T, feedback=GAIN)
    case = Case(controller, ARM, **JOINT, velocity=JOINT_VELOCITY)
    tasks, dt, k_jump = _tasks(case), T / STEPS, STEPS // 2
    x0, horizon = jnp.asarray(case.x0), k_jump + STEPS
    jump = np.asarray(simulate(ARM, controller, x0, tasks["jump"], dt, horizon).states)
    fresh = simulate(ARM, controller, jnp.asarray(jump[k_jump]), tasks["fresh"], dt, horizon)
    np.testing.assert_allclose(jump[k_jump:], fresh.states[: STEPS + 1], rtol=0, atol=ROUND_OFF)
