"""Todorov-Li-Pan's two-level hierarchy (sections 1-3, Fig. 1) as a cascade.

The low level receives the plant state x, sends the high level the task
parameters y = h(x) (eq. (3)) and turns the high-level command v into the
plant's control u(v, x), designed so that y obeys prescribed dynamics
y' = f(y) + G(y) v (eqs. (6)-(7), e.g. eq. (11)). The high level sees only y and
t and issues v, with its own state. In reachkit:

- a low level is an `AbstractLowLevel`: `task_parameters(x)` is h and
  `control(v, x)` is u(v, x);
- a high level is an `AbstractOuterController` whose reference is the command v
  (`reference(state, y, t) -> (v, state)`);
- `hierarchy(high_level, low_level)` composes them into one controller: it is the
  `Cascade(high_level, low_level)`, the same loop as a planner over a tracker.
"""

from __future__ import annotations

import abc

from jax import Array

from ..._validate import check_shape
from ...plants import AbstractMechanicalPlant, check_mechanical
from ...task import Task
from .cascade import AbstractInnerController, AbstractOuterController, Cascade


class AbstractLowLevel(AbstractInnerController):
    """A low-level controller u(v, x) with task parameters y = h(x) (Todorov-Li-Pan 3.1).

    Subclasses give `task_parameters` (h, eq. (3)), `control` (u(v, x)) and the
    command dimension `nv`. The low level is an instantaneous feedback
    transformation: it has no state of its own (a subclass may keep one across steps,
    e.g. a QP's last active set to warm-start from, by overriding `init` and `track`).
    """

    @property
    @abc.abstractmethod
    def nv(self) -> int:
        """The dimension of the high-level command v."""

    @abc.abstractmethod
    def task_parameters(self, x: Array) -> Array:
        """y = h(x), the high-level state (Todorov-Li-Pan eq. (3))."""

    @abc.abstractmethod
    def control(self, v: Array, x: Array) -> Array:
        """The plant control u(v, x) (nu,) for the high-level command v (nv,)."""

    def init(self, x0: Array, task: Task) -> None:
        return None

    def track(self, state: None, x: Array, t: Array, reference: Array) -> tuple[Array, None]:
        return self.control(reference, x), state

    def check_reference(self, reference) -> None:
        name = type(self).__name__
        if not hasattr(reference, "shape") or not hasattr(reference, "dtype"):
            raise TypeError(
                f"{name} needs a high-level command v, an array of shape ({self.nv},), got "
                f"{type(reference).__name__}"
            )
        check_shape(f"the high-level command v of {name}", reference, (self.nv,))


def hierarchy(high_level: AbstractOuterController, low_level: AbstractLowLevel) -> Cascade:
    """The two-level controller of Todorov-Li-Pan Fig. 1: the high level v(y, t) on
    the low level's task parameters y = h(x), the low level's u(v, x) on the plant.

    Raises TypeError unless `low_level` is an `AbstractLowLevel` and `high_level`
    an `AbstractOuterController`.
    """
    if not isinstance(low_level, AbstractLowLevel):
        raise TypeError(f"low_level must be an AbstractLowLevel, got {type(low_level).__name__}")
    return Cascade(high_level, low_level)


class InverseDynamicsLowLevel(AbstractLowLevel):
    """u(v, x) = M(q) v + bias(q, qd): the commanded joint acceleration, qdd = v.

    The task parameters are the whole state, y = h(x) = x = [q, qd] (2 nq,), and
    the prescribed high-level dynamics y' = f(y) + G v (Todorov-Li-Pan eq. (6))
    are the double integrator f(y) = [qd; 0], G = [0; I]: the constraint of
    eq. (7), B(x) u = f + G v - a(x) with a = [qd; -M^-1 bias] and B = [0; M^-1],
    has this u as its unique solution. It is the input-to-state linearizing
    feedback of Nori-Frezza eq. (28) (Todorov-Li-Pan 4.1: feedback linearization
    as a special case). v [rad/s^2] (nq,), u [N m] (nq,), from the controller's
    `model` (exact when the model is the plant).
    """

    model: AbstractMechanicalPlant

    def __check_init__(self):
        check_mechanical("model", self.model)

    @property
    def nv(self) -> int:
        return self.model.nq

    def task_parameters(self, x: Array) -> Array:
        check_shape("x", x, (self.model.nx,))
        return x

    def control(self, v: Array, x: Array) -> Array:
        q, qd = x[: self.model.nq], x[self.model.nq :]
        return self.model.inverse_dynamics(q, qd, v)
