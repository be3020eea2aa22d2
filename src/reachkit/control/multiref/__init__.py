"""Hersch & Billard 2008: reaching with multi-referential dynamical systems.

Seed: ../shared/seeds/hersch-billard-2008-multireferential-reaching.txt. Two VITE
dynamical systems, one on the joint angles theta and one on the end-effector
position x, kept coherent (x = K(theta)) by a weighted projection; target
redundancy, joint-limit avoidance and robustness to singularities.

Seed map (the experiments are in `reachkit.experiments.hersch_billard`):

- Eq. (3), the VITE model (section 2.2.1), continuous form:
  `reachkit.control.multiref.vite.Vite.acceleration`, `reachkit.control.multiref.vite.Vite.field`;
  its stability, no-overshoot and critical-damping conditions (Fig. 1):
  `reachkit.control.multiref.vite.Vite.is_stable`,
  `reachkit.control.multiref.vite.Vite.overshoots`,
  `reachkit.control.multiref.vite.Vite.continuous_overshoots`,
  `reachkit.control.multiref.vite.Vite.critical_beta`.
- Eqs. (19)-(22), the discrete VITE of each sub-system (section 3.5):
  `reachkit.control.multiref.vite.Vite.desired_velocity`; eq. (25) for one VITE
  alone: `reachkit.control.multiref.vite.Vite.step`, `reachkit.control.multiref.vite.Vite.rollout`.
- Eqs. (6)-(14), coherence enforcement (section 3.3; eq. (14) proved in the
  Appendix): `reachkit.control.multiref.coherence.coherence` (form="eq13" or "eq14");
  eq. (6)'s norm: `reachkit.control.multiref.coherence.weighted_norm`; eq. (29), the
  damped least-squares special case (corrected: the seed's product is undefined for
  n != m): `reachkit.control.multiref.coherence.damped_least_squares`.
- Eq. (28), joint-limit avoidance by weight modulation (section 3.6, Fig. 4):
  `reachkit.control.multiref.weights.joint_limit_modulation`,
  `reachkit.control.multiref.weights.inverse_joint_weights`; the link-length scaling
  of the joint weights: `reachkit.control.multiref.weights.lever_lengths`.
- Eqs. (31)-(32), robustness to singularities (section 3.7):
  `reachkit.control.multiref.coherence.jm_sharp`,
  `reachkit.control.multiref.weights.jm_condition_number`,
  `reachkit.control.multiref.weights.jm_condition_bound`.
- Section 3.4, target configuration redundancy: the target manifold
  `reachkit.control.multiref.target_manifold.TargetManifold` (analytic for the 4-DOF
  arm, `reachkit.control.multiref.target_manifold.analytic_manifold` over the swivel
  angle by `reachkit.plants.inverse_kinematics.hoap2_inverse_kinematics`; numerical
  for any chain, `reachkit.control.multiref.target_manifold.numerical_manifold`),
  the closest sample `reachkit.control.multiref.target_manifold.initial_target`,
  eqs. (18)/(27) `reachkit.control.multiref.target_manifold.update_target_configuration`,
  and the drift guard `reachkit.control.multiref.target_manifold.guarded_target_update`.
- Eqs. (19)-(27), the controller of section 3.5 (two coherent VITEs, theta_T on the
  target manifold): `reachkit.control.multiref.controller.MultiReferential`, its state
  `reachkit.control.multiref.controller.MultirefState`, one step
  `reachkit.control.multiref.controller.MultiReferential.step` =
  `reachkit.control.multiref.controller.MultiReferential.retarget` (section 3.4's
  re-initialization on drift or a target displacement: locally
  `reachkit.control.multiref.controller.MultiReferential.project` by
  `reachkit.control.multiref.target_manifold.project_to_manifold`, globally
  `reachkit.control.multiref.controller.MultiReferential.resample`) then
  `reachkit.control.multiref.controller.MultiReferential.advance` (eqs. 19-27, with
  eq. (27) kept inside the joint box:
  `reachkit.control.multiref.target_manifold.box_constrained_target_update`);
  `reachkit.control.multiref.controller.MultiReferential.rollout`,
  `reachkit.control.multiref.controller.MultiReferential.reach`.
- Section 3.3's weights in a length unit (W_x^-1 = I and gamma in rad^2 per unit^2):
  `reachkit.control.multiref.controller.MultiReferential.length_unit`,
  `reachkit.control.multiref.controller.MultiReferential.weights`.
- Section 3.8, the slowly decaying gamma:
  `reachkit.control.multiref.controller.MultiReferential.gamma_decay`.
- Section 3.9, the default inputs (last target, current configuration, rest):
  `reachkit.control.multiref.controller.MultiReferential.default_target`.
- Sections 3.9 and 4, online use at a 20 Hz command rate interpolated to 1 kHz:
  `reachkit.control.multiref.planner.MultirefPlanner` (in a cascade with
  `reachkit.control.compose.LinearInterpolation`), and the streaming API
  `reachkit.control.multiref.planner.CommandStream`.
- Sections 3.7 and 5.3, the Moore-Penrose resolved-rate baseline:
  `reachkit.control.baselines.resolved_rate.ResolvedRate`.
- Sections 3.8 and 5.1, convergence and spurious attractors (eqs. 33-36):
  `reachkit.analysis.convergence.convergence_sweep`,
  `reachkit.analysis.convergence.spurious_fixed_point_residual`,
  `reachkit.analysis.convergence.rest_residual_bound`.
"""

from .coherence import coherence as coherence
from .coherence import damped_least_squares as damped_least_squares
from .coherence import jm_sharp as jm_sharp
from .coherence import weighted_norm as weighted_norm
from .controller import MultiReferential as MultiReferential
from .controller import MultirefState as MultirefState
from .kinematic import KinematicController as KinematicController
from .planner import CommandStream as CommandStream
from .planner import MultirefPlanner as MultirefPlanner
from .target_manifold import GuardedUpdate as GuardedUpdate
from .target_manifold import TargetManifold as TargetManifold
from .target_manifold import analytic_manifold as analytic_manifold
from .target_manifold import box_constrained_target_update as box_constrained_target_update
from .target_manifold import closest_sample as closest_sample
from .target_manifold import guarded_target_update as guarded_target_update
from .target_manifold import initial_target as initial_target
from .target_manifold import numerical_manifold as numerical_manifold
from .target_manifold import project_to_manifold as project_to_manifold
from .target_manifold import target_velocity as target_velocity
from .target_manifold import update_target_configuration as update_target_configuration
from .vite import Vite as Vite
from .weights import inverse_joint_weights as inverse_joint_weights
from .weights import jm_condition_bound as jm_condition_bound
from .weights import jm_condition_number as jm_condition_number
from .weights import joint_limit_modulation as joint_limit_modulation
from .weights import lever_lengths as lever_lengths
