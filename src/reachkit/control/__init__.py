"""Controllers: pure (init, step) modules of (controller state, x, t), in one
sub-package per family.

- `baselines`: joint PD, computed torque, feedback linearization, open loop;
- `optimal`: fixed-final-state LQ, minimum jerk;
- `primitives`: the Nori-Frezza motion primitives.
- `compose`: cascades (a reference tracked by an inner controller), multi-rate
  loops and the Todorov-Li-Pan hierarchy (high level v(y, t), low level u(v, x)).

The names used most are re-exported here.
"""

from ._controller import AbstractController as AbstractController
from .baselines import ComputedTorque as ComputedTorque
from .baselines import ConstantControl as ConstantControl
from .baselines import IOLinearizingController as IOLinearizingController
from .baselines import JointPD as JointPD
from .baselines import io_linearization as io_linearization
from .baselines import state_linearizing_torque as state_linearizing_torque
from .baselines.computed_torque import ComputedTorqueTracker as ComputedTorqueTracker
from .baselines.pd import JointPDTracker as JointPDTracker
from .compose import AbstractInnerController as AbstractInnerController
from .compose import AbstractLowLevel as AbstractLowLevel
from .compose import AbstractOuterController as AbstractOuterController
from .compose import Cascade as Cascade
from .compose import InverseDynamicsLowLevel as InverseDynamicsLowLevel
from .compose import MinimumJerkReference as MinimumJerkReference
from .compose import MotionReference as MotionReference
from .compose import MultiRate as MultiRate
from .compose import hierarchy as hierarchy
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
from .primitives import TimeScaledTaskController as TimeScaledTaskController
