"""Iterative LQG with control bounds for any plant (Todorov & Li 2005; Tassa et al. 2014).

The problem: over N knots of dt seconds of the simulator's discretization
x_{k+1} = F(x_k, u_k) = `reachkit.sim.plant_step(plant, x_k, u_k, dt, integrator)`,

    minimize  J(u) = sum_{k<N} l(x_k, u_k, k) + l_f(x_N)   s.t.  u_min <= u_k <= u_max,

from a fixed x_0. Each iteration linearizes F (fx, fu by `jax.jacfwd`) and quadratizes
the cost (`jax.hessian`) along the nominal trajectory; as in iLQG, the second-order
terms of the dynamics (V_x . F_xx) are dropped (Gauss-Newton). The backward pass
(Todorov & Li 2005) computes

    Q_x = l_x + fx^T V'_x,   Q_u = l_u + fu^T V'_x,   Q_xx = l_xx + fx^T V'_xx fx,
    Q_uu = l_uu + fu^T V'_xx fu,   Q_ux = l_ux + fu^T V'_xx fx,

regularized as Q_uu + mu I, and solves at each knot the box QP
min 1/2 du^T Q_uu du + Q_u^T du s.t. u_min - u_k <= du <= u_max - u_k by projected
Newton (`box_qp`, Tassa et al. 2014 Algorithm 3), which gives the feedforward step k_k;
the feedback gain is K_k = -Q_uu,ff^{-1} Q_ux,f on the free controls and 0 on the
clamped ones (Tassa et al. 2014). The forward pass rolls out
u = u_k + alpha k_k + K_k (x - x_k), projected onto the box (as in Tassa et al.
2014 and Crocoddyl's BoxDDP: the step stays feasible), with a backtracking line search on alpha that
accepts when the actual reduction is at least `armijo` times the expected one,
alpha dV_1 + alpha^2 dV_2. By default (`ILQGOptions.unconstrained_start`) the
backward pass ignores the bounds until a first full step (alpha = 1) is accepted, the
forward pass projecting onto them all the same, as Crocoddyl's BoxFDDP does until its
iterate is feasible: from a start far from the optimum the box QPs clamp most knots
with K = 0, and the steps they allow are short. Convergence is declared only in the
box-constrained phase. mu follows Tassa's quadratic schedule (Tassa, Erez &
Todorov 2012): raised on a failed backward pass (Q_uu not positive
definite on the free set) or line search, lowered after an accepted step.

Control-multiplicative noise u_i (1 + sigma_i eps_i), eps ~ N(0, 1) per step and
component, adds to the expected cost-to-go the term 1/2 sum_i sigma_i^2 u_i^2
F_i^T V'_xx F_i, F_i the i-th column of fu (the control-dependent noise terms of
Todorov & Li 2005, with C_i(u) = sigma_i F_i u_i; no state-dependent noise). The solver adds its
derivatives to Q_u and Q_uu, so noise makes the controller use less control where
V'_xx is large. The line search then compares J + 1/2 sum_k sum_i n_ki u_ki^2, the
noise term with its weights n_ki = sigma_i^2 F_i^T V'_xx F_i frozen at the last backward
pass: the objective whose derivatives the backward pass used (the reported costs are J).

Written here rather than taken from a package: trajax (the JAX iLQR) has no control
bounds in its backward pass and no multiplicative noise; Crocoddyl (the reference of
the tests) cannot be jitted, vmapped or differentiated through JAX.

References
----------
Todorov, E. & Li, W. (2005). A generalized iterative LQG method for locally-optimal
    feedback control of constrained nonlinear stochastic systems. ACC, 300-306.
Tassa, Y., Erez, T. & Todorov, E. (2012). Synthesis and stabilization of complex
    behaviors through online trajectory optimization. IROS (regularization schedule).
Tassa, Y., Mansard, N. & Todorov, E. (2014). Control-limited differential dynamic
    programming. ICRA.
Todorov, E., Li, W. & Pan, X. (2005). From task parameters to motor synergies: a
    hierarchical framework for approximately optimal control of redundant
    manipulators. J. Robot. Syst. 22(11), eq. (60) (the reaching cost).
"""

from __future__ import annotations

import abc
from typing import Any

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jax import Array

from ..._linalg import cholesky_lower, cholesky_solve
from ..._validate import check_finite, check_shape, is_concrete
from ...plants._plant import AbstractPlant
from ...plants.discretization import INTEGRATORS, plant_step
from ...task import Task
from .._controller import AbstractController
from .box_qp import CONVERGED as QP_CONVERGED
from .box_qp import NOT_POSITIVE_DEFINITE, box_qp, free_solve

# status codes of ILQGSolution.status
CONVERGED = 0  # relative cost change or expected reduction below the tolerance
MAX_ITERATIONS = 1
REGULARIZATION_EXHAUSTED = 2  # mu rose above mu_max without an accepted step
NOT_FINITE = 3  # the initial rollout or its cost is not finite
STATUS_NAMES = ("converged", "max_iterations", "regularization_exhausted", "not_finite")


class AbstractCost(eqx.Module):
    """A trajectory cost: running l(x (nx,), u (nu,), k) per knot k = 0..N-1 (k an int
    scalar, traced) and final l_f(x_N). Pure JAX functions, twice differentiable."""

    @abc.abstractmethod
    def running(self, x: Array, u: Array, k: Array) -> Array: ...

    @abc.abstractmethod
    def final(self, x: Array) -> Array: ...

    def derivatives(self, x: Array, u: Array, k: Array) -> tuple[Array, ...]:
        """(l_x, l_u, l_xx, l_xu, l_uu) of the running cost at one knot, the terms of the
        backward pass: by autodiff here; a subclass may give an approximation (e.g.
        Gauss-Newton, `LowLevelCost`)."""
        l_x, l_u = jax.grad(self.running, argnums=(0, 1))(x, u, k)
        (l_xx, l_xu), (_, l_uu) = jax.hessian(self.running, argnums=(0, 1))(x, u, k)
        return l_x, l_u, l_xx, l_xu, l_uu

    def total(self, states: Array, controls: Array) -> Array:
        """J = sum_k l(x_k, u_k, k) + l_f(x_N) of a trajectory: states (N+1, nx), controls
        (N, nu) (e.g. a simulated trial, where `rollout` gives the open-loop one)."""
        knots = jnp.arange(controls.shape[0])
        running = jax.vmap(self.running)(states[:-1], controls, knots)
        return jnp.sum(running) + self.final(states[-1])


class ReachingCost(AbstractCost):
    """The reaching cost of Todorov-Li-Pan eq. (60), in output space p = plant.output(x):

        l(x, u, k) = u^T R u + w_window s_k |p - p*|^2,   s_k = 1 for k dt > t_on else 0,
        l_f(x) = w_final |p(x_N) - p*|^2 + w_velocity |x_v|^2,

    per knot (not multiplied by dt, as the seed's "cost per step"). x_v are the
    velocities of the position states (x[n_position : 2 n_position], qd of a mechanical
    plant). target p* (ny,) [output units, m for a hand]; R (nu, nu) [1/u^2];
    w_final, w_window [1/m^2]; w_velocity [s^2/m^2 or s^2/rad^2]; t_on [s]; dt [s].
    """

    plant: AbstractPlant
    target: Array
    R: Array
    final_weight: Array
    velocity_weight: Array
    window_weight: Array
    t_on: Array
    dt: Array

    def __init__(
        self,
        plant: AbstractPlant,
        target: Array,
        R: Array,
        *,
        final_weight: float = 1.0,
        velocity_weight: float = 0.0,
        window_weight: float = 0.0,
        t_on: float = 0.0,
        dt: float = 1.0,
    ):
        check_shape("target", target, (plant.ny,))
        check_shape("R", R, (plant.nu, plant.nu))
        for name, value in (("target", target), ("R", R)):
            check_finite(name, value)
        self.plant = plant
        self.target = jnp.asarray(target, jnp.float64)
        self.R = jnp.asarray(R, jnp.float64)
        self.final_weight = jnp.asarray(final_weight, jnp.float64)
        self.velocity_weight = jnp.asarray(velocity_weight, jnp.float64)
        self.window_weight = jnp.asarray(window_weight, jnp.float64)
        self.t_on = jnp.asarray(t_on, jnp.float64)
        self.dt = jnp.asarray(dt, jnp.float64)

    def _position_error(self, x: Array) -> Array:
        error = self.plant.output(x) - self.target
        return error @ error

    def running(self, x: Array, u: Array, k: Array) -> Array:
        window = jnp.where(k * self.dt > self.t_on, self.window_weight, 0.0)
        return u @ self.R @ u + window * self._position_error(x)

    def final(self, x: Array) -> Array:
        n = self.plant.n_position
        velocity = x[n : 2 * n]
        return self.final_weight * self._position_error(x) + self.velocity_weight * (
            velocity @ velocity
        )


class ILQGOptions(eqx.Module):
    """Solver settings. max_iterations (static) bounds the outer loop; tolerance: stop
    when the relative cost change of an accepted step, or the expected reduction
    relative to the cost, is below it; mu_init, mu_min, mu_max, mu_factor: Tassa's
    schedule (mu below mu_min is set to 0); line_search_steps alphas 2^-j (static);
    armijo: the accepted fraction of the expected reduction; unconstrained_start
    (static): until the first full step (alpha = 1) is accepted, the backward pass
    ignores the bounds (unconstrained gains, every control with feedback) and only
    the forward pass projects onto them, as Crocoddyl's BoxFDDP does until its
    iterate is feasible; a start far from the optimum, where the box QPs clamp most
    knots with K = 0, otherwise takes short steps. The solver converges only in the
    box-constrained phase."""

    max_iterations: int = eqx.field(static=True, default=100)
    tolerance: float = 1e-10
    mu_init: float = 0.0
    mu_min: float = 1e-8
    mu_max: float = 1e10
    mu_factor: float = 2.0
    line_search_steps: int = eqx.field(static=True, default=12)
    armijo: float = 0.1
    unconstrained_start: bool = eqx.field(static=True, default=True)

    def __check_init__(self):
        for name in ("max_iterations", "line_search_steps"):
            value = getattr(self, name)
            if not (isinstance(value, int) and value >= 1):
                raise ValueError(f"{name} must be a positive integer, got {value!r}")
        if not isinstance(self.unconstrained_start, bool):
            raise TypeError(
                f"unconstrained_start must be True or False, got {self.unconstrained_start!r}"
            )
        checks = (
            ("tolerance", self.tolerance > 0, "> 0"),
            ("mu_init", self.mu_init >= 0, ">= 0"),
            ("mu_min", 0 < self.mu_min < self.mu_max, "in (0, mu_max)"),
            ("mu_factor", self.mu_factor > 1, "> 1"),
            ("armijo", 0 < self.armijo < 1, "in (0, 1)"),
        )
        for name, ok, expected in checks:
            if not ok:
                raise ValueError(f"{name} must be {expected}, got {getattr(self, name)!r}")


class ILQGSolution(eqx.Module):
    """The locally optimal solution and its convergence report.

    x (N+1, nx) and u (N, nu) the nominal trajectory; K (N, nu, nx) the feedback gains
    (0 on the controls clamped at a bound); k (N, nu) the last feedforward step;
    free (N, nu) bool, the controls not clamped by the last backward pass; cost J;
    costs (max_iterations + 1,) J after each iteration (costs[0] the initial one),
    NaN past `n_costs` valid entries; iterations; mu the final regularization; status
    (see the module's codes, `STATUS_NAMES`); qp_failures: knots whose box QP did not
    converge in the last backward pass.
    """

    x: Array
    u: Array
    K: Array
    k: Array
    free: Array
    cost: Array
    costs: Array
    n_costs: Array
    iterations: Array
    mu: Array
    status: Array
    qp_failures: Array


def rollout(plant, cost, x0, u, dt, integrator="rk4") -> tuple[Array, Array]:
    """The open-loop trajectory x (N+1, nx) of controls u (N, nu) from x0 and its cost J
    (`lax.scan` of `plant_step`)."""

    def step(x, inputs):
        uk, k = inputs
        return plant_step(plant, x, uk, dt, integrator), (x, cost.running(x, uk, k))

    xN, (xs, running) = jax.lax.scan(step, x0, (u, jnp.arange(u.shape[0])))
    return jnp.concatenate([xs, xN[None]]), jnp.sum(running) + cost.final(xN)


def _linearize(plant, cost, x, u, dt, integrator):
    """Dynamics Jacobians fx (N, nx, nx), fu (N, nx, nu) and the cost's derivatives
    along the trajectory, by autodiff."""
    step = lambda x, u: plant_step(plant, x, u, dt, integrator)  # noqa: E731
    fx, fu = jax.vmap(jax.jacfwd(step, argnums=(0, 1)))(x[:-1], u)
    knots = jnp.arange(u.shape[0])
    l_x, l_u, l_xx, l_xu, l_uu = jax.vmap(cost.derivatives)(x[:-1], u, knots)
    final = (jax.grad(cost.final)(x[-1]), jax.hessian(cost.final)(x[-1]))
    return (fx, fu, l_x, l_u, l_xx, jnp.swapaxes(l_xu, 1, 2), l_uu), final


def _backward_pass(derivatives, final, u, k_prev, u_min, u_max, mu, sigma, bounded=True):
    """The box-constrained backward pass: gains k (N, nu), K (N, nu, nx), free (N, nu),
    the expected reduction terms (dV1, dV2), the noise weights n (N, nu), and whether
    every Q_uu + mu I was positive definite on its free set (and how many QPs did not
    converge). bounded (static) False: every bound is infinite, and each knot's QP is
    solved by one Cholesky solve instead of `box_qp` (the same minimizer)."""
    fx, fu, l_x, l_u, l_xx, l_ux, l_uu = derivatives

    def knot(carry, inputs):
        Vx, Vxx, dV = carry
        fx, fu, lx, lu, lxx, lux, luu, uk, k0 = inputs
        Vxx_fu = Vxx @ fu
        noise = sigma**2 * jnp.einsum("xi,xi->i", fu, Vxx_fu)  # sigma_i^2 F_i^T Vxx F_i
        Qx = lx + fx.T @ Vx
        Qu = lu + fu.T @ Vx + noise * uk
        Qxx = lxx + fx.T @ Vxx @ fx
        Quu = luu + fu.T @ Vxx_fu + jnp.diag(noise)
        Qux = lux + Vxx_fu.T @ fx
        Quu_reg = 0.5 * (Quu + Quu.T) + mu * jnp.eye(uk.shape[0])
        if bounded:
            qp = box_qp(Quu_reg, Qu, u_min - uk, u_max - uk, k0)
            k, free, status = qp.x, qp.free, qp.status
            K = -free_solve(qp.chol, free, Qux)
        else:  # the QP's unconstrained minimizer, as box_qp's first Newton step
            chol = cholesky_lower(Quu_reg)
            k, K = -cholesky_solve(chol, Qu), -cholesky_solve(chol, Qux)
            free = jnp.ones(uk.shape, bool)
            status = jnp.where(jnp.all(jnp.isfinite(chol)), QP_CONVERGED, NOT_POSITIVE_DEFINITE)
        Vx = Qx + K.T @ Quu @ k + K.T @ Qu + Qux.T @ k
        Vxx = Qxx + K.T @ Quu @ K + K.T @ Qux + Qux.T @ K
        dV = dV + jnp.array([k @ Qu, 0.5 * k @ Quu @ k])
        ok = status != NOT_POSITIVE_DEFINITE  # else: the best point found in the box
        outputs = (k, K, free, noise, ok, status != QP_CONVERGED)
        return (Vx, 0.5 * (Vxx + Vxx.T), dV), outputs

    inputs = (fx, fu, l_x, l_u, l_xx, l_ux, l_uu, u, k_prev)
    (_, _, dV), (k, K, free, noise, ok, unconverged) = jax.lax.scan(
        knot, (final[0], final[1], jnp.zeros(2)), inputs, reverse=True
    )
    return k, K, free, dV, noise, jnp.all(ok), jnp.sum(unconverged)


def _forward_pass(plant, cost, x_nom, u_nom, k, K, alpha, u_min, u_max, dt, integrator):
    """The closed-loop rollout u = clip(u_k + alpha k_k + K_k (x - x_k)) and its cost."""

    def step(x, inputs):
        xk, uk, kk, Kk, knot = inputs
        u = jnp.clip(uk + alpha * kk + Kk @ (x - xk), u_min, u_max)
        return plant_step(plant, x, u, dt, integrator), (x, u, cost.running(x, u, knot))

    inputs = (x_nom[:-1], u_nom, k, K, jnp.arange(u_nom.shape[0]))
    xN, (xs, us, running) = jax.lax.scan(step, x_nom[0], inputs)
    J = jnp.sum(running) + cost.final(xN)
    return jnp.concatenate([xs, xN[None]]), us, jnp.where(jnp.isfinite(J), J, jnp.inf)


def _noise_cost(noise, u):
    return 0.5 * jnp.sum(noise * u**2)


def _line_search(plant, cost, x, u, J, k, K, dV, noise, options, u_min, u_max, dt, integrator):
    """Backtracking on alpha = 1, 1/2, ...: the first step whose actual reduction of
    J + `_noise_cost` is >= armijo (-(alpha dV1 + alpha^2 dV2)) and > 0; returns
    (accepted, whether at alpha = 1, x, u, J, reduction)."""

    def cond(s):
        return (~s[0]) & (s[1] < options.line_search_steps)

    def body(s):
        _, j, *_ = s
        alpha = 0.5**j
        x_new, u_new, J_new = _forward_pass(
            plant, cost, x, u, k, K, alpha, u_min, u_max, dt, integrator
        )
        expected = -(alpha * dV[0] + alpha**2 * dV[1])
        reduction = J + _noise_cost(noise, u) - J_new - _noise_cost(noise, u_new)
        accepted = (reduction >= options.armijo * expected) & (reduction > 0)
        return accepted, j + 1, x_new, u_new, J_new, reduction

    accepted, tried, x_new, u_new, J_new, reduction = jax.lax.while_loop(
        cond, body, (jnp.asarray(False), jnp.asarray(0), x, u, J, jnp.asarray(0.0))
    )
    return accepted, tried == 1, x_new, u_new, J_new, reduction


def _raise_mu(mu, delta, options):
    delta = jnp.maximum(options.mu_factor, delta * options.mu_factor)
    return jnp.maximum(options.mu_min, mu * delta), delta


def _lower_mu(mu, delta, options):
    delta = jnp.minimum(1 / options.mu_factor, delta / options.mu_factor)
    mu = mu * delta
    return jnp.where(mu > options.mu_min, mu, 0.0), delta


def _check_inputs(plant, cost, x0, u_init, dt, integrator, noise):
    if not isinstance(plant, AbstractPlant):
        raise TypeError(f"plant must be an AbstractPlant, got {type(plant).__name__}")
    if not isinstance(cost, AbstractCost):
        raise TypeError(f"cost must be an AbstractCost, got {type(cost).__name__}")
    if integrator not in INTEGRATORS:
        raise ValueError(f"integrator must be one of {INTEGRATORS}, got {integrator!r}")
    check_shape("x0", x0, (plant.nx,))
    check_shape("u_init", u_init, (None, plant.nu))
    if u_init.shape[0] < 1:
        raise ValueError("u_init must hold at least one knot (N >= 1, nu), got N = 0")
    check_shape("noise", noise, (plant.nu,))
    for name, value in (("x0", x0), ("u_init", u_init), ("noise", noise)):
        check_finite(name, value)
    if is_concrete(dt) and not (np.ndim(dt) == 0 and 0 < float(dt) < np.inf):
        raise ValueError(f"dt must be a positive number of seconds, got {dt!r}")
    if is_concrete(noise) and np.any(np.asarray(noise) < 0):
        raise ValueError(f"noise levels must be >= 0, got {np.asarray(noise).tolist()}")


def ilqg(
    plant: AbstractPlant,
    cost: AbstractCost,
    x0: Array,
    u_init: Array,
    dt: float | Array,
    *,
    integrator: str = "rk4",
    noise: float | Array = 0.0,
    options: ILQGOptions | None = None,
) -> ILQGSolution:
    """Locally optimal controls and feedback gains of `cost` for `plant` by iLQG.

    Main arguments: plant (its u_min, u_max bound every control exactly); cost (an
    `AbstractCost`); x0 (nx,) the initial state; u_init (N, nu) the initial controls
    (projected onto the bounds), which fix the horizon N; dt [s] the knot spacing.
    Other: integrator of `plant_step` (static); noise: sigma (nu,) or a scalar, the
    control-multiplicative noise level (0: deterministic iLQR); options.

    Jittable end to end (the outer loop is a `lax.while_loop` of at most
    options.max_iterations iterations) and vmappable over x0, u_init or the cost's
    fields (e.g. targets). Raises TypeError/ValueError for wrong arguments; numerical
    failure is reported in the solution's `status` and `qp_failures`.
    """
    options = ILQGOptions() if options is None else options
    x0 = jnp.asarray(x0, jnp.float64)
    u_init = jnp.asarray(u_init, jnp.float64)
    noise = jnp.broadcast_to(jnp.asarray(noise, jnp.float64), (plant.nu,))
    _check_inputs(plant, cost, x0, u_init, dt, integrator, noise)
    u_min, u_max = plant.u_min, plant.u_max
    bounded = not (is_concrete(u_min, u_max) and np.all(np.isinf(u_min)) & np.all(np.isinf(u_max)))
    u = jnp.clip(u_init, u_min, u_max)
    x, J = rollout(plant, cost, x0, u, dt, integrator)
    n_iter = options.max_iterations
    costs = jnp.full(n_iter + 1, jnp.nan).at[0].set(J)
    # Linearized inside the loop only (one traced copy): zeros until the first iteration.
    shapes = jax.eval_shape(lambda: _linearize(plant, cost, x, u, dt, integrator))
    derivatives, final = jax.tree.map(lambda a: jnp.zeros(a.shape, a.dtype), shapes)
    zeros_K = jnp.zeros(u.shape + (plant.nx,))
    init = dict(
        x=x, u=u, J=J, k=jnp.zeros_like(u), K=zeros_K, free=jnp.ones(u.shape, bool),
        derivatives=derivatives, final=final, fresh=jnp.asarray(False), costs=costs,
        it=jnp.asarray(0),
        mu=jnp.asarray(options.mu_init, jnp.float64), delta=jnp.asarray(1.0),
        qp_failures=jnp.asarray(0),
        status=jnp.where(jnp.isfinite(J), -1, NOT_FINITE),
        boxed=jnp.asarray(not (options.unconstrained_start and bounded)),
    )  # fmt: skip

    def iteration(s: dict[str, Any]) -> dict[str, Any]:
        derivatives, final = jax.lax.cond(
            s["fresh"],
            lambda: (s["derivatives"], s["final"]),
            lambda: _linearize(plant, cost, s["x"], s["u"], dt, integrator),
        )
        # before the box phase: the backward pass sees no bounds (options)
        lower = jnp.where(s["boxed"], u_min, -jnp.inf)
        upper = jnp.where(s["boxed"], u_max, jnp.inf)
        k, K, free, dV, weights, pd, qp_failures = _backward_pass(
            derivatives, final, s["u"], s["k"], lower, upper, s["mu"], noise, bounded
        )
        accepted, full_step, x_new, u_new, J_new, reduction = _line_search(
            plant,
            cost,
            s["x"],
            s["u"],
            s["J"],
            k,
            K,
            dV,
            weights,
            options,
            u_min,
            u_max,
            dt,
            integrator,
        )
        accepted = accepted & pd
        expected = -(dV[0] + dV[1])
        small = pd & (expected <= options.tolerance * jnp.abs(s["J"]))
        change = jnp.where(accepted, reduction, 0.0)
        converged = s["boxed"] & (
            small | (accepted & (change <= options.tolerance * jnp.abs(s["J"])))
        )
        x, u = jnp.where(accepted, x_new, s["x"]), jnp.where(accepted, u_new, s["u"])
        J = jnp.where(accepted, J_new, s["J"])
        mu, delta = jax.lax.cond(accepted, _lower_mu, _raise_mu, s["mu"], s["delta"], options)
        it = s["it"] + 1
        status = jnp.select(
            [converged, ~accepted & (mu > options.mu_max), it >= n_iter],
            [CONVERGED, REGULARIZATION_EXHAUSTED, MAX_ITERATIONS],
            -1,
        )
        return dict(
            x=x, u=u, J=J, k=jnp.where(pd, k, s["k"]), K=jnp.where(pd, K, s["K"]),
            free=jnp.where(pd, free, s["free"]), derivatives=derivatives, final=final,
            fresh=~accepted,
            costs=s["costs"].at[it].set(J), it=it, mu=mu, delta=delta,
            qp_failures=qp_failures, status=status,
            boxed=s["boxed"] | (accepted & full_step),
        )  # fmt: skip

    s = jax.lax.while_loop(lambda s: s["status"] < 0, iteration, init)
    return ILQGSolution(
        x=s["x"], u=s["u"], K=s["K"], k=s["k"], free=s["free"], cost=s["J"],
        costs=s["costs"], n_costs=s["it"] + 1, iterations=s["it"], mu=s["mu"],
        status=s["status"], qp_failures=s["qp_failures"],
    )  # fmt: skip


class ILQGController(AbstractController):
    """The closed-loop iLQG policy u = clip(u_k + K_k (x - x_k)) at knot k: the k-th
    call of `step` uses knot min(k, N - 1). Runs in `reachkit.sim.simulate` with the
    solve's dt and integrator. state: the knot index (int scalar)."""

    plant: AbstractPlant
    x: Array
    u: Array
    K: Array

    def __init__(self, plant: AbstractPlant, solution: ILQGSolution):
        if not isinstance(solution, ILQGSolution):
            raise TypeError(f"solution must be an ILQGSolution, got {type(solution).__name__}")
        self.plant, self.x, self.u, self.K = plant, solution.x, solution.u, solution.K

    def init(self, x0: Array, task: Task) -> Array:
        return jnp.asarray(0)

    def step(self, state: Array, x: Array, t: Array) -> tuple[Array, Array]:
        k = jnp.minimum(state, self.u.shape[0] - 1)
        u = self.u[k] + self.K[k] @ (x - self.x[k])
        return self.plant.clip_control(u), state + 1
