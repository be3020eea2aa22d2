"""Metrics and derived quantities of trajectories and postures.

Every function is pure ``jax.numpy``: it jits, and a batch is ``jax.vmap(fn)``.
The measures of a sampled force field (`fields`: direction change, angle to the
convergence point, its Jacobian there) work on NumPy arrays. The convergence
analysis of the multi-referential controller (`convergence`: batched reaches, failure
classification, eq. (36) residuals) returns NumPy arrays.
The structured-variability analyses (`variability`: uncontrolled manifold, Fig. 3
path-resampled positional variance) work on batches of trials, and the measures of
activation maps (`muscle_activity`) on NumPy arrays.
"""

from .convergence import ConvergenceResult as ConvergenceResult
from .convergence import convergence_sweep as convergence_sweep
from .convergence import random_problems as random_problems
from .convergence import spurious_fixed_point_residual as spurious_fixed_point_residual
from .fields import angle_to_convergence_point as angle_to_convergence_point
from .fields import centre_jacobian as centre_jacobian
from .fields import field_over_grid as field_over_grid
from .fields import operational_space_field as operational_space_field
from .fields import pairwise_direction_change as pairwise_direction_change
from .fields import primitive_field as primitive_field
from .kinematics import jacobian_condition as jacobian_condition
from .kinematics import joint_limit_margin as joint_limit_margin
from .muscle_activity import brake_fraction as brake_fraction
from .muscle_activity import map_similarity as map_similarity
from .trajectory import VelocityProfile as VelocityProfile
from .trajectory import control_energy as control_energy
from .trajectory import endpoint_error as endpoint_error
from .trajectory import integrated_squared_jerk as integrated_squared_jerk
from .trajectory import path_length as path_length
from .trajectory import straightness as straightness
from .trajectory import tangential_velocity as tangential_velocity
from .trajectory import velocity_profile as velocity_profile
from .variability import PathVariance as PathVariance
from .variability import UCMVariance as UCMVariance
from .variability import arc_length_times as arc_length_times
from .variability import path_variance as path_variance
from .variability import resample_path as resample_path
from .variability import sample_at as sample_at
from .variability import ucm_variance as ucm_variance
