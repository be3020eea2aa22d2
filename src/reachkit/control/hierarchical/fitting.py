"""High-level dynamics and cost models fitted to the plant (Todorov, Li & Pan 2005,
section 3.3, eqs. 32-35 and 58).

From data (x^(k), u^(k)) of some controller, the learning targets are the rates of the
task parameters and the control cost; the model is linear in its coefficients for
user-chosen basis functions, so ordinary least squares fits it:

    rate(y) ~ Theta^T phi(y) + sum_j psi_j(y) Gamma_j v~          (eqs. 32-33, 58)
    r ~ v~^T R v~                                                 (eqs. 34, 58)

with v~ = v~(u, x) the meaning chosen for the high-level control (e.g. hand force).
Eq. (58) is the case phi(y) = y, psi = 1, rate = p''. Each fit reports the share of
variance explained per target, both about the targets' mean (1 - SS_res / SS_about_mean,
the usual R^2) and about zero (1 - SS_res / sum target^2), since the seed does not say
which it reports.

Eq. (35) -- a function f with f(h(x)) = H(x) a(x) exists iff H a is constant on each
level set of h -- is checked in its infinitesimal form: the derivative of H(x) a(x)
along the tangent space of the level set, d(H a)/dx N(x) with N an orthonormal basis of
the null space of H(x), vanishes (`passive_mismatch`).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import NamedTuple

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jax import Array

from ..._linalg import spd_solve
from ..._validate import check_finite, check_shape
from ...plants._mechanical import AbstractMechanicalPlant
from ...plants._plant import AbstractPlant
from .low_level import AbstractHighLevelDynamics, LinearHighLevelDynamics, second_order_dynamics
from .redundancy import null_space_basis


class LeastSquaresFit(NamedTuple):
    """coefficients (n_features, n_targets) of targets ~ features @ coefficients, and per
    target (n_targets,): variance_explained (about the mean), variance_explained_raw
    (about zero), rms_residual."""

    coefficients: np.ndarray
    variance_explained: np.ndarray
    variance_explained_raw: np.ndarray
    rms_residual: np.ndarray


def least_squares_fit(features, targets) -> LeastSquaresFit:
    """Ordinary least squares of targets (N, m) on features (N, k) (`numpy.linalg.lstsq`),
    with the variance explained of each target (module docstring). N >= k."""
    features, targets = np.asarray(features, float), np.asarray(targets, float)
    if targets.ndim == 1:
        targets = targets[:, None]
    check_shape("features", features, (None, None))
    check_shape("targets", targets, (features.shape[0], None))
    check_finite("features", features)
    check_finite("targets", targets)
    if features.shape[0] < features.shape[1]:
        raise ValueError(
            f"a least-squares fit needs at least as many samples as features, got "
            f"{features.shape[0]} samples of {features.shape[1]} features"
        )
    coefficients = np.linalg.lstsq(features, targets, rcond=None)[0]
    residual = targets - features @ coefficients
    ss_res = np.sum(residual**2, axis=0)
    about_mean = np.sum((targets - targets.mean(axis=0)) ** 2, axis=0)
    about_zero = np.sum(targets**2, axis=0)
    with np.errstate(divide="ignore", invalid="ignore"):
        explained = np.where(about_mean > 0, 1 - ss_res / about_mean, np.nan)
        raw = np.where(about_zero > 0, 1 - ss_res / about_zero, np.nan)
    return LeastSquaresFit(coefficients, explained, raw, np.sqrt(ss_res / len(targets)))


def _constant_basis(y: Array) -> Array:
    """psi(y) = 1: a constant command matrix G."""
    return jnp.ones(1)


def pooled_variance_explained(fit: LeastSquaresFit, targets, *, about_mean: bool = True) -> float:
    """The share of variance of all targets (N, m) together that `fit` explains,
    1 - sum_j SS_res,j / sum_j SS_j (about the targets' means, or about zero), e.g. of
    both components of p'' at once as the seed reports one number for eq. (58)."""
    targets = np.asarray(targets, float)
    targets = targets[:, None] if targets.ndim == 1 else targets
    check_shape("targets", targets, (None, fit.rms_residual.shape[0]))
    centred = targets - targets.mean(axis=0) if about_mean else targets
    residual = len(targets) * fit.rms_residual**2
    return float(1 - np.sum(residual) / np.sum(centred**2))


def dynamics_features(ys, commands, passive_basis: Callable, command_basis: Callable | None = None):
    """The regressors of rate ~ Theta^T phi(y) + sum_j psi_j(y) Gamma_j v~: for each
    sample [phi(y), psi(y) kron v~] (N, k_phi + k_psi nv); ys (N, ny), commands (N, nv),
    passive_basis phi: y -> (k_phi,), command_basis psi: y -> (k_psi,) (default 1, a
    constant G)."""
    ys, commands = jnp.asarray(ys, jnp.float64), jnp.asarray(commands, jnp.float64)
    check_shape("commands", commands, (ys.shape[0], None))
    command_basis = command_basis or _constant_basis

    def one(y, v):
        return jnp.concatenate([passive_basis(y), jnp.kron(command_basis(y), v)])

    return np.asarray(jax.vmap(one)(ys, commands))


class DynamicsFit(NamedTuple):
    """A fitted rate model: passive (k_phi, m) = Theta, command (k_psi, m, nv) = the
    Gamma_j, and the fit's statistics (`LeastSquaresFit`)."""

    passive: np.ndarray
    command: np.ndarray
    fit: LeastSquaresFit


def fit_dynamics(
    ys, commands, rates, passive_basis: Callable, command_basis: Callable | None = None
) -> DynamicsFit:
    """Eqs. (32)-(33) / (58) by least squares: rates (N, m) ~ Theta^T phi(y) + sum_j
    psi_j(y) Gamma_j v~, from samples ys (N, ny), commands v~ (N, nv); see
    `dynamics_features`. The rates are what the model predicts: y' (eqs. 32-33) or,
    for y = [p; p'], the hand acceleration p'' (eq. 58)."""
    features = dynamics_features(ys, commands, passive_basis, command_basis)
    rates = np.asarray(rates, float)
    rates = rates[:, None] if rates.ndim == 1 else rates
    fit = least_squares_fit(features, rates)
    k_phi = np.asarray(passive_basis(jnp.asarray(ys)[0])).shape[0]
    nv = np.asarray(commands).shape[1]
    command = fit.coefficients[k_phi:].reshape(-1, nv, rates.shape[1]).transpose(0, 2, 1)
    return DynamicsFit(fit.coefficients[:k_phi], command, fit)


class BasisDynamics(AbstractHighLevelDynamics):
    """A fitted model (`fit_dynamics`) as high-level dynamics y' = f(y) + G(y) v:
    f(y) = Theta^T phi(y), G(y) = sum_j psi_j(y) Gamma_j (eqs. 32-33), or, when
    `second_order` (y = [p; p'] and the fitted rates p'', as eq. 58), y' = [p'; Theta^T
    phi(y)] and G(y) = [0; sum_j psi_j(y) Gamma_j]. With phi(y) = y and psi = 1 this is
    `second_order_dynamics(Theta^T, Gamma_1)`. The bases are the fit's (pure functions of
    y, jittable), so the low level of eq. (11) can use any fitted nonlinear model."""

    passive: Array
    command: Array
    passive_basis: Callable
    command_basis: Callable
    second_order: bool = eqx.field(static=True)

    def __init__(
        self,
        fit: DynamicsFit,
        passive_basis: Callable,
        command_basis: Callable | None = None,
        *,
        second_order: bool = False,
    ):
        if not isinstance(fit, DynamicsFit):
            raise TypeError(f"fit must be a DynamicsFit, got {type(fit).__name__}")
        self.passive = jnp.asarray(fit.passive, jnp.float64)
        self.command = jnp.asarray(fit.command, jnp.float64)
        self.passive_basis = passive_basis
        self.command_basis = command_basis or _constant_basis
        self.second_order = bool(second_order)
        y = jax.ShapeDtypeStruct((self.ny,), jnp.float64)
        for name, basis, size in (
            ("passive_basis", self.passive_basis, self.passive.shape[0]),
            ("command_basis", self.command_basis, self.command.shape[0]),
        ):
            shape = jax.eval_shape(basis, y).shape
            if shape != (size,):
                raise ValueError(
                    f"{name} gives {shape} for y of shape ({self.ny},); the fit has {size} "
                    "coefficients per rate"
                )

    @property
    def ny(self) -> int:
        m = self.passive.shape[1]
        return 2 * m if self.second_order else m

    @property
    def nv(self) -> int:
        return self.command.shape[2]

    def f(self, y: Array) -> Array:
        rate = self.passive.T @ self.passive_basis(y)
        if not self.second_order:
            return rate
        return jnp.concatenate([y[rate.shape[0] :], rate])

    def G(self, y: Array) -> Array:
        gain = jnp.einsum("j,jmv->mv", self.command_basis(y), self.command)
        if not self.second_order:
            return gain
        return jnp.concatenate([jnp.zeros_like(gain), gain])


def fit_quadratic_cost(commands, costs) -> tuple[np.ndarray, LeastSquaresFit]:
    """Eq. (34) / (58): the symmetric R (nv, nv) of r ~ v~^T R v~ by least squares on
    the products v~_i v~_j, i <= j, from commands (N, nv) and costs r (N,)."""
    commands = np.asarray(commands, float)
    check_shape("costs", np.asarray(costs), (commands.shape[0],))
    rows, cols = np.triu_indices(commands.shape[1])
    products = commands[:, rows] * commands[:, cols]
    fit = least_squares_fit(products, costs)
    R = np.zeros((commands.shape[1],) * 2)
    upper = fit.coefficients[:, 0] / np.where(rows == cols, 1.0, 2.0)
    R[rows, cols] = upper
    R[cols, rows] = upper
    return R, fit


def passive_mismatch(plant: AbstractPlant, task_map: Callable, x) -> Array:
    """The infinitesimal form of eq. (35) at x (nx,): D(H a)(x) N(x) (ny, nx - ny), the
    change of H a along an orthonormal basis N of the tangent space of the level set of
    h (the null space of H(x), of full row rank). Zero for every x iff H a is constant
    on (connected) level sets, i.e. iff an exact f(y) = H a exists (eq. 32)."""
    if not isinstance(plant, AbstractPlant):
        raise TypeError(f"plant must be an AbstractPlant, got {type(plant).__name__}")
    x = jnp.asarray(x, jnp.float64)
    check_shape("x", x, (plant.nx,))

    def passive_rate(x):
        return jax.jacfwd(task_map)(x) @ plant.drift(x)

    return jax.jacfwd(passive_rate)(x) @ null_space_basis(jax.jacfwd(task_map)(x))


def task_rates(plant: AbstractPlant, task_map: Callable, states, controls) -> Array:
    """The learning targets of eqs. (32)-(33): y' = H(x) (a(x) + B(x) u) (N, ny) for
    samples of states (N, nx) and the controls (N, nu) applied in them."""
    states, controls = jnp.asarray(states, jnp.float64), jnp.asarray(controls, jnp.float64)
    check_shape("states", states, (None, plant.nx))
    check_shape("controls", controls, (states.shape[0], plant.nu))

    def rate(x, u):
        return jax.jvp(task_map, (x,), (plant.dynamics(x, u),))[1]

    return jax.vmap(rate)(states, controls)


def hand_force(chain: AbstractMechanicalPlant, states, torques) -> Array:
    """The hand force v~ = (J J^T)^-1 J tau (N, ny) [N] of section 5.1's fit (eq. 58), the
    least-squares solution of J^T v~ = tau, for states (N, nx) and torques (N, nq)."""
    states, torques = jnp.asarray(states, jnp.float64), jnp.asarray(torques, jnp.float64)
    check_shape("states", states, (None, chain.nx))
    check_shape("torques", torques, (states.shape[0], chain.nq))

    def force(x, tau):
        J = chain.output_jacobian(x[: chain.nq])
        return spd_solve(J @ J.T, J @ tau)

    return jax.vmap(force)(states, torques)


class HandModel(NamedTuple):
    """Eq. (58)'s model fitted to data (`fit_hand_model`): the second-order high-level
    dynamics p'' = F y + f0 + G v~, the control cost matrix R of r ~ v~^T R v~, and the
    fit's statistics: pdd_explained (the pooled share of the variance of p'', about the
    mean), pdd_explained_raw (about zero), r_explained, r_explained_raw, and
    R_min_eigenvalue (R is a cost for an LQ high level only where it is positive)."""

    dynamics: LinearHighLevelDynamics
    R: np.ndarray
    stats: dict[str, float]


def hand_model_data(chain: AbstractMechanicalPlant, states, torques, weight: float) -> dict:
    """Eq. (58)'s data set from samples of a controller's states (N, nx) and torques (N,
    nq): y = [p; p'] (N, 2 ny) (`hand_state`), p'' (N, ny), the hand force v~ (N, ny)
    (`hand_force`) and the control cost r = weight |tau|^2 (N,) (section 5.1: weight =
    w dt)."""
    states, torques = jnp.asarray(states, jnp.float64), jnp.asarray(torques, jnp.float64)
    y, pdd, force = map(np.asarray, _hand_model_arrays(chain, states, torques))
    r = weight * np.sum(np.square(np.asarray(torques)), axis=1)
    return {"y": y, "pdd": pdd, "force": force, "r": r}


@eqx.filter_jit
def _hand_model_arrays(chain: AbstractMechanicalPlant, states, torques):
    """y, p'' and v~ of `hand_model_data` in one compiled program."""
    pdd = task_rates(chain, chain.hand_state, states, torques)[:, chain.ny :]
    return jax.vmap(chain.hand_state)(states), pdd, hand_force(chain, states, torques)


def fit_hand_model(data: dict, *, affine: bool) -> HandModel:
    """Eq. (58) fitted to `hand_model_data`: p'' ~ F y + G v~ (+ f0 if affine, a constant
    the seed's eq. 58 lacks; it carries gravity) and r ~ v~^T R v~, by least squares."""
    m = data["pdd"].shape[1]

    def basis(y):
        return jnp.concatenate([y, jnp.ones(1)]) if affine else y

    fit = fit_dynamics(data["y"], data["force"], data["pdd"], basis)
    R, cost_fit = fit_quadratic_cost(data["force"], data["r"])
    theta = fit.passive.T
    f0 = theta[:, 2 * m] if affine else None
    stats = {
        "pdd_explained": pooled_variance_explained(fit.fit, data["pdd"]),
        "pdd_explained_raw": pooled_variance_explained(fit.fit, data["pdd"], about_mean=False),
        "r_explained": float(cost_fit.variance_explained[0]),
        "r_explained_raw": float(cost_fit.variance_explained_raw[0]),
        "R_min_eigenvalue": float(np.linalg.eigvalsh(R).min()),
    }
    return HandModel(second_order_dynamics(theta[:, : 2 * m], fit.command[0], f0), R, stats)


def refit(fit: Callable, run: Callable, trajectory, count: int) -> list:
    """Section 3.4's iterative refitting: fit a high-level model to the data of the last
    controller's trajectory, run the controller built on it, repeat `count` times.

    fit(trajectory) -> a model, or None where the data cannot give one (non-finite
    data, a fitted cost that is not positive definite): the iteration stops there;
    run(model) -> the new controller's trajectory. Returns [(model, trajectory), ...],
    one pair per completed refit (at most `count`)."""
    if not (isinstance(count, int) and not isinstance(count, bool) and count >= 0):
        raise ValueError(f"count must be an integer >= 0, got {count!r}")
    rounds = []
    for _ in range(count):
        model = fit(trajectory)
        if model is None:
            break
        trajectory = run(model)
        rounds.append((model, trajectory))
    return rounds
