"""Motion primitives (spinal fields), Nori & Frezza 2005."""

from .chain_primitives import ChainPrimitives as ChainPrimitives
from .parameter_invariant import ParameterInvariantPrimitives as ParameterInvariantPrimitives
from .primitive_set import PrimitiveSet as PrimitiveSet
from .task_primitives import TaskPrimitiveController as TaskPrimitiveController
from .time_scaling import TimeScaledController as TimeScaledController
from .time_scaling import TimeScaledPrimitives as TimeScaledPrimitives
