"""Motion primitives (spinal fields), Nori & Frezza 2005.

The seed (seeds/nori-frezza-2005-motion-primitives.txt) item by item, each with the
fully qualified symbol that implements it; tests/test_seed_maps.py imports every name
below, so the map fails its test when code moves without it.

Sections 2-3: definitions, the reaching problem and its lower bound

- eq. (1), the chain M(q) qdd + C(q, qd) qd + N(q, qd) = u:
  `reachkit.plants.AbstractMechanicalPlant`, `reachkit.plants.chain.Chain.inverse_dynamics`,
  `reachkit.plants.chain.Chain.forward_dynamics`.
- eqs. (2)-(3), Mussa-Ivaldi & Bizzi's time-varying feedback on the current state: not
  implemented (the model the seed replaces, section 2.2.2).
- Definition 1, a motion primitive Phi^k(x0, x, t):
  `reachkit.control.primitives.chain_primitives.ChainPrimitives.primitives`,
  `reachkit.control.primitives.primitive_set.PrimitiveSet.primitives`.
- Definition 2 and eq. (4), u = sum_k lambda_k Phi^k:
  `reachkit.control.primitives.chain_primitives.ChainPrimitives.control`.
- Note 1, primitives started at t0, Phi^k(x(t0), x(t), t - t0) (re-planning at target
  jumps): `reachkit.control.primitives.chain_primitives.replan_at_switch`.
- Problem 1 and eq. (5), reaching any x_f from any x0 in T:
  `reachkit.control.primitives.chain_primitives.ChainPrimitives`.
- Notes 2-5: remarks and notation, nothing to implement (Note 3's t0 = 0 is the default
  start of every primitive controller; Note 5 points to Appendix B).
- Lemma 1, eqs. (6)-(7), and Prop. 1, K >= n for Problem 1: a proof, no symbol; the
  bound is visible in `reachkit.control.primitives.task_primitives.affine_hull_primitive_set`
  (K <= n affinely independent primitives reach only their affine hull).

Section 4: linear systems

- eq. (8), z' = A z + B v: `reachkit.plants.linear.LinearPlant`.
- eq. (9), v = sum_k lambda_k(z_f) phi^k(z0, z, t):
  `reachkit.control.primitives.primitive_set.PrimitiveSet.control`.
- eq. (10), feedforward primitives zeta^k(z0, t) reaching z_f^k:
  `reachkit.control.primitives.primitive_set.PrimitiveSet.feedforward`.
- Prop. 2 and eqs. (11)-(12), minimum-energy control plus a free term w with 0 -> 0:
  `reachkit.control.optimal.lq.minimum_energy`, the Gramian W_T
  `reachkit.control.optimal.lq.controllability_gramian`, the free term
  `reachkit.control.primitives.primitive_set.FreeTerm`.
- Prop. 3 and eqs. (13)-(14), superposition with combinators that sum to one:
  `reachkit.control.primitives.primitive_set.PrimitiveSet.trajectory`; its proof,
  Appendix C, eqs. (52)-(61), has no symbol of its own.
- Prop. 4 and eqs. (15)-(16), the combinator system:
  `reachkit.control.primitives.combinators.affine_combinators`; eq. (16), the combination
  of feedforward primitives: `reachkit.control.primitives.primitive_set.PrimitiveSet.control`
  of a set without feedback, e.g.
  `reachkit.control.primitives.primitive_set.feedforward_primitives`.
- Prop. 5 and eq. (17), the solvability condition:
  `reachkit.control.primitives.combinators.check_solvability`,
  `reachkit.control.primitives.combinators.affine_dimension`; eq. (18), the differences
  z_f^k - z_f^K: `reachkit.control.primitives.task_primitives.affine_hull_basis`.
- eq. (19), lambda = Lambda^-1 [z_f; 1] (minimum norm for K > n + 1):
  `reachkit.control.primitives.combinators.affine_combinators`, Lambda
  `reachkit.control.primitives.combinators.combinator_matrix`; for a placement of n + 1
  points `reachkit.control.primitives.convergence_points.combinators`.
- Note 6, nonnegative combinators inside the convex hull:
  `reachkit.control.primitives.primitive_set.PrimitiveSet.nonnegative_combinators`.
- eqs. (20)-(21), fixed-final-state LQ: `reachkit.control.optimal.lq.FixedFinalStateLQ`.
- eq. (22), v* = H1(t) z0 + H2(t) z_f:
  `reachkit.control.optimal.lq.AbstractFixedFinalState.gains`,
  `reachkit.control.optimal.lq.AbstractFixedFinalState.control`.
- eq. (23), zeta^k = H1 z0 + H2 z_f^k:
  `reachkit.control.primitives.primitive_set.PrimitiveSet.feedforward`.
- eqs. (24)-(26), feedback on the nominal trajectory: eq. (24)
  `reachkit.control.primitives.primitive_set.PrimitiveSet.control`, eq. (25)
  `reachkit.control.primitives.primitive_set.PrimitiveSet.trajectory` (each z_d^k:
  `reachkit.control.primitives.primitive_set.PrimitiveSet.nominal`), eq. (26)
  `reachkit.control.primitives.primitive_set.PrimitiveSet.primitives`, a constant G
  `reachkit.control.primitives.primitive_set.ConstantGain`.
- Note 7 and eq. (27), the error dynamics eta' = (A + B G) eta:
  `reachkit.control.primitives.error_dynamics.zoh_error_map`,
  `reachkit.control.primitives.error_dynamics.terminal_error`; the time-varying
  fixed-final-state gain `reachkit.control.optimal.lq.FixedFinalStateLQ.feedback_gain`,
  `reachkit.control.primitives.primitive_set.TerminalGain`,
  `reachkit.control.primitives.primitive_set.terminal_gain`.

Section 5: kinematic chains

- eq. (28), u = M(q) v + C qd + N:
  `reachkit.control.baselines.feedback_linearization.state_linearizing_torque`.
- eq. (29), the double integrator qdd = v:
  `reachkit.control.baselines.feedback_linearization.linearized_state_system`,
  `reachkit.control.optimal.lq.integrator_chain`,
  `reachkit.control.optimal.lq.double_integrator_problem`.
- section 5.1, Phi^k = M(q) phi^k + C qd + N and their superposition:
  `reachkit.control.primitives.chain_primitives.ChainPrimitives`, the n + 1 basis points
  `reachkit.control.primitives.chain_primitives.basis_convergence_points`.
- Prop. 6 and eq. (30), time-scaled primitives on a chain:
  `reachkit.control.primitives.time_scaling.TimeScaledController`.
- eq. (31), the parameters p of a chain: `reachkit.plants.chain.Chain.inertial_parameters`.
- Prop. 7 and eq. (32), parameter-invariant primitives:
  `reachkit.control.primitives.parameter_invariant.ParameterInvariantPrimitives`,
  `reachkit.control.primitives.parameter_invariant.ParameterInvariantPrimitives.control`.
- Note 8, only mu(p) changes:
  `reachkit.control.primitives.parameter_invariant.ParameterInvariantPrimitives.for_chain`.

Section 6: task-oriented primitives

- Definition 3 and Problem 2, eq. (33):
  `reachkit.control.primitives.task_primitives.TaskPrimitiveController`; the "trivial
  solution": `reachkit.control.primitives.task_primitives.trivial_solution`,
  `reachkit.control.primitives.task_primitives.inverse_kinematics_state`.
- Prop. 8, K >= 2p for Problem 2: a proof, no symbol; shown by
  `reachkit.control.primitives.task_primitives.affine_hull_primitive_set`, and K = 2p + 1
  solves it: `reachkit.control.primitives.task_primitives.task_primitive_set`.
- eq. (34), u = alpha(x) v + beta(x):
  `reachkit.control.baselines.feedback_linearization.io_linearization`,
  `reachkit.control.baselines.feedback_linearization.io_linearizing_torque`.
- eq. (35), y'' = v with z = [y; y']:
  `reachkit.control.baselines.feedback_linearization.linearized_output_system`,
  `reachkit.control.baselines.feedback_linearization.output_state`.
- eq. (36), Phi^k = alpha(x) phi^k + beta(x):
  `reachkit.control.primitives.task_primitives.AbstractTaskOrientedController.linearizing_torque`.
- Note 9, time-scaled task primitives:
  `reachkit.control.primitives.time_scaling.TimeScaledTaskController`.
- Note 10, redundant tasks (an extra task y_hat driven to zero, or null-space damping):
  `reachkit.control.baselines.feedback_linearization.SecondaryTask`,
  `reachkit.control.baselines.feedback_linearization.io_linearization`.

Section 7: optimal positioning of the convergence points

- Note 11, |det Lambda^-1| = 1:
  `reachkit.control.primitives.convergence_points.normalize_placement`.
- eq. (37), e = sum_k lambda_k Delta_k:
  `reachkit.control.primitives.convergence_points.convergence_error`.
- Prop. 9 and eq. (38), E[e e^T] = Sigma_Delta E[lambda^T lambda]:
  `reachkit.control.primitives.convergence_points.error_covariance`,
  `reachkit.control.primitives.convergence_points.expected_combinator_energy`; eq. (39)
  and Appendix F, the minimum-variance simplex:
  `reachkit.control.primitives.convergence_points.optimal_convergence_points`,
  `reachkit.control.primitives.convergence_points.minimum_combinator_energy`.
- Notes 12-13, any orthogonal image and translate of the optimum:
  `reachkit.control.primitives.convergence_points.optimal_convergence_points` (its
  rotation and center), `reachkit.control.primitives.convergence_points.same_up_to_orthogonal`.

Section 8: the simulated human arm

- Fig. 1 and Table 1, the 2-link planar arm: `reachkit.plants.models.nori_frezza_arm`.
- Table 2, M(q) and C(q, qd): `reachkit.plants.chain.Chain.mass_matrix`,
  `reachkit.plants.chain.Chain.coriolis_matrix` (the printed coefficients are half those
  of Table 1: see `reachkit.plants.models.nori_frezza_arm`); the printed tables beside
  their derivation, with the seed's errata as seed checks (Tables 2-5, eqs. (42), (59),
  Appendix D's prose): the experiment `reachkit.experiments.nori_frezza.nf_tables.NFTables`.
- Table 3, h, J, alpha, beta: `reachkit.plants.chain.Chain.fk`,
  `reachkit.plants.chain.Chain.output_jacobian`,
  `reachkit.control.baselines.feedback_linearization.io_linearization` (the printed beta
  is wrong: `reachkit.experiments.nori_frezza.nf_tables.NFTables`).
- Table 4 and eq. (40), three minimum-jerk primitives and the gain G:
  `reachkit.control.primitives.primitive_set.table4_primitives`,
  `reachkit.control.primitives.primitive_set.TABLE4_CONVERGENCE_POINTS`,
  `reachkit.control.primitives.primitive_set.TABLE4_GAIN`,
  `reachkit.control.optimal.lq.MinimumJerk`; the minimum-energy set of section 8:
  `reachkit.control.primitives.task_primitives.minimum_energy_primitives`.
- eqs. (41)-(42), u = sum_k lambda_k(y_f) Phi^k with Table 4's Lambda:
  `reachkit.control.primitives.task_primitives.TaskPrimitiveController` on
  `reachkit.control.primitives.primitive_set.table4_primitives`.
- Fig. 2, reaching with minimum-energy and minimum-jerk primitives:
  `reachkit.experiments.nori_frezza.nf_fig2.NFFig2`.
- eq. (43) and Fig. 3, the force field of a primitive:
  `reachkit.analysis.fields.primitive_field`, `reachkit.analysis.fields.field_over_grid`;
  the experiment `reachkit.experiments.nori_frezza.nf_fig3.NFFig3`.
- Fig. 4 and Table 5, the optimal convergence points:
  `reachkit.control.primitives.convergence_points.table5_points`; the experiment
  `reachkit.experiments.nori_frezza.nf_fig4_table5.NFFig4Table5`.
- Experiments without a figure of the seed: Prop. 6,
  `reachkit.experiments.nori_frezza.nf_timescale.NFTimescale`; Prop. 7 and Note 8,
  `reachkit.experiments.nori_frezza.nf_growth.NFGrowth`; section 4.2 and Note 7 under
  disturbances, `reachkit.experiments.nori_frezza.nf_robustness.NFRobustness`.

Section 9: locomotion

- eqs. (44)-(45) and Fig. 5, primitives of the shape r with combinators of the group
  variable g: not implemented (the seed states it as future work).

Appendices

- Appendix A and eq. (46), the superposition of force fields:
  `reachkit.analysis.fields.primitive_field` (each F^k),
  `reachkit.analysis.fields.operational_space_field`.
- Appendix B, Prop. 10 and eqs. (47)-(51), basis controls that are not primitives: no
  symbol of its own (a counterexample); its controls are H2(t) b^k of
  `reachkit.control.optimal.lq.AbstractFixedFinalState.gains`, and
  tests/control/primitives/test_appendices.py checks it.
- Appendix C, eqs. (52)-(61): the proof of Prop. 3 (above); eq. (59)'s e^{AT} for e^{At}
  is a seed check of `reachkit.experiments.nori_frezza.nf_tables.NFTables`.
- Appendix D, eqs. (62)-(63) and the combinator matrix equation:
  `reachkit.control.primitives.time_scaling.TimeScaledPrimitives`, eq. (62)
  `reachkit.control.primitives.time_scaling.TimeScaledPrimitives.scaled_direct`, eq. (63)
  `reachkit.control.primitives.time_scaling.TimeScaledPrimitives.control`, the matrix
  `reachkit.control.primitives.time_scaling.time_scaled_combinator_matrix` and its
  solution `reachkit.control.primitives.time_scaling.time_scaled_combinators`, the
  seed's choice `reachkit.control.primitives.time_scaling.seed_time_scales`,
  `reachkit.control.primitives.time_scaling.seed_convergence_points`, the extra
  primitive `reachkit.control.primitives.time_scaling.TimeScaledPrimitives.chain_primitives`;
  the states (62) drives z0 to,
  `reachkit.control.primitives.time_scaling.TimeScaledPrimitives.scaled_nominal`, against
  the typos of the prose around (62): `reachkit.experiments.nori_frezza.nf_tables.NFTables`.
- Appendix E, eqs. (64)-(65), dynamics linear in the parameters: the regressor
  `reachkit.plants.chain.Chain.regressor`, the coordinates theta
  `reachkit.control.primitives.parameter_invariant.dynamics_coordinates`, the vertices
  `reachkit.control.primitives.parameter_invariant.spanning_vertices`, mu(p)
  `reachkit.control.primitives.parameter_invariant.ParameterInvariantPrimitives.parameter_combinators`.
- Appendix F: the proof of Prop. 9 (above).
"""

from .chain_primitives import ChainPrimitives as ChainPrimitives
from .combinators import affine_combinators as affine_combinators
from .error_dynamics import terminal_error as terminal_error
from .error_dynamics import zoh_error_map as zoh_error_map
from .parameter_invariant import ParameterInvariantPrimitives as ParameterInvariantPrimitives
from .primitive_set import PrimitiveSet as PrimitiveSet
from .task_primitives import TaskPrimitiveController as TaskPrimitiveController
from .time_scaling import TimeScaledController as TimeScaledController
from .time_scaling import TimeScaledPrimitives as TimeScaledPrimitives
from .time_scaling import TimeScaledTaskController as TimeScaledTaskController
