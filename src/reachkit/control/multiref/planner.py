"""Online use of the multi-referential controller (Hersch-Billard sections 3.9 and 4).

On the robot, the controller integrates its joint trajectory and hands it to the
robot's interface at a fixed command rate (20 Hz); the interface interpolates the
commands linearly to a 1 kHz position stream for the on-board high-gain position
loop (section 4). Time: the seed's Fig. 10 says one controller step is about 7 ms
of real time, so a command period of 50 ms holds `steps_per_command` = 7 steps
(one step = 50 / 7 ms ~ 7.1 ms); a target velocity in m/s becomes m/step by that
step duration.

- `MultirefPlanner`: the controller as the outer level of a cascade (an
  `AbstractOuterController` emitting `CommandSegment`s). In a simulation,
  `Cascade(MultiRate(planner, every=k), LinearInterpolation(JointPDTracker(...)))`
  is the seed's architecture with k = command_period / plant dt (50 at 1 kHz).
- `CommandStream`: the same for a robot loop: construct once, then
  `command = stream.update(measured_state, target_or_None)` at the command rate;
  one compilation at the first call, none after.

Feedback. With `feedback=False` the controller runs on its own simulated
trajectory (the seed's implementation and Fig. 10); with `feedback=True` each
command starts from the measured configuration (and velocity, in rad/step), so a
perturbation of the arm (section 5.5, Fig. 16) enters the controller.
"""

from __future__ import annotations

from typing import Any

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jax import Array, lax

from ..._validate import check_finite, check_positive, check_shape
from ...task import Task
from ..compose.cascade import AbstractOuterController
from ..compose.multirate import CommandSegment
from .controller import MultirefState
from .kinematic import DEFAULT_INPUTS

#: The seed's command rate [s] (20 Hz, section 4) and steps per command (Fig. 10: a
#: step is about 7 ms).
COMMAND_PERIOD = 0.05
STEPS_PER_COMMAND = 7


class PlannerState(eqx.Module):
    """The planner's state: the controller's state, the task and the last command (n,)."""

    controller: MultirefState
    task: Task
    command: Array


class MultirefPlanner(AbstractOuterController):
    """The multi-referential controller as an outer level: y = [q, qd] -> CommandSegment.

    Fields: `controller` (a `MultiReferential`, or any `KinematicController` whose
    state has theta, theta_dot),
    `command_period` [s], `steps_per_command` (static), `feedback` (static, see the
    module docstring). The task must be an output-space task (hand targets [m]);
    its target velocity [m/s] is passed on per step.
    """

    controller: Any
    command_period: float = eqx.field(default=COMMAND_PERIOD, static=True)
    steps_per_command: int = eqx.field(default=STEPS_PER_COMMAND, static=True)
    feedback: bool = eqx.field(default=False, static=True)

    def __check_init__(self):
        check_positive("command_period", self.command_period)
        if not (isinstance(self.steps_per_command, int) and self.steps_per_command >= 1):
            raise ValueError(
                f"steps_per_command must be a positive integer, got {self.steps_per_command!r}"
            )

    @property
    def step_duration(self) -> float:
        """Real time of one controller step [s]: command_period / steps_per_command."""
        return self.command_period / self.steps_per_command

    def init(self, y0: Array, task: Task) -> PlannerState:
        n = self.controller.chain.nq
        if task.space != "output":
            raise ValueError(f"MultirefPlanner needs an output-space task, got {task.space!r}")
        check_shape("the initial state [q, qd]", y0, (2 * n,))
        theta0 = jnp.clip(y0[:n], self.controller.lower, self.controller.upper)
        state = self.controller.init(theta0, task.target_at(jnp.zeros(())))
        return PlannerState(state, task, theta0)

    def reference(self, state: PlannerState, y: Array, t: Array):
        segment = state.task.segment_at(t)
        x_target = state.task.target_at(t)
        xd_target = state.task.velocities[segment] * self.step_duration
        inner = self.command(state.controller, y, x_target, xd_target)
        new = CommandSegment(state.command, inner.theta, t, jnp.asarray(self.command_period))
        return new, PlannerState(inner, state.task, inner.theta)

    def command(self, state, measured: Array, x_target: Array, xd_target: Array):
        """The controller state after one command period (`steps_per_command` steps
        toward x_target [m] moving at xd_target [m/step]), from the measured [q, qd]
        when `feedback`."""
        n = self.controller.chain.nq
        if self.feedback:
            theta = jnp.clip(measured[:n], self.controller.lower, self.controller.upper)
            state = eqx.tree_at(
                lambda s: (s.theta, s.theta_dot),
                state,
                (theta, measured[n:] * self.step_duration),
            )

        def one(k, state):
            return self.controller.step(state, x_target + k * xd_target, xd_target)

        return lax.fori_loop(0, self.steps_per_command, one, state)


class CommandStream:
    """A streaming controller for a robot loop (Hersch-Billard sections 3.9, 4).

    stream = CommandStream(planner, measured_state0, target0, default_input="last")
    command = stream.update(measured_state, target)   # every command period

    measured_state: [q, qd] (2n,) [rad, rad/s]; target: the hand target (m,) [m], or
    None when it is lost, in which case the default input of section 3.9 is used:
    "last" (the last target), "current" (hold the current hand position) or "rest"
    (reach the controller's rest posture's hand position). Returns the joint
    command (n,) [rad] for the end of the next command period. The jitted update
    is compiled once (at the first call; `compilations` counts them).
    """

    def __init__(self, planner: MultirefPlanner, measured_state0, target0, *, default_input="last"):
        if not isinstance(planner, MultirefPlanner):
            raise TypeError(f"planner must be a MultirefPlanner, got {type(planner).__name__}")
        if default_input not in DEFAULT_INPUTS:
            raise ValueError(
                f"default_input must be one of {DEFAULT_INPUTS}, got {default_input!r}"
            )
        self.planner = planner
        self.default_input = default_input
        self.compilations = 0
        n, m = planner.controller.chain.nq, planner.controller.chain.ny
        self._shapes = (2 * n,), (m,)
        measured = self._array("measured_state", measured_state0, self._shapes[0])
        target = self._array("target0", target0, self._shapes[1])
        theta0 = jnp.clip(measured[:n], planner.controller.lower, planner.controller.upper)
        self.state: MultirefState = planner.controller.init(theta0, target)
        self._update = jax.jit(self._counted_update)

    def _counted_update(self, state, measured, target, has_target):
        self.compilations += 1  # runs at trace time only
        x_target = jnp.where(
            has_target, target, self.planner.controller.default_target(state, self.default_input)
        )
        return self.planner.command(state, measured, x_target, jnp.zeros_like(x_target))

    def update(self, measured_state, target=None) -> np.ndarray:
        """The next joint command (n,) [rad]; see the class docstring."""
        measured = self._array("measured_state", measured_state, self._shapes[0])
        has_target = target is not None
        target = (
            jnp.zeros(self._shapes[1])
            if target is None
            else self._array("target", target, self._shapes[1])
        )
        self.state = self._update(self.state, measured, target, jnp.asarray(has_target))
        return np.asarray(self.state.theta)

    @staticmethod
    def _array(name: str, value, shape) -> Array:
        value = jnp.asarray(value, jnp.float64)
        check_shape(name, value, shape)
        check_finite(name, value)
        return value
