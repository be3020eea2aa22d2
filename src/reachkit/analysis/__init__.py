"""Metrics and derived quantities of trajectories and postures.

Every function is pure ``jax.numpy``: it jits, and a batch is ``jax.vmap(fn)``.
"""

from .kinematics import jacobian_condition as jacobian_condition
from .kinematics import joint_limit_margin as joint_limit_margin
from .trajectory import VelocityProfile as VelocityProfile
from .trajectory import control_energy as control_energy
from .trajectory import endpoint_error as endpoint_error
from .trajectory import integrated_squared_jerk as integrated_squared_jerk
from .trajectory import path_length as path_length
from .trajectory import straightness as straightness
from .trajectory import tangential_velocity as tangential_velocity
from .trajectory import velocity_profile as velocity_profile
