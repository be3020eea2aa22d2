"""Chain dynamics and simulation steps: reachkit (jit + vmap) against Pinocchio.

For each model and batch size, on the same random states:
- dynamics: mass matrix + bias forces per state; Pinocchio: crba + nonLinearEffects;
- step: one simulated step per state (a joint PD law, semi-implicit Euler:
  one forward dynamics, plus the recorded output and target), measured over a
  rollout; Pinocchio: one `aba` call per state, the forward dynamics alone
  (the PD law and the integration left out in its favour).
Ratios are reachkit / Pinocchio per state: below 1 means reachkit is faster.
The growth exponent is the slope of log(cost) against log(n) for the planar
chains.
"""

from __future__ import annotations

from dataclasses import dataclass

import jax
import jax.numpy as jnp
import numpy as np
import pinocchio as pin

from ..control import JointPD
from ..plants import Chain, load_urdf, nori_frezza_arm, planar_family
from ..plants.urdf import example_robot_urdf, to_pinocchio
from ..sim import Task, simulate_batch
from .timing import best_time

STEPS = 20  # rollout length over which a step is timed


@dataclass(frozen=True)
class Row:
    model: str
    n: int
    batch: int
    ours_dynamics: float  # s per state
    pin_dynamics: float
    ours_step: float
    pin_step: float


def models(quick: bool) -> list[tuple[str, Chain]]:
    """The benchmarked chains: the Nori-Frezza arm, a 7-DOF robot, planar chains."""
    panda = load_urdf(
        example_robot_urdf("panda_description/urdf/panda.urdf"), "panda_hand", lock_branches=True
    )
    sizes = (2, 5, 10, 20) if quick else (2, 3, 5, 10, 20, 30, 50)
    return [("nori_frezza_arm", nori_frezza_arm()), ("panda (URDF)", panda)] + [
        (f"planar_family({n})", planar_family(n)) for n in sizes
    ]


def _states(n: int, batch: int, seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    return rng.uniform(-np.pi, np.pi, (batch, n)), rng.uniform(-1.0, 1.0, (batch, n))


def _pinocchio_times(chain: Chain, q: np.ndarray, qd: np.ndarray) -> tuple[float, float]:
    """Pinocchio per-state seconds for crba + nonLinearEffects, and for aba."""
    model, _ = to_pinocchio(chain)
    data = model.createData()
    zero = np.zeros(chain.nq)
    count = min(len(q), 512)

    def dynamics():
        for i in range(count):
            pin.crba(model, data, q[i])
            pin.nonLinearEffects(model, data, q[i], qd[i])

    def step():
        for i in range(count):
            pin.aba(model, data, q[i], qd[i], zero)

    return best_time(dynamics) / count, best_time(step) / count


def _our_times(chain: Chain, q: np.ndarray, qd: np.ndarray) -> tuple[float, float]:
    """reachkit per-state seconds for mass matrix + bias, and for one simulated step."""
    batch = len(q)
    qj, qdj = jnp.asarray(q), jnp.asarray(qd)
    dynamics = jax.jit(jax.vmap(lambda a, b: (chain.mass_matrix(a), chain.bias(a, b))))
    t_dyn = best_time(lambda: dynamics(qj, qdj)) / batch
    x0 = jnp.concatenate([qj, qdj], -1)
    controller = JointPD(chain, kp=10.0, kd=1.0, gravity_compensation=False)
    task = Task.reach(jnp.zeros(chain.nq), 1.0, space="joint")

    def rollout():
        return simulate_batch(
            chain, controller, x0, task, 1e-3, STEPS, integrator="semi_implicit"
        ).states

    t_step = best_time(rollout, repeats=3, number=1) / (batch * STEPS)
    return t_dyn, t_step


def measure(quick: bool = False, batches: tuple[int, ...] = (1, 4096)) -> list[Row]:
    rows = []
    for name, chain in models(quick):
        for batch in batches:
            q, qd = _states(chain.nq, batch)
            pin_dyn, pin_step = _pinocchio_times(chain, q, qd)
            ours_dyn, ours_step = _our_times(chain, q, qd)
            rows.append(Row(name, chain.nq, batch, ours_dyn, pin_dyn, ours_step, pin_step))
    return rows


def growth_exponent(rows: list[Row], batch: int, field: str) -> float:
    """Slope of log(cost) against log(n) over the planar chains at one batch size."""
    planar = [r for r in rows if r.model.startswith("planar") and r.batch == batch]
    n = np.log([r.n for r in planar])
    cost = np.log([getattr(r, field) for r in planar])
    return float(np.polyfit(n, cost, 1)[0])
