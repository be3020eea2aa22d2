"""Controllers: pure functions of (controller state, x, t), and the Nori-Frezza
primitives' building blocks (LQ problems, primitive sets, feedback linearization,
optimal convergence points)."""

from ._controller import AbstractController as AbstractController
from .chain_primitives import ChainPrimitives as ChainPrimitives
from .feedback_linearization import IOLinearizingController as IOLinearizingController
from .feedback_linearization import io_linearization as io_linearization
from .feedback_linearization import state_linearizing_torque as state_linearizing_torque
from .lq import FixedFinalStateLQ as FixedFinalStateLQ
from .lq import MinimumJerk as MinimumJerk
from .lq import controllability_gramian as controllability_gramian
from .lq import minimum_energy as minimum_energy
from .minimum_jerk import minimum_jerk as minimum_jerk
from .open_loop import ConstantControl as ConstantControl
from .operational import ComputedTorque as ComputedTorque
from .parameter_invariant import ParameterInvariantPrimitives as ParameterInvariantPrimitives
from .pd import JointPD as JointPD
from .primitives import PrimitiveSet as PrimitiveSet
from .task_primitives import TaskPrimitiveController as TaskPrimitiveController
from .time_scaling import TimeScaledController as TimeScaledController
from .time_scaling import TimeScaledPrimitives as TimeScaledPrimitives
