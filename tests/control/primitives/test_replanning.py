"""The primitive controllers follow a task's target schedule: at a jump they restart
the primitives from the current state, x0 := x(t), t0 := t, with the combinators of the
new target (Note 1's primitives Phi^k(x(t0), x(t), t - t0)), and reach it at t0 + T.

Every controller is rolled out in continuous time (`primitive_rollouts`, beside this file:
the plan of the segment in force at every RK4 stage, the jump on the step grid) with a
jump at mid-movement. Step lengths are powers of two, so the jump time, t - t0 and the arrival
time t0 + T are exact in binary and a re-planned movement repeats a fresh controller's
arithmetic.
"""

from __future__ import annotations

from dataclasses import dataclass

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest

import reachkit  # noqa: F401  (enables float64)
from primitive_rollouts import planned_rollout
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
STEPS = 128  # RK4 steps per movement: dt = T / 128 = 2^-8 s (2^-9 s at alpha = 2)
JUMP = STEPS // 2  # the target jumps at mid-movement, on the step grid
HORIZON = JUMP + STEPS  # the rollout ends when the re-planned movement does
ROUND_OFF = 1e-12  # [rad, rad/s]: the same arithmetic (bit-identical seen)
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
    to (fixed, or moving with `velocity`), and the bound on the reach error at the end.
    """

    controller: object
    plant: object
    space: str
    x0: tuple
    first: tuple
    second: tuple
    velocity: tuple
    tolerance: float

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

# Tolerances. Feedforward minimum-energy primitives on the exact model make the joint
# acceleration of the linearized chain affine in t, so q is cubic and RK4 exact:
# round-off only (1e-14 seen, 1e-12 asserted). Task-space primitives make the hand, not
# the joints, cubic: the joint motion RK4 integrates is not polynomial and its global
# error is O(dt^4): test_task_primitives measures 1e-7 at dt = 5 ms (and the fourth
# order), so <= 4e-8 at dt = 3.9 ms (the time-scaled run at 1.95 ms is the same run in
# normalized time); 4e-9 to 6e-9 seen, 1e-7 asserted.
EXACT, RK4_TASK = 1e-12, 1e-7
CASES = {
    "chain": lambda: Case(
        ChainPrimitives(ARM, T), ARM, **JOINT, velocity=JOINT_VELOCITY, tolerance=EXACT
    ),
    "time_scaled": lambda: Case(
        TimeScaledController(ARM, TimeScaledPrimitives(ENERGY), 2.0),
        ARM,
        **JOINT,
        velocity=JOINT_VELOCITY,
        tolerance=EXACT,
    ),
    "parameter_invariant": lambda: Case(
        ParameterInvariantPrimitives(_vertices(), T).for_chain(GROWN),
        GROWN,
        **JOINT,
        velocity=JOINT_VELOCITY,
        tolerance=EXACT,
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
        tolerance=RK4_TASK,
    ),
    "time_scaled_task": lambda: Case(
        TimeScaledTaskController(ARM, TimeScaledPrimitives(ENERGY), 2.0),
        ARM,
        **HAND,
        **HAND_TARGETS,
        tolerance=RK4_TASK,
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
    jump, never = JUMP * duration / STEPS, 2 * HORIZON * duration / STEPS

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
    return planned_rollout(controller, plant, x0, task, dt, HORIZON)


def _case_runs(run, name: str):
    """The case and its rollouts (HORIZON + 1, nx) as NumPy, keyed as `_tasks`."""
    case = CASES[name]()
    tasks = _tasks(case)
    dt = jnp.asarray(case.movement_time / STEPS)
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


@pytest.mark.parametrize("name", CASE_PARAMS)
def test_before_the_jump_the_run_is_the_single_target_run(runs, name):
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
            states[key][JUMP:], states[fresh][: STEPS + 1], rtol=0, atol=ROUND_OFF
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
    np.testing.assert_allclose(
        _task_state(case, states["jump"][-1]), rest, rtol=0, atol=case.tolerance
    )
    np.testing.assert_allclose(
        _task_state(case, states["jump_moving"][-1]), intercept, rtol=0, atol=case.tolerance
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
    case = Case(controller, ARM, **JOINT, velocity=JOINT_VELOCITY, tolerance=0.0)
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
    case = Case(controller, ARM, **JOINT, velocity=JOINT_VELOCITY, tolerance=0.0)
    tasks, dt = _tasks(case), T / STEPS
    x0 = jnp.asarray(case.x0)
    jump = np.asarray(simulate(ARM, controller, x0, tasks["jump"], dt, HORIZON).states)
    fresh = simulate(ARM, controller, jnp.asarray(jump[JUMP]), tasks["fresh"], dt, HORIZON)
    np.testing.assert_allclose(jump[JUMP:], fresh.states[: STEPS + 1], rtol=0, atol=ROUND_OFF)
