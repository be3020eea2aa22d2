"""Baseline controllers of rigid-body plants: joint PD, computed torque along a
minimum-jerk reference, feedback linearization (input-state and input-output) and
open loop. The seeds compare their controllers against these."""

from .computed_torque import ComputedTorque as ComputedTorque
from .feedback_linearization import IOLinearizingController as IOLinearizingController
from .feedback_linearization import io_linearization as io_linearization
from .feedback_linearization import state_linearizing_torque as state_linearizing_torque
from .open_loop import ConstantControl as ConstantControl
from .pd import JointPD as JointPD
from .pd import inertia_scaled_gains as inertia_scaled_gains
from .resolved_rate import ResolvedRate as ResolvedRate
