"""Baseline controllers of rigid-body plants: joint PD, computed torque along a
minimum-jerk reference, feedback linearization (input-state and input-output) and
open loop. The seeds compare their controllers against these."""

from .computed_torque import ComputedTorque as ComputedTorque
from .feedback_linearization import IOLinearizingController as IOLinearizingController
from .feedback_linearization import io_linearization as io_linearization
from .feedback_linearization import state_linearizing_torque as state_linearizing_torque
from .kinematic_redundancy import joint_velocity as joint_velocity
from .kinematic_redundancy import kinematic_torque as kinematic_torque
from .open_loop import ConstantControl as ConstantControl
from .operational_space import hierarchical_torque as hierarchical_torque
from .operational_space import operational_space_torque as operational_space_torque
from .pd import JointPD as JointPD
from .pd import inertia_scaled_gains as inertia_scaled_gains
from .resolved_rate import ResolvedRate as ResolvedRate
from .siso_linearization import io_linearizing_control as io_linearizing_control
from .siso_linearization import iterated_lie_derivative as iterated_lie_derivative
from .siso_linearization import lie_derivative as lie_derivative
from .siso_linearization import plant_fields as plant_fields
from .siso_linearization import relative_degree as relative_degree
