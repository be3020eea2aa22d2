"""Controllers: pure (init, step) modules of (controller state, x, t), in one
sub-package per family.

- `baselines`: joint PD, computed torque, feedback linearization, open loop;
- `optimal`: fixed-final-state LQ, minimum jerk;
- `primitives`: the Nori-Frezza motion primitives.

The names used most are re-exported here.
"""

from ._controller import AbstractController as AbstractController
from .baselines import ComputedTorque as ComputedTorque
from .baselines import ConstantControl as ConstantControl
from .baselines import IOLinearizingController as IOLinearizingController
from .baselines import JointPD as JointPD
from .baselines import io_linearization as io_linearization
from .baselines import state_linearizing_torque as state_linearizing_torque
from .optimal import FixedFinalStateLQ as FixedFinalStateLQ
from .optimal import MinimumJerk as MinimumJerk
from .optimal import controllability_gramian as controllability_gramian
from .optimal import minimum_energy as minimum_energy
from .optimal import minimum_jerk as minimum_jerk
from .primitives import ChainPrimitives as ChainPrimitives
from .primitives import ParameterInvariantPrimitives as ParameterInvariantPrimitives
from .primitives import PrimitiveSet as PrimitiveSet
from .primitives import TaskPrimitiveController as TaskPrimitiveController
from .primitives import TimeScaledController as TimeScaledController
from .primitives import TimeScaledPrimitives as TimeScaledPrimitives
