"""Todorov, Li & Pan (2005): hierarchical control of redundant manipulators. The low
level u(v, x) gives the task parameters y = h(x) prescribed dynamics (section 3.1), with
predictive dynamics where u does not move y instantaneously (section 3.2); high-level
models fitted to the plant (section 3.3) and high-level controllers: LQ on a linear model
(eq. 59) and the implicit method (eq. 37, iLQG on the augmented plant)."""

from .compatibility import drift_jacobian as drift_jacobian
from .compatibility import euler_step_matrix as euler_step_matrix
from .compatibility import implicit_step_matrix as implicit_step_matrix
from .compatibility import predictive_dynamics as predictive_dynamics
from .compatibility import step_matrix as step_matrix
from .fitting import BasisDynamics as BasisDynamics
from .fitting import DynamicsFit as DynamicsFit
from .fitting import HandModel as HandModel
from .fitting import LeastSquaresFit as LeastSquaresFit
from .fitting import fit_dynamics as fit_dynamics
from .fitting import fit_hand_model as fit_hand_model
from .fitting import fit_quadratic_cost as fit_quadratic_cost
from .fitting import hand_force as hand_force
from .fitting import hand_model_data as hand_model_data
from .fitting import least_squares_fit as least_squares_fit
from .fitting import passive_mismatch as passive_mismatch
from .fitting import refit as refit
from .fitting import task_rates as task_rates
from .high_level import LQHighLevel as LQHighLevel
from .high_level import composed_gain as composed_gain
from .high_level import integrator_lqr_gain as integrator_lqr_gain
from .implicit import AugmentedPlant as AugmentedPlant
from .implicit import ImplicitHierarchy as ImplicitHierarchy
from .implicit import LowLevelCost as LowLevelCost
from .implicit import implicit_commands as implicit_commands
from .low_level import AbstractHighLevelDynamics as AbstractHighLevelDynamics
from .low_level import HierarchicalLowLevel as HierarchicalLowLevel
from .low_level import LinearHighLevelDynamics as LinearHighLevelDynamics
from .low_level import point_mass_dynamics as point_mass_dynamics
from .low_level import second_order_dynamics as second_order_dynamics
from .low_level import velocity_command_dynamics as velocity_command_dynamics
from .qp import QPSolution as QPSolution
from .qp import box_qp_with_equality as box_qp_with_equality
from .redundancy import least_cost_control as least_cost_control
from .redundancy import mixed_cost_control as mixed_cost_control
from .redundancy import null_space_basis as null_space_basis
from .redundancy import potential_control as potential_control
from .redundancy import weighted_pseudo_inverse as weighted_pseudo_inverse
