"""Tasks: what a controller must achieve, with target schedules."""

from __future__ import annotations

import equinox as eqx
import jax.numpy as jnp
import numpy as np
from jax import Array

from ._validate import check_finite, check_positive, is_concrete

SPACES = ("output", "joint")


class Task(eqx.Module):
    """A target schedule and a movement time.

    The target is piecewise: from `switch_times[k]` on (until the next switch)
    it is `targets[k] + velocities[k] (t - switch_times[k])`; a jump is a new
    segment, a moving target a segment with a velocity. `duration` is the
    movement time T the controller plans for after each switch. `space` says
    whether targets are task outputs y (e.g. the hand position) or joint
    positions q.

    Build tasks with `Task.reach`, `Task.jumps` or `Task.moving`. Batches of
    tasks are tasks whose arrays have a leading batch axis (`stack_tasks`).
    """

    targets: Array
    switch_times: Array
    velocities: Array
    duration: Array
    space: str = eqx.field(static=True, default="output")

    def __check_init__(self):
        if self.space not in SPACES:
            raise ValueError(f"task space must be one of {SPACES}, got {self.space!r}")
        if self.targets.ndim < 2 or self.switch_times.shape != self.targets.shape[:-1]:
            raise ValueError(
                "targets must be (segments, d) with switch_times (segments,); got "
                f"{self.targets.shape} and {self.switch_times.shape}"
            )
        if self.velocities.shape != self.targets.shape:
            raise ValueError(
                f"velocities must have the targets' shape {self.targets.shape}, "
                f"got {self.velocities.shape}"
            )
        for name in ("targets", "switch_times", "velocities", "duration"):
            check_finite(name, getattr(self, name))
        check_positive("duration", self.duration)
        if is_concrete(self.switch_times) and self.switch_times.ndim == 1:
            t = np.asarray(self.switch_times)
            if t[0] != 0 or np.any(np.diff(t) <= 0):
                raise ValueError(f"switch times must start at 0 and increase, got {t.tolist()}")

    @classmethod
    def reach(cls, target, duration: float, *, space: str = "output") -> Task:
        """Reach a fixed `target` in `duration` seconds."""
        target = jnp.atleast_1d(jnp.asarray(target, jnp.float64))
        return cls.jumps(target[None], [0.0], duration, space=space)

    @classmethod
    def jumps(cls, targets, times, duration: float, *, space: str = "output") -> Task:
        """Targets that jump: `targets[k]` from `times[k]` on (times[0] must be 0)."""
        targets = jnp.asarray(targets, jnp.float64)
        if targets.ndim != 2:
            raise ValueError(f"targets must be (segments, d), got shape {targets.shape}")
        return cls(
            targets,
            jnp.asarray(times, jnp.float64),
            jnp.zeros_like(targets),
            jnp.asarray(duration, jnp.float64),
            space,
        )

    @classmethod
    def moving(cls, start, velocity, duration: float, *, space: str = "output") -> Task:
        """A target moving from `start` at constant `velocity` [units/s]."""
        start = jnp.atleast_1d(jnp.asarray(start, jnp.float64))
        velocity = jnp.broadcast_to(jnp.asarray(velocity, jnp.float64), start.shape)
        return cls(
            start[None], jnp.zeros(1), velocity[None], jnp.asarray(duration, jnp.float64), space
        )

    @property
    def dim(self) -> int:
        return self.targets.shape[-1]

    def segment_at(self, t: Array) -> Array:
        """Index of the schedule segment in force at time t."""
        return jnp.maximum(jnp.searchsorted(self.switch_times, t, side="right") - 1, 0)

    def target_at(self, t: Array) -> Array:
        """The target at time t, shape (d,)."""
        k = self.segment_at(t)
        return self.targets[k] + self.velocities[k] * (t - self.switch_times[k])


def stack_tasks(tasks: list[Task]) -> Task:
    """A batch of tasks with equal schedules' shapes, stacked along a leading axis."""
    if not tasks or any(t.space != tasks[0].space for t in tasks):
        raise ValueError("stack_tasks needs a non-empty list of tasks of one space")
    arrays = [
        jnp.stack([getattr(t, f) for t in tasks])
        for f in ("targets", "switch_times", "velocities", "duration")
    ]
    return Task(*arrays, tasks[0].space)


def stack_reaches(targets, duration: float, *, space: str = "output") -> Task:
    """A batch of reaches to fixed targets (batch, d), each in `duration` seconds.

    The task that `stack_tasks([Task.reach(t, duration) for t in targets])` builds,
    made from the arrays at once: fast for large batches, and traceable (the
    targets may be a jit argument).

    Raises ValueError unless the targets are (batch, d) with batch >= 1.
    """
    targets = jnp.asarray(targets, jnp.float64)
    if targets.ndim != 2 or targets.shape[0] == 0:
        raise ValueError(f"targets must be (batch, d) with batch >= 1, got shape {targets.shape}")
    batch, dim = targets.shape
    return Task(
        targets[:, None, :],
        jnp.zeros((batch, 1)),
        jnp.zeros((batch, 1, dim)),
        jnp.full((batch,), duration, jnp.float64),
        space,
    )
