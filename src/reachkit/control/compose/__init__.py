"""Composition of controllers: cascades, multi-rate loops and the Todorov-Li-Pan
hierarchy, each one `AbstractController` that `simulate` runs.

- `Cascade(outer, inner)`: an outer controller's reference (a `MotionReference`,
  or a command v) tracked by an inner controller; trackers are
  `reachkit.control.JointPDTracker` and `ComputedTorqueTracker`, a reference
  generator `MinimumJerkReference`;
- `MultiRate(outer, every=k)`: the outer level stepped every k plant steps, its
  reference held in between (Hersch-Billard: 20 Hz on a 1 kHz plant, k = 50);
  `LinearInterpolation(tracker)` turns held `CommandSegment`s into a linearly
  interpolated position stream (the robot's 1 kHz interface, section 4);
- `hierarchy(high_level, low_level)`: Todorov-Li-Pan's high level v(y, t) on a low
  level u(v, x) with task parameters y = h(x) (`AbstractLowLevel`,
  `InverseDynamicsLowLevel`).
"""

from .cascade import AbstractInnerController as AbstractInnerController
from .cascade import AbstractOuterController as AbstractOuterController
from .cascade import Cascade as Cascade
from .cascade import CascadeState as CascadeState
from .hierarchy import AbstractLowLevel as AbstractLowLevel
from .hierarchy import InverseDynamicsLowLevel as InverseDynamicsLowLevel
from .hierarchy import hierarchy as hierarchy
from .minimum_jerk_reference import MinimumJerkReference as MinimumJerkReference
from .minimum_jerk_reference import MinimumJerkState as MinimumJerkState
from .multirate import CommandSegment as CommandSegment
from .multirate import LinearInterpolation as LinearInterpolation
from .multirate import MultiRate as MultiRate
from .multirate import MultiRateState as MultiRateState
from .multirate import interpolate as interpolate
from .reference import MotionReference as MotionReference
from .reference import task_space_state as task_space_state
