"""Optimal control: the controllability Gramian and fixed-final-state LQ problems
(minimum energy, minimum jerk) and minimum-jerk reference trajectories; finite-horizon
LQR (discrete and continuous time) and LQG with control-multiplicative noise."""

from .box_qp import BoxQPSolution as BoxQPSolution
from .box_qp import box_qp as box_qp
from .ilqg import AbstractCost as AbstractCost
from .ilqg import ILQGController as ILQGController
from .ilqg import ILQGOptions as ILQGOptions
from .ilqg import ILQGSolution as ILQGSolution
from .ilqg import ReachingCost as ReachingCost
from .ilqg import ilqg as ilqg
from .ilqg_batch import ilqg_batch as ilqg_batch
from .lq import FixedFinalStateLQ as FixedFinalStateLQ
from .lq import MinimumJerk as MinimumJerk
from .lq import controllability_gramian as controllability_gramian
from .lq import integrator_chain as integrator_chain
from .lq import minimum_energy as minimum_energy
from .lqg import Moments as Moments
from .lqg import Rollouts as Rollouts
from .lqg import expected_cost as expected_cost
from .lqg import moments as moments
from .lqg import multiplicative_noise as multiplicative_noise
from .lqg import sample_rollouts as sample_rollouts
from .lqr import ContinuousLQRSolution as ContinuousLQRSolution
from .lqr import DiscreteLQ as DiscreteLQ
from .lqr import LQRSolution as LQRSolution
from .lqr import StationaryLQR as StationaryLQR
from .lqr import continuous_lqr as continuous_lqr
from .lqr import discrete_lqr as discrete_lqr
from .lqr import stationary_lqr as stationary_lqr
from .minimum_jerk import minimum_jerk as minimum_jerk
from .observed_lqg import ObservedLQGSolution as ObservedLQGSolution
from .observed_lqg import ObservedMoments as ObservedMoments
from .observed_lqg import ObservedRollouts as ObservedRollouts
from .observed_lqg import PartiallyObservedLQ as PartiallyObservedLQ
from .observed_lqg import observed_lqg as observed_lqg
from .observed_lqg import observed_moments as observed_moments
from .observed_lqg import optimal_controller as optimal_controller
from .observed_lqg import optimal_filter as optimal_filter
from .observed_lqg import sample_observed as sample_observed
