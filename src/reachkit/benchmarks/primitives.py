"""Motion primitives (Nori & Frezza 2005) on the Table 1 arm: synthesis, control
step and a batch of reaches, each against a reference run in the same process.

- synthesis: building a `PrimitiveSet` (sections 4.1-4.2: the gains H1(t), H2(t)
  of eq. (22) behind the primitives of eq. (23)) for four problems on the
  4-state double integrator of the arm (eqs. (29), (35)): `FixedFinalStateLQ`
  with a random Q >= 0 and R = I, `minimum_energy` (Q = 0), `MinimumJerk(2, T)`
  (Table 4, `table4_primitives`) and `ChainPrimitives(model, T)` (section 5.1).
  Timed: the construction (steady state, the matrix exponential already
  compiled), the first jitted evaluation of all K primitives at one time
  (tracing + compilation), then the steady cost of that evaluation (eq. (26):
  the gains H1(t), H2(t), the nominal states and the feedback; for
  `ChainPrimitives` also M(q) and the bias of eq. (28)). Reference: one SciPy
  `expm` of the problem's Hamiltonian at one time, the numerical core every
  evaluation of eq. (22) needs (for minimum jerk the Hamiltonian of its
  triple-integrator problem).
- step: one simulated control step per state inside `simulate_batch` (dt = 1 ms,
  RK4 and semi-implicit Euler, batch 1 and 4096) for `ChainPrimitives` with
  feedback G = [-Kp I, -Kd I] and for `TaskPrimitiveController` with
  `table4_primitives(T)` (eqs. (36), (41)). References: `JointPD` in the same
  simulator (the ratio is the overhead of the primitives' law), and one
  Pinocchio `aba` call per state (the forward dynamics alone; RK4 needs four).
  Unlike reachkit.benchmarks.dynamics the whole rollout is jitted and returns its
  final states only: the per-call Python validation and dispatch of
  `simulate_batch` (milliseconds, which would swamp a 20-step rollout at batch 1)
  are left out of every simulated number here, JointPD's included.
- reaches: 100,000 reaches of the arm (10,000 with `--quick`), vmapped rollouts
  with `simulate_batch` from the nf-fig2 start state (q0 = (pi/4, pi/2) rad, at
  rest) to targets at random directions and radii 5-15 cm (`centre_out`, a
  `reachkit.tasks.CentreOut`), T = 0.5 s, dt = 1 ms, RK4, `TaskPrimitiveController`
  with Table 4's primitives. A full trajectory of
  100,000 x 500 steps does not fit comfortably in memory, so the batch runs in
  chunks (10 x 10,000) and keeps only the endpoint errors |y(T) - y_f|.
  Reference: the same control law as a plain loop (NumPy for the law, Pinocchio
  for the rigid-body quantities, RK4) on a few reaches, its per-reach time
  extrapolated to the batch. The law is written there in closed form: with
  combinators that sum to one and convergence points at rest, Table 4's
  primitives combine into v = a_d(t) + G (z - z_d(t)), z_d the Flash-Hogan
  quintic from y0 to y_f (Table 4's expressions), so that the reference also
  checks the library's primitives (its endpoints agree with the batch's).

Ratios are reachkit / reference: below 1 means reachkit is faster.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import jax
import jax.numpy as jnp
import numpy as np
import pinocchio as pin
import scipy.linalg

from .. import plants
from ..control import ChainPrimitives, FixedFinalStateLQ, JointPD, minimum_energy
from ..control.baselines.feedback_linearization import output_state
from ..control.optimal.lq import integrator_chain
from ..control.primitives.primitive_set import (
    TABLE4_CONVERGENCE_POINTS,
    TABLE4_GAIN,
    PrimitiveSet,
    table4_primitives,
)
from ..control.primitives.task_primitives import TaskPrimitiveController
from ..plants import Chain
from ..plants.urdf import to_pinocchio
from ..sim import Task, simulate_batch
from ..task import stack_reaches
from ..tasks import CentreOut
from .timing import best_time

MOVEMENT_TIME = 0.5  # s, T of every primitive set (nf-fig2's)
DT = 1e-3  # s
Q0 = (np.pi / 4, np.pi / 2)  # rad, the nf-fig2 start posture
RADII = (0.05, 0.15)  # m, range of the reach distances
STEPS = 20  # rollout length over which a control step is timed
#: Joint-space feedback G = [-Kp I, -Kd I] of `ChainPrimitives` (eq. (26)) on the
#: error of qdd = v: Kp = 100 s^-2, Kd = 20 s^-1 (critically damped at 10 rad/s).
CHAIN_GAIN = np.hstack([-100.0 * np.eye(2), -20.0 * np.eye(2)])


@dataclass(frozen=True)
class SynthesisRow:
    problem: str
    K: int  # number of primitives
    n: int  # state dimension of the linear system
    construct: float  # s, steady state
    first_eval: float  # s, trace + compile + first call
    evaluate: float  # s, all K primitives at one time, steady state
    expm: float  # s, SciPy expm of the problem's Hamiltonian at one time


@dataclass(frozen=True)
class StepRow:
    controller: str
    integrator: str
    batch: int
    ours: float  # s per state and step
    joint_pd: float  # s per state and step, same simulator
    pin_aba: float  # s per state, one Pinocchio aba call


@dataclass(frozen=True)
class ReachRow:
    reaches: int
    chunks: int
    wall: float  # s, all chunks, compilation (first chunk) included
    steady_rate: float  # reaches / s, chunks after the first (the only one if one)
    max_error: float  # m, |y(T) - y_f|
    median_error: float  # m
    finite: int  # reaches whose final output is finite
    reference_reaches: int
    reference_per_reach: float  # s, the NumPy + Pinocchio loop
    reference_gap: float  # m, largest |y_T(reference) - y_T(batch)| on the same reaches


@dataclass(frozen=True)
class Rows:
    synthesis: list[SynthesisRow]
    steps: list[StepRow]
    reaches: ReachRow


def centre_out(arm: Chain, count: int = 1, seed: int = 0) -> CentreOut:
    """The benchmark's reaches: `count` targets at uniform random directions and radii
    in RADII around the hand at the nf-fig2 start (q0 = Q0 at rest), T = MOVEMENT_TIME."""
    return CentreOut.random(arm, Q0, count, RADII, MOVEMENT_TIME, seed=seed)


# --- synthesis --------------------------------------------------------------------


def _random_state_weight(n: int, rank: int, seed: int = 0) -> np.ndarray:
    """Q = L L^T >= 0 (n, n) of the given rank, L standard normal."""
    L = np.random.default_rng(seed).standard_normal((n, rank))
    return L @ L.T


def _task_set(problem) -> PrimitiveSet:
    """Table 4's convergence points, output map and gain G on `problem` (K = 3)."""
    return PrimitiveSet(
        problem, TABLE4_CONVERGENCE_POINTS, output_matrix=jnp.eye(2, 4), feedback=TABLE4_GAIN
    )


def primitive_builders(arm: Chain, T: float = MOVEMENT_TIME) -> dict:
    """Name -> function building the primitives (a `PrimitiveSet` or `ChainPrimitives`)."""
    A, B = integrator_chain(2, 2)
    Q = _random_state_weight(4, 2)
    return {
        "FixedFinalStateLQ (random Q >= 0)": lambda: _task_set(
            FixedFinalStateLQ(A, B, Q, np.eye(2), T)
        ),
        "minimum_energy": lambda: _task_set(minimum_energy(A, B, T)),
        "MinimumJerk(2, T) (Table 4)": lambda: table4_primitives(T),
        "ChainPrimitives(model, T)": lambda: ChainPrimitives(arm, T, feedback=CHAIN_GAIN),
    }


def _hamiltonian(primitives) -> np.ndarray:
    """The Hamiltonian M (2n, 2n) whose exponential gives the primitives' gains."""
    problem = (
        primitives.primitive_set.problem
        if isinstance(primitives, ChainPrimitives)
        else primitives.problem
    )
    problem = getattr(problem, "jerk_problem", problem)
    return np.asarray(problem.hamiltonian)


def _evaluation(primitives, x0: jnp.ndarray, arm: Chain):
    """t -> all K primitives at time t (K, m): phi^k(z0, z, t) of eq. (26) on the
    linear system, Phi^k(x0, x, t) of section 5.1 for `ChainPrimitives`."""
    if isinstance(primitives, ChainPrimitives):
        x = x0 + 0.01
        return lambda t: primitives.primitives(x0, x, t)
    z0 = output_state(arm, x0)
    z = z0 + 0.01
    return lambda t: primitives.primitives(z0, z, t)


def synthesis_rows(arm: Chain, T: float = MOVEMENT_TIME) -> list[SynthesisRow]:
    rows = []
    x0 = centre_out(arm).start_state
    t = jnp.asarray(0.3 * T)
    for name, build in primitive_builders(arm, T).items():
        build()  # compiles the matrix exponential for this shape, once per process
        construct = best_time(build, repeats=3, number=2)
        primitives = build()
        evaluate = jax.jit(_evaluation(primitives, x0, arm))
        start = time.perf_counter()
        values = jax.block_until_ready(evaluate(t))
        first = time.perf_counter() - start
        hamiltonian = _hamiltonian(primitives)
        expm_time = best_time(lambda h=hamiltonian: scipy.linalg.expm(h * float(t)))
        steady = best_time(lambda f=evaluate: f(t))
        K, m = values.shape
        rows.append(SynthesisRow(name, K, 2 * m, construct, first, steady, expm_time))
    return rows


# --- control step -----------------------------------------------------------------


def _step_states(arm: Chain, batch: int, seed: int = 0) -> np.ndarray:
    """Random states (batch, 4) near the nf-fig2 start: q0 +- 0.3 rad, |qd| < 0.5 rad/s."""
    rng = np.random.default_rng(seed)
    q = np.asarray(Q0) + rng.uniform(-0.3, 0.3, (batch, arm.nq))
    return np.concatenate([q, rng.uniform(-0.5, 0.5, (batch, arm.nq))], -1)


def _step_time(arm, controller, x0, task, integrator: str, steps: int) -> float:
    """Seconds per state and step of a `steps`-step `simulate_batch` rollout, jitted
    as a whole (the Python validation and dispatch of each call left out) and
    returning the final states (the recorded outputs are then dropped by XLA)."""
    rollout = jax.jit(
        lambda x0: simulate_batch(
            arm, controller, x0, task, DT, steps, integrator=integrator
        ).states[:, -1]
    )
    return best_time(lambda: rollout(x0), repeats=3, number=1) / (len(x0) * steps)


def pinocchio_aba_time(arm: Chain, states: np.ndarray) -> float:
    """Pinocchio seconds per state of one `aba` call (zero torque)."""
    model, _ = to_pinocchio(arm)
    data = model.createData()
    zero = np.zeros(arm.nq)
    count = min(len(states), 512)
    q, qd = states[:count, : arm.nq], states[:count, arm.nq :]

    def step():
        for i in range(count):
            pin.aba(model, data, q[i], qd[i], zero)

    return best_time(step) / count


def step_rows(
    arm: Chain, batches: tuple[int, ...], steps: int = STEPS, T: float = MOVEMENT_TIME
) -> list[StepRow]:
    q0 = jnp.asarray(Q0, jnp.float64)
    hand = centre_out(arm).start
    controllers = {
        "ChainPrimitives (feedback)": (
            ChainPrimitives(arm, T, feedback=CHAIN_GAIN),
            Task.reach(q0 + jnp.array([0.2, -0.2]), T, space="joint"),
        ),
        "TaskPrimitiveController (Table 4)": (
            TaskPrimitiveController(arm, table4_primitives(T)),
            Task.reach(hand + np.array([0.1, 0.0]), T),
        ),
    }
    pd = JointPD(arm, kp=10.0, kd=1.0, gravity_compensation=False)
    pd_task = Task.reach(q0, T, space="joint")
    if not batches or not all(isinstance(b, int) and b >= 1 for b in batches):
        raise ValueError(f"batches must be positive integers, got {batches!r}")
    rows = []
    for batch in batches:
        states = _step_states(arm, batch)
        x0 = jnp.asarray(states)
        aba = pinocchio_aba_time(arm, states)
        for integrator in ("rk4", "semi_implicit"):
            pd_time = _step_time(arm, pd, x0, pd_task, integrator, steps)
            for name, (controller, task) in controllers.items():
                ours = _step_time(arm, controller, x0, task, integrator, steps)
                rows.append(StepRow(name, integrator, batch, ours, pd_time, aba))
    return rows


# --- batch of reaches -------------------------------------------------------------


def final_outputs(arm: Chain, batch: int, T: float = MOVEMENT_TIME, dt: float = DT):
    """A jitted function: targets (batch, 2) [m] -> final hand positions y(T)
    (batch, 2) [m] of `batch` reaches from the nf-fig2 start by one `simulate_batch`
    call (RK4, Table 4 primitives, exact model). Only y(T) leaves the function,
    so the trajectories are never returned (controls and outputs are dropped).
    The targets must lie inside the workspace (not checked under `jit`)."""
    controller = TaskPrimitiveController(arm, table4_primitives(T))
    x0 = jnp.tile(centre_out(arm).start_state, (batch, 1))
    steps = round(T / dt)

    @jax.jit
    def run(targets):
        trajectory = simulate_batch(arm, controller, x0, stack_reaches(targets, T), dt, steps)
        return trajectory.outputs[:, -1]

    return run


def _flash_hogan(y0: np.ndarray, yf: np.ndarray, T: float, t: float):
    """Rest-to-rest minimum-jerk position, velocity and acceleration at t (Table 4)."""
    s = t / T
    d = yf - y0
    return (
        y0 + d * (10 * s**3 - 15 * s**4 + 6 * s**5),
        d * (30 * s**2 - 60 * s**3 + 30 * s**4) / T,
        d * (60 * s - 180 * s**2 + 120 * s**3) / T**2,
    )


def reference_reach(
    arm: Chain, target: np.ndarray, T: float = MOVEMENT_TIME, dt: float = DT
) -> np.ndarray:
    """The final hand position (2,) [m] of one reach by a plain loop: NumPy for the
    law v = a_d(t) + G (z - z_d(t)), u = M J^-1 (v - Jdot qd) + C qd + N (eq. (34),
    as Pinocchio's `rnea` of qdd = J^-1 (v - Jdot qd)), RK4 on Pinocchio's `aba`."""
    model, frame = to_pinocchio(arm)
    data = model.createData()
    axes = list(arm.task_axes)
    frame_ref = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
    x = np.asarray(centre_out(arm).start_state)
    m = arm.nq
    zero = np.zeros(m)
    G = np.asarray(TABLE4_GAIN)

    def hand(q):
        pin.framesForwardKinematics(model, data, q)
        return data.oMf[frame].translation[axes].copy()

    def accel(x, u):
        return np.concatenate([x[m:], pin.aba(model, data, x[:m], x[m:], u)])

    y0 = hand(x[:m])
    for k in range(round(T / dt)):
        q, qd = x[:m], x[m:]
        t = k * dt
        y_d, yd_d, a_d = _flash_hogan(y0, target, T, t)
        J = pin.computeFrameJacobian(model, data, q, frame, frame_ref)[axes]
        pin.forwardKinematics(model, data, q, qd, zero)
        drift = pin.getFrameClassicalAcceleration(model, data, frame, frame_ref).linear[axes]
        z = np.concatenate([hand(q), J @ qd])
        v = a_d + G @ (z - np.concatenate([y_d, yd_d]))
        u = pin.rnea(model, data, q, qd, np.linalg.solve(J, v - drift)).copy()
        k1 = accel(x, u)
        k2 = accel(x + 0.5 * dt * k1, u)
        k3 = accel(x + 0.5 * dt * k2, u)
        k4 = accel(x + dt * k3, u)
        x = x + dt / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)
    return hand(x[:m])


def reach_row(arm: Chain, reaches: int, chunk: int, reference_reaches: int) -> ReachRow:
    if not (isinstance(chunk, int) and chunk >= 1 and reaches % chunk == 0):
        raise ValueError(f"reaches ({reaches!r}) must be a positive multiple of chunk ({chunk!r})")
    if not (isinstance(reference_reaches, int) and 1 <= reference_reaches <= chunk):
        raise ValueError(
            f"reference_reaches must be an integer in [1, chunk = {chunk}], "
            f"got {reference_reaches!r}"
        )
    targets = centre_out(arm, reaches).targets
    run = final_outputs(arm, chunk)
    errors, times, first_final = [], [], None
    for c in range(reaches // chunk):
        chunk_targets = targets[c * chunk : (c + 1) * chunk]
        begin = time.perf_counter()
        final = np.asarray(run(jnp.asarray(chunk_targets)))
        times.append(time.perf_counter() - begin)
        errors.append(np.linalg.norm(final - chunk_targets, axis=-1))
        first_final = final if first_final is None else first_final
    errors = np.concatenate(errors)
    steady = times[1:] or times
    begin = time.perf_counter()
    reference = np.stack([reference_reach(arm, y) for y in targets[:reference_reaches]])
    per_reference = (time.perf_counter() - begin) / reference_reaches
    gap = float(np.max(np.linalg.norm(reference - first_final[:reference_reaches], axis=-1)))
    return ReachRow(
        reaches=reaches,
        chunks=reaches // chunk,
        wall=float(sum(times)),
        steady_rate=chunk * len(steady) / float(sum(steady)),
        max_error=float(np.nanmax(errors)),
        median_error=float(np.nanmedian(errors)),
        finite=int(np.isfinite(errors).sum()),
        reference_reaches=reference_reaches,
        reference_per_reach=per_reference,
        reference_gap=gap,
    )


def measure(
    quick: bool = False,
    *,
    batches: tuple[int, ...] | None = None,
    steps: int = STEPS,
    reaches: int | None = None,
    chunk: int | None = None,
    reference_reaches: int | None = None,
) -> Rows:
    """All three measurements; `quick` (or the explicit sizes) shrink the batches:
    steps at batch 1 and 4096 (quick: 1 and 1024), 100,000 reaches in 10 chunks of
    10,000 (quick: 10,000 in 5 chunks of 2,000), 20 reference reaches (quick: 5)."""
    arm = plants.get("nori_frezza_arm")
    batches = batches or ((1, 1024) if quick else (1, 4096))
    reaches = reaches or (10_000 if quick else 100_000)
    chunk = chunk or (2_000 if quick else 10_000)
    reference_reaches = reference_reaches or (5 if quick else 20)
    return Rows(
        synthesis=synthesis_rows(arm),
        steps=step_rows(arm, batches, steps),
        reaches=reach_row(arm, reaches, min(chunk, reaches), reference_reaches),
    )
