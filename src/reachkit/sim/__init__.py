"""Rollouts of a controller on a plant: integrators, noise, force pulses, target schedules,
and the continuous-time reference they are checked against."""

from ..plants.discretization import INTEGRATORS as INTEGRATORS
from ..plants.discretization import plant_step as plant_step
from ..plants.discretization import rk4_step as rk4_step
from ..task import Task as Task
from ..task import stack_tasks as stack_tasks
from .reference import closed_loop_reference as closed_loop_reference
from .reference import reference_solution as reference_solution
from .simulate import ForcePulse as ForcePulse
from .simulate import Trajectory as Trajectory
from .simulate import simulate as simulate
from .simulate import simulate_batch as simulate_batch
