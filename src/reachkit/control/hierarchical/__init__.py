"""Todorov, Li & Pan (2005): hierarchical control of redundant manipulators. The low
level u(v, x) gives the task parameters y = h(x) prescribed dynamics (section 3.1), with
predictive dynamics where u does not move y instantaneously (section 3.2)."""

from .compatibility import drift_jacobian as drift_jacobian
from .compatibility import euler_step_matrix as euler_step_matrix
from .compatibility import implicit_step_matrix as implicit_step_matrix
from .compatibility import predictive_dynamics as predictive_dynamics
from .compatibility import step_matrix as step_matrix
