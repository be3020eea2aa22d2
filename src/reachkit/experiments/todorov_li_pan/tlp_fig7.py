"""Todorov, Li & Pan 2005, section 5.3 (Fig. 7): internal dynamics and sensorimotor
synergies on the telescopic linear "arm".

The plant (`reachkit.plants.telescopic_arm`, Fig. 7a) tracks a Brownian
target p* with its hand H = q1 + q2; the elbow E = q1 is redundant. Two linear laws
u = L x (x the 9 states, u the 3 activation commands) are compared:

- the optimal L° of the LQG problem with cost per step x'Qx + u'Ru, Q = H'H, R = 1e-5 I
  (certainty equivalence: the LQR gain of the exactly discretized plant, p* held
  constant in the model). The constant state and p* are uncontrollable modes of
  eigenvalue 1, which a DARE solver refuses; the stationary gain is the first knot of
  a long finite-horizon Riccati recursion (`stationary_lqr`), its convergence measured
  as the gain's change between the horizons N and N/2;
- the hierarchical L = K g H of eq. (62): high-level state y = H x (eq. 61), dynamics
  y' = v and cost y^2 + r v^2; the low level (`HierarchicalLowLevel`) solves eq. (7)
  with the predictive a~, B~ of eq. (27) (H B = 0: the plant is third order), and
  K = du/dv by autodiff; g is the LQR gain of y_{k+1} = y_k + dt v_k.

The SVD of L° gives K° and H° (leading left and right singular vectors), compared with
K and H (Fig. 7b). Both laws then run with 100% control-multiplicative noise,
u_i (1 + eps_i), and a Brownian target (Figs. 7c, 7d): the hand's tracking error and
the elbow's variability.

Choices where the seed is silent (each documented in `TLPFig7` and the output):

- time step dt = 0.01 s (the control is held over each step, the plant discretized
  exactly by zero-order hold); the readings table repeats L° for other steps and for
  two other cost scalings: dt (x'Qx + u'Ru) (the continuous-time cost; it scales the
  whole cost and so leaves the gain unchanged) and x'Qx + dt u'Ru (the control cost
  per unit time, as section 5.2's r = w Delta |tau|^2);
- the Riccati horizon of L°: 40 s (`HORIZON`); the high level's scalar Riccati
  equation is solved in closed form (`integrator_lqr_gain`);
- the prediction step of eq. (27): the control step dt, so that H B~ dt = H B_d (B_d
  the zero-order-hold input matrix): the low level's predicted change of y over one
  step is exactly the discrete plant's;
- the implicit constraint H B~ u = v (eq. 37): the seed writes u = K v and L = K g H,
  a law linear in v with no x-dependent offset, which is eq. (37); eq. (11)'s
  explicit form adds -(H B~)^+_R H a~(x), an x-dependent term (its law is reported
  in the "laws" table, not simulated);
- r = K'RK: the plant's control cost of a unit high-level command (eq. 34's r~ for
  the linear low level, u'Ru = v (K'RK) v);
- the target's Brownian motion dp* = sigma dW, sigma = 0.1 m/s^0.5 (`TARGET_SIGMA`),
  from the passive equilibrium with the hand on the target; both controllers see the
  same target paths and motor-noise draws (one key per trajectory);
- the variability measures: the hand's tracking error relative to the target, and the
  hand's and elbow's deviations from the noiseless trajectory of the same target
  path (`variability`).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import ClassVar

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from matplotlib.figure import Figure

from ...control.hierarchical import (
    HierarchicalLowLevel,
    composed_gain,
    integrator_lqr_gain,
    velocity_command_dynamics,
)
from ...control.optimal.lqr import stationary_lqr
from ...plants.linear import LinearPlant
from ...plants.models import TELESCOPIC_CO_CONTRACTION as CO_CONTRACTION
from ...plants.models import TELESCOPIC_TRACKING_ERROR as TRACKING_ERROR
from ...plants.models import telescopic_arm, telescopic_equilibrium
from ..base import (
    Check,
    Experiment,
    ExperimentConfig,
    Result,
    Table,
    by_size,
    count_check,
    invariant,
    register,
    seed,
)

#: The state's entries by name, in order, and the index of the target p*.
STATE_NAMES = ("q1", "q2", "qd1", "qd2", "a1", "a2", "a3", "one", "target")
TARGET = 8
CONTROLLERS = ("optimal", "hierarchical")
LABELS = {"optimal": "optimal (L°)", "hierarchical": "hierarchical (L = K g H)"}
CONTROL_COST = 1e-5  # R = 1e-5 I (section 5.3)
DT = 0.01  # s, the default reading's control step (the seed gives none)
HORIZON = 40.0  # s, the Riccati horizon of L° (the seed gives none)
NOISE = 1.0  # 100 % control-multiplicative noise (section 5.3)
SAMPLES = 3  # trajectories per controller stored and drawn (Figs. 7c, 7d)
TARGET_SIGMA = 0.1  # m / s^0.5, the Brownian target's diffusion (the seed gives none)
#: A Riccati recursion counts as converged when its first-knot gain changes by less
#: than this, relative, between the horizons N and N/2 (a criterion fixed before any
#: run: far above round-off, far below the digits reported).
CONVERGENCE = 1e-9
#: Round-off allowance, in eps times the condition of the solve's matrix: a Cholesky
#: solve of nx x nx is backward stable with an error below c nx eps cond (c of order 1;
#: 10 nx allows for the recursion's accumulated round-off).
ROUND_OFF = 10 * 9
#: The readings of the cost (label, factor of Q, factor of R, as powers of dt).
SCALINGS = {
    "per step: x'Qx + u'Ru": (0, 0),
    "dt (x'Qx + u'Ru)": (1, 1),
    "x'Qx + dt u'Ru": (0, 1),
}
SEED_SINGULAR = (447.6, 1.9, 0.0)
SEED_RANK = (
    "we applied singular value decomposition to the optimal L° and found that it has "
    "singular values (447.6, 1.9, 0)—which is essentially rank 1. (section 5.3)"
)
SEED_SIMILAR = (
    "The elements of vectors H and H° (normalized to unit length) are compared in Figure "
    "7(b) (left), and K and K° are compared in Figure 7(b) (right). The similarity in both "
    "cases is striking. (section 5.3)"
)
SEED_ELBOW = (
    'While the "hand" H tracks the target reliably, the "elbow" E exhibits substantial '
    "variability for both controllers. (section 5.3, Figs. 7c, 7d)"
)


# ---------------------------------------------------------------- the two laws


def _check_step(dt) -> None:
    if not (isinstance(dt, int | float) and not isinstance(dt, bool) and 0 < dt < np.inf):
        raise ValueError(f"the control step dt must be a positive, finite time [s], got {dt!r}")


def optimal_gain(Ad, Bd, dt: float, scaling=(0, 0), horizon: float = HORIZON):
    """L° (3, 9), its convergence and the round-off scale (`stationary_lqr`) of the
    discrete plant (Ad (9, 9), Bd (9, 3), step dt [s]) for the cost per step
    dt^i x'Qx + dt^j u'Ru, (i, j) = `scaling`, Q = H'H, R = 1e-5 I, over `horizon` [s]."""
    _check_step(dt)
    if not (isinstance(horizon, int | float) and horizon >= 2 * dt):
        raise ValueError(f"horizon must be a time >= 2 dt [s], got {horizon!r}")
    Q = dt ** scaling[0] * np.outer(TRACKING_ERROR, TRACKING_ERROR)
    R = dt ** scaling[1] * CONTROL_COST * np.eye(np.shape(Bd)[1])
    gain, change, cond = stationary_lqr(Ad, Bd, Q, R, int(round(horizon / dt)))
    return -gain, change, cond  # the seed's sign: u = L° x


def tracking_error(x):
    """The high-level state y = q1 + q2 - p* = H x (eq. 61), (1,)."""
    return jnp.asarray(TRACKING_ERROR)[None, :] @ x


def low_level(plant: LinearPlant, dt: float, implicit: bool = True) -> HierarchicalLowLevel:
    """The low level u(v, x) of eq. (7) for y = H x, y' = v, R = 1e-5 I, with the
    predictive dynamics of eq. (27) for a step dt (module docstring)."""
    return HierarchicalLowLevel(
        plant,
        tracking_error,
        velocity_command_dynamics(1),
        CONTROL_COST * jnp.eye(plant.nu),
        prediction=float(dt),
        implicit=implicit,
    )


@eqx.filter_jit
def _linearize(implicit: HierarchicalLowLevel, explicit: HierarchicalLowLevel, x0):
    """`linearization`'s arrays, in one compiled program (eagerly, the block
    exponential's many small operations dominate)."""
    v0 = jnp.zeros(1)
    dt = implicit.prediction
    _, B_tilde = implicit.plant_dynamics(x0)
    A_tilde = jax.jacfwd(lambda x: implicit.plant_dynamics(x)[0])(x0)
    K = jax.jacfwd(implicit.control)(v0, x0)[:, 0]
    X, _ = implicit.constraint(v0, x0)
    M = jax.jacfwd(lambda x: explicit.control(v0, x))(x0)
    return {
        "Ad": jnp.eye(x0.shape[0]) + dt * A_tilde,
        "Bd": dt * B_tilde,
        "K": K,
        "constraint_row": X[0],
        "offset": implicit.control(v0, x0),
        "M": M,
    }


def linearization(plant: LinearPlant, dt: float) -> dict[str, np.ndarray]:
    """For the control step dt [s], at the passive equilibrium x0:

    - Ad (9, 9), Bd (9, 3): the plant's exact zero-order-hold step. For a linear plant
      the predictive dynamics of eq. (27) with the step dt are a~ = T A x, B~ = T B,
      T = phi_1(dt A), and one Euler step of them is exact (`predictive_dynamics`):
      Ad = I + dt da~/dx = exp(dt A), Bd = dt B~;
    - K (3,) = du/dv of the implicit low level (`low_level`), the constraint row
      H B~ (3,) and u(0, x0) (3,) (zero: no offset);
    - M (3, 9) = du/dx at v = 0 of the explicit low level: eq. (11) with f = 0 is
      u = K (v - H a~(x)), so M = -K (H T A).

    Raises ValueError for a step that is not positive and finite.
    """
    _check_step(dt)
    x0 = jnp.asarray(telescopic_equilibrium())
    out = _linearize(low_level(plant, dt, implicit=True), low_level(plant, dt, implicit=False), x0)
    return {key: np.asarray(value) for key, value in out.items()}


def hierarchical_gain(lin: dict[str, np.ndarray], dt: float) -> dict[str, np.ndarray]:
    """From the `linearization` at step dt [s]: K (3,) = du/dv, the constraint row
    H B~ (3,), the offset u(0, x0), r = K'RK, g (`integrator_lqr_gain`), L = K g H (3, 9),
    and eq. (11)'s explicit law L11 = K g H + M."""
    K, X, offset, M = (lin[key] for key in ("K", "constraint_row", "offset", "M"))
    r = CONTROL_COST * float(K @ K)
    g = integrator_lqr_gain(dt, r)
    L = composed_gain(K, g, TRACKING_ERROR)
    return {
        "K": K,
        "constraint_row": X,
        "offset": offset,
        "r": np.asarray(r),
        "g": np.asarray(g),
        "gain": L,
        "gain_eq11": L + M,
    }


def synergies(L: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(singular values (3,), K° (3,), H° (9,)) of L (3, 9): the leading singular pair,
    signed so that H° . H >= 0 (H the tracking-error row), K° following it."""
    U, s, Vt = np.linalg.svd(L)
    sign = 1.0 if Vt[0] @ TRACKING_ERROR >= 0 else -1.0
    return s, sign * U[:, 0], sign * Vt[0]


def cosine(a, b) -> float:
    a, b = np.asarray(a, float), np.asarray(b, float)
    return float(a @ b / (np.linalg.norm(a) * np.linalg.norm(b)))


def compare(L_optimal: np.ndarray, K: np.ndarray, g: float) -> tuple[float, float]:
    """cos(H, H°) and cos(K sign(g), K°): the hierarchical law's factors against the
    optimal's leading singular pair (H° signed along H; the hierarchical law's left
    factor is K g, so K enters with the sign of g)."""
    _, K0, H0 = synergies(L_optimal)
    return cosine(TRACKING_ERROR, H0), cosine(np.sign(g) * K, K0)


def spectral_radius(Ad, Bd, L) -> float:
    """The closed loop's spectral radius on the controllable modes (q, qd, a): the first
    7 states (the constant and p* are invariant, eigenvalue 1, under any law)."""
    closed = np.asarray(Ad) + np.asarray(Bd) @ np.asarray(L)
    return float(np.max(np.abs(np.linalg.eigvals(closed[:7, :7]))))


# ---------------------------------------------------------------- simulation


def _rollout(Ad, Bd, L, x0, key, steps: int, dt: float, noise):
    """One trajectory (steps + 1, 9) of x_{k+1} = A_d x_k + B_d (u_k (1 + noise eps_k)) +
    e_p* sigma sqrt(dt) xi_k, u_k = L x_k; eps (3,) and xi from fold_in(key, k), so that
    noise = 0 runs the same target path without motor noise."""
    column = jnp.zeros(Ad.shape[0]).at[TARGET].set(1.0)  # only p* is driven

    def step(x, k):
        eps_key, target_key = jax.random.split(jax.random.fold_in(key, k))
        eps = jax.random.normal(eps_key, (Bd.shape[1],))
        xi = jax.random.normal(target_key)
        u = L @ x
        x_next = Ad @ x + Bd @ (u * (1 + noise * eps)) + column * TARGET_SIGMA * jnp.sqrt(dt) * xi
        return x_next, x_next

    _, states = jax.lax.scan(step, x0, jnp.arange(steps))
    return jnp.concatenate([x0[None], states])


@jax.jit(static_argnames=("steps",))
def rollouts(Ad, Bd, L, x0, keys, steps: int, dt, noise):
    """`_rollout` for each key (batch,): states (batch, steps + 1, 9)."""
    return jax.vmap(lambda key: _rollout(Ad, Bd, L, x0, key, steps, dt, noise))(keys)


def variability(noisy: np.ndarray, clean: np.ndarray) -> dict[str, np.ndarray]:
    """From states (batch, steps + 1, 9) with motor noise and without it (same target
    paths): the hand's tracking error E[(q1 + q2 - p*)^2] [m^2] (relative to the
    target), the noise-induced variances E[(h - h_clean)^2] of the hand h = q1 + q2 and
    E[(e - e_clean)^2] of the elbow e = q1 [m^2] (relative to the noiseless path of the
    same target), averaged over trajectories and steps, and the largest |error| [m]."""
    hand, elbow = noisy[..., 0] + noisy[..., 1], noisy[..., 0]
    error = hand - noisy[..., 8]
    return {
        "hand_error_var": np.asarray(np.mean(error**2)),
        "hand_noise_var": np.asarray(np.mean((hand - clean[..., 0] - clean[..., 1]) ** 2)),
        "elbow_noise_var": np.asarray(np.mean((elbow - clean[..., 0]) ** 2)),
        "max_error": np.asarray(np.max(np.abs(error))),
        "finite": np.asarray(np.all(np.isfinite(noisy), axis=(1, 2))),
    }


# ---------------------------------------------------------------- experiment


@dataclass(frozen=True)
class TLPFig7(Experiment):
    """Fig. 7 of section 5.3: the optimal and hierarchical gains of the telescopic arm
    and their behaviour under motor noise (module docstring for every choice).

    dt: the control step [s] of the default reading; readings_dt: the steps of the
    readings table (default and full sizes; quick runs dt alone); duration: the
    simulated time [s]; trajectories per controller by size.
    """

    id: ClassVar[str] = "tlp-fig7"
    title: ClassVar[str] = (
        "Todorov-Li-Pan section 5.3, Fig. 7: internal dynamics and sensorimotor synergies "
        "of the telescopic arm"
    )
    seed: ClassVar[str] = "todorov-li-pan-2005-hierarchical-control, section 5.3, Fig. 7"
    description: ClassVar[str] = (
        "Section 5.3 (Fig. 7): a redundant linear plant (two points, three actuators) "
        "tracks a Brownian target with its hand. The optimal LQG gain L° is essentially "
        "rank one; its leading singular vectors K°, H° are compared with the hierarchical "
        "controller's K (eq. 11 in its implicit form, eq. 37, with the predictive dynamics "
        "of eq. 27) and H (eq. 61), L = K g H (eq. 62). Both laws then track the target "
        "under 100% control-multiplicative noise, and the hand's and the elbow's "
        "variability are compared (Figs. 7c, 7d)."
    )

    dt: float = DT
    readings_dt: tuple[float, ...] = (0.001, 0.002, 0.005, 0.01, 0.02)

    def trajectories(self, size: str) -> int:
        """Trajectories per controller at `size`."""
        return by_size(size, quick=8, default=200, full=2000)

    def duration(self, size: str) -> float:
        """Simulated time [s] at `size`."""
        return by_size(size, quick=2.0, default=5.0, full=5.0)

    def readings(self, size: str) -> tuple[tuple[float, int], ...]:
        """The (control step, index in `SCALINGS`) of the readings table at `size`: the
        default reading alone at quick, every step and scaling otherwise."""
        every = tuple((dt, i) for dt in self.readings_dt for i in range(len(SCALINGS)))
        return by_size(size, quick=((self.dt, 0),), default=every, full=every)

    def work(self, size: str) -> float:
        """Riccati steps of the readings plus simulated steps."""
        riccati = sum(HORIZON / dt for dt, _ in self.readings(size))
        sims = 2 * 2 * self.trajectories(size) * self.duration(size) / self.dt
        return float(riccati + sims)

    def run(self, config: ExperimentConfig) -> Result:
        """Both gains, the readings table, and the noisy simulations."""
        plant = telescopic_arm()
        dt = self.dt
        lin = linearization(plant, dt)
        Ad, Bd = lin["Ad"], lin["Bd"]
        L0, change, cond = optimal_gain(Ad, Bd, dt)
        hier = hierarchical_gain(lin, dt)
        result: Result = {
            "dt": np.asarray(dt),
            "horizon": np.asarray(HORIZON),
            "noise": np.asarray(NOISE),
            "target_sigma": np.asarray(TARGET_SIGMA),
            "optimal/gain": L0,
            "optimal/convergence": np.asarray(change),
            "optimal/cond": np.asarray(cond),
            "zoh_input": Bd,
            "zoh_state": Ad,
        }
        result |= {f"hierarchical/{key}": np.asarray(value) for key, value in hier.items()}
        result |= self._readings(plant, config.size, (L0, change, hier, lin))

        steps = int(round(self.duration(config.size) / dt))
        keys = jax.random.split(jax.random.key(7), self.trajectories(config.size))
        x0 = jnp.asarray(telescopic_equilibrium())
        result["t"] = dt * np.arange(steps + 1)
        for name, L in (("optimal", L0), ("hierarchical", hier["gain"])):
            args = (jnp.asarray(Ad), jnp.asarray(Bd), jnp.asarray(L), x0, keys)
            noisy = np.asarray(rollouts(*args, steps, dt, NOISE))
            clean = np.asarray(rollouts(*args, steps, dt, 0.0))
            for key, value in variability(noisy, clean).items():
                result[f"{name}/{key}"] = value
            shown = min(SAMPLES, noisy.shape[0])
            result[f"{name}/sample"] = noisy[:shown][..., [0, 1, 8]]
        return result

    def _readings(self, plant, size: str, default) -> Result:
        """The readings table: L°'s singular values and cosines per (dt, scaling);
        default: (L°, its convergence, `hierarchical_gain`, `linearization`) of the
        default step."""
        rows = {"dt": [], "scaling": [], "sigma": [], "cos_H": [], "cos_K": [], "change": []}
        scalings = list(SCALINGS.values())
        L0, change0, hier0, lin0 = default
        lins, hiers = {self.dt: lin0}, {self.dt: hier0}
        for step, index in self.readings(size):
            if step not in lins:
                lins[step] = linearization(plant, step)
                hiers[step] = hierarchical_gain(lins[step], step)
            if step == self.dt and index == 0:
                L, change = L0, change0
            else:
                lin = lins[step]
                L, change, _ = optimal_gain(lin["Ad"], lin["Bd"], step, scalings[index])
            s, _, _ = synergies(L)
            cos_h, cos_k = compare(L, hiers[step]["K"], float(hiers[step]["g"]))
            rows["dt"].append(step)
            rows["scaling"].append(index)
            rows["sigma"].append(s)
            rows["cos_H"].append(cos_h)
            rows["cos_K"].append(cos_k)
            rows["change"].append(change)
        return {f"readings/{key}": np.asarray(value) for key, value in rows.items()}

    def checks(self, result: Result) -> list[Check]:
        """Invariants (finite, converged, stabilizing, the low level's constraint, the
        co-contraction null direction) and the seed's claims."""
        L0 = result["optimal/gain"]
        L = result["hierarchical/gain"]
        Ad, Bd = result["zoh_state"], result["zoh_input"]
        eps = np.finfo(np.float64).eps
        s, K0, H0 = synergies(L0)
        K, g = result["hierarchical/K"], float(result["hierarchical/g"])
        cos_h, cos_k = compare(L0, K, g)
        finite = [
            np.all(np.isfinite(v)) for k, v in result.items() if k.endswith("finite") is False
        ]
        sim_finite = np.concatenate([result[f"{c}/finite"] for c in CONTROLLERS])
        radii = {
            name: spectral_radius(Ad, Bd, gain)
            for name, gain in (("optimal", L0), ("hierarchical", L))
        }
        X = result["hierarchical/constraint_row"]
        constraint = abs(float(X @ K) - 1.0)
        null = float(np.linalg.norm(CO_CONTRACTION @ L0) / (np.linalg.norm(CO_CONTRACTION) * s[0]))
        null_bound = ROUND_OFF * eps * float(result["optimal/cond"])
        ratios = {
            c: float(result[f"{c}/elbow_noise_var"] / result[f"{c}/hand_noise_var"])
            for c in CONTROLLERS
        }
        checks = [
            count_check(
                "invariant",
                "every result finite",
                "all gains, readings and statistics finite (arrays of the result)",
                finite,
            ),
            count_check(
                "invariant",
                "every trajectory finite",
                "all simulated trajectories of both controllers finite",
                sim_finite,
            ),
            invariant(
                "Riccati converged (relative gain change, horizon N vs N/2)",
                f"|L°(N) - L°(N/2)| / |L°(N)| <= {CONVERGENCE:g} (N = {HORIZON:g} s / dt)",
                float(result["optimal/convergence"]),
                "<=",
                CONVERGENCE,
            ),
            invariant(
                "readings converged (largest relative gain change)",
                f"every reading's L° converged to {CONVERGENCE:g} (as above)",
                float(np.max(result["readings/change"])),
                "<=",
                CONVERGENCE,
            ),
            invariant(
                "closed-loop spectral radius on the controllable modes",
                "largest |eigenvalue| of A_d + B_d L on (q, qd, a), both laws, < 1",
                max(radii.values()),
                "<=",
                1.0 - 1e-12,
                note=f"optimal {radii['optimal']:.6f}, hierarchical {radii['hierarchical']:.6f} "
                f"per step of {float(result['dt']):g} s.",
            ),
            invariant(
                "low-level constraint H B~ K = 1",
                f"|H B~ K - 1| <= {ROUND_OFF} eps (the implicit constraint of eq. 37 at v = 1; "
                "a pseudo-inverse of a 1 x 3 row)",
                constraint,
                "<=",
                ROUND_OFF * eps,
            ),
            invariant(
                "no offset of the implicit low level",
                "|u(v = 0, x)| at the passive equilibrium [N] (u = K v, eq. 37): round-off",
                float(np.max(np.abs(result["hierarchical/offset"]))),
                "<=",
                ROUND_OFF * eps * float(np.linalg.norm(K)),
            ),
            invariant(
                "L° leaves co-contraction alone (relative gain along (1, 1, -1))",
                f"|(1, 1, -1) L°| / (|(1, 1, -1)| sigma1) <= {ROUND_OFF} eps cond(R + B'SB): "
                "the co-contraction direction moves nothing, so the optimal law never uses it "
                "(sigma3 = 0 exactly)",
                null,
                "<=",
                null_bound,
            ),
            seed(
                "L° essentially rank one: sigma2 / sigma1",
                SEED_RANK,
                float(s[1] / s[0]),
                "<=",
                0.05,
                note=f"measured singular values ({s[0]:.1f}, {s[1]:.2f}, {s[2]:.1e}) beside the "
                f"seed's {SEED_SINGULAR} (ratio {SEED_SINGULAR[1] / SEED_SINGULAR[0]:.4f}); the "
                f"seed gives no time step (here {float(result['dt']):g} s): see the readings "
                "table. 'Essentially rank one' read as sigma2 <= 5% of sigma1.",
            ),
            seed(
                "L°'s third singular value: sigma3 / sigma1",
                SEED_RANK,
                float(s[2] / s[0]),
                "<=",
                null_bound,
                note="the seed's 0: exact, since co-contraction (1, 1, -1) exerts no force "
                "(invariant above); bound as that invariant's.",
            ),
            seed(
                "cos(H, H°)",
                SEED_SIMILAR,
                cos_h,
                ">=",
                0.9,
                note="H° the leading right singular vector of L°, signed along H; 'striking' "
                "read as a cosine of at least 0.9.",
            ),
            seed(
                "cos(K, K°)",
                SEED_SIMILAR,
                cos_k,
                ">=",
                0.9,
                note=f"K° the leading left singular vector (sign fixed by H°), K taken with the "
                f"sign of g = {g:.4g} 1/s; K = ({', '.join(f'{k:.4g}' for k in K)}), "
                f"K° = ({', '.join(f'{k:.3f}' for k in K0)}).",
            ),
        ]
        for c in CONTROLLERS:
            checks.append(
                seed(
                    f"{c}: elbow / hand noise-induced variance",
                    SEED_ELBOW,
                    ratios[c],
                    ">=",
                    1.0,
                    note=f"E[(e - e_clean)^2] / E[(h - h_clean)^2] over the trajectories and "
                    f"steps (clean: the same target path without motor noise): elbow "
                    f"{float(result[f'{c}/elbow_noise_var']):.3g} m^2, hand "
                    f"{float(result[f'{c}/hand_noise_var']):.3g} m^2; the hand's tracking "
                    f"error E[(q1 + q2 - p*)^2] = {float(result[f'{c}/hand_error_var']):.3g} "
                    "m^2. 'Substantial' read as: the elbow varies more than the hand.",
                )
            )
        return checks

    def tables(self, result: Result) -> dict[str, Table]:
        """The readings of L° and the simulations' variances."""
        sigma = result["readings/sigma"]
        names = list(SCALINGS)
        readings: Table = {
            "dt [s]": result["readings/dt"],
            "cost per step": np.asarray([names[int(i)] for i in result["readings/scaling"]]),
            "sigma1": sigma[:, 0],
            "sigma2": sigma[:, 1],
            "sigma3": sigma[:, 2],
            "cos(H, H°)": result["readings/cos_H"],
            "cos(K, K°)": result["readings/cos_K"],
        }
        s11, _, _ = synergies(result["hierarchical/gain_eq11"])
        Ad, Bd = result["zoh_state"], result["zoh_input"]
        laws: Table = {
            "law": np.asarray(
                ["seed L°", "optimal L°", "hierarchical K g H (eq. 37)", "eq. 11 explicit"]
            ),
            "sigma1": np.asarray(
                [
                    SEED_SINGULAR[0],
                    *(synergies(result[k])[0][0] for k in ("optimal/gain", "hierarchical/gain")),
                    s11[0],
                ]
            ),
            "sigma2": np.asarray(
                [
                    SEED_SINGULAR[1],
                    *(synergies(result[k])[0][1] for k in ("optimal/gain", "hierarchical/gain")),
                    s11[1],
                ]
            ),
            "spectral radius": np.asarray(
                [
                    np.nan,
                    *(
                        spectral_radius(Ad, Bd, result[k])
                        for k in ("optimal/gain", "hierarchical/gain", "hierarchical/gain_eq11")
                    ),
                ]
            ),
        }
        sims: Table = {
            "controller": np.asarray(list(CONTROLLERS)),
            "hand error E[y^2] [m^2]": np.asarray(
                [result[f"{c}/hand_error_var"] for c in CONTROLLERS]
            ),
            "hand noise var [m^2]": np.asarray(
                [result[f"{c}/hand_noise_var"] for c in CONTROLLERS]
            ),
            "elbow noise var [m^2]": np.asarray(
                [result[f"{c}/elbow_noise_var"] for c in CONTROLLERS]
            ),
            "largest |y| [m]": np.asarray([result[f"{c}/max_error"] for c in CONTROLLERS]),
        }
        return {
            "readings of L°": readings,
            "laws": laws,
            "variability under 100% motor noise": sims,
        }

    def plot(self, result: Result, folder: Path) -> list[Path]:
        """Fig. 7b (H vs H°, K vs K°) and Figs. 7c, 7d (sample trajectories)."""
        L0 = result["optimal/gain"]
        _, K0, H0 = synergies(L0)
        K, g = result["hierarchical/K"], float(result["hierarchical/g"])
        K = np.sign(g) * K
        figure = Figure(figsize=(12, 7.5), layout="constrained")
        grid = figure.add_gridspec(2, 2)
        bars = grid[0, :].subgridspec(1, 2, width_ratios=(3, 1))
        ax_h, ax_k = figure.add_subplot(bars[0]), figure.add_subplot(bars[1])
        width = 0.4
        index = np.arange(9)
        ax_h.bar(
            index - width / 2, TRACKING_ERROR / np.linalg.norm(TRACKING_ERROR), width, label="H"
        )
        ax_h.bar(index + width / 2, H0, width, label="H° (optimal)")
        ax_h.set_xticks(index, STATE_NAMES)
        ax_h.axhline(0, color="k", lw=0.5)
        ax_h.set_title("Fig. 7b: H vs H° (unit length)")
        ax_h.legend(fontsize="small")
        index = np.arange(3)
        ax_k.bar(index - width / 2, K / np.linalg.norm(K), width, label="K sign(g)")
        ax_k.bar(index + width / 2, K0, width, label="K° (optimal)")
        ax_k.set_xticks(index, ["u1", "u2", "u3"])
        ax_k.axhline(0, color="k", lw=0.5)
        ax_k.set_title("K vs K°")
        ax_k.legend(fontsize="small")
        t = result["t"]
        for column, (name, panel) in enumerate(zip(CONTROLLERS, ("c", "d"), strict=True)):
            ax = figure.add_subplot(grid[1, column])
            sample = result[f"{name}/sample"]
            for i, trajectory in enumerate(sample):
                label = i == 0
                ax.plot(
                    t, trajectory[:, 2], color="k", lw=1.0, label="target p*" if label else None
                )
                ax.plot(
                    t,
                    trajectory[:, 0] + trajectory[:, 1],
                    color="C0",
                    lw=0.8,
                    label="hand H" if label else None,
                )
                ax.plot(t, trajectory[:, 0], color="C3", lw=0.8, label="elbow E" if label else None)
            ax.set(xlabel="time [s]", ylabel="position [m]")
            ax.set_title(f"Fig. 7{panel}: {LABELS[name]}, {NOISE:.0%} motor noise")
            ax.legend(fontsize="small", loc="upper left")
        figure.suptitle(self.title)
        path = Path(folder) / "fig7.png"
        figure.savefig(path, dpi=90)
        return [path]


register(TLPFig7())
