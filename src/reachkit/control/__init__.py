"""Controllers: pure functions of (controller state, x, t)."""

from ._controller import AbstractController as AbstractController
from .minimum_jerk import minimum_jerk as minimum_jerk
from .open_loop import ConstantControl as ConstantControl
from .operational import ComputedTorque as ComputedTorque
from .pd import JointPD as JointPD
