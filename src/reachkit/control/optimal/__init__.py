"""Optimal control: the controllability Gramian and fixed-final-state LQ problems
(minimum energy, minimum jerk) and minimum-jerk reference trajectories."""

from .lq import FixedFinalStateLQ as FixedFinalStateLQ
from .lq import MinimumJerk as MinimumJerk
from .lq import controllability_gramian as controllability_gramian
from .lq import integrator_chain as integrator_chain
from .lq import minimum_energy as minimum_energy
from .minimum_jerk import minimum_jerk as minimum_jerk
