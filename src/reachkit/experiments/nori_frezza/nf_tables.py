"""Nori & Frezza 2005, Tables 2-5 and the printed equations behind them: each printed
value beside its derivation, and the seed's errata as seed checks.

Section 8 prints the arm's dynamics (Table 2, from Table 1's parameters), its
input-output linearization (Table 3, eqs. (34)-(35)), the minimum-jerk primitives
(Table 4, eqs. (40), (42)) and the optimal convergence points (Table 5, eq. (39)).
Here the printed expressions are data (the constants below, copied from the seed's
text); the library derives each quantity, and the checks put one beside the other:
invariants that the derivation is right without the seed (Pinocchio, y'' = v), seed
checks for each printed table, with an erratum where the seed prints a wrong value.
Appendix C's eq. (59) and Appendix D's prose around eq. (62) are checked the same way.
No rollout: every quantity is a closed form at a few fixed postures and times.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import ClassVar

import jax
import jax.numpy as jnp
import numpy as np
import scipy.linalg
from matplotlib.figure import Figure

from ... import plants
from ...control.baselines.feedback_linearization import io_linearization
from ...control.optimal.lq import integrator_chain, minimum_energy
from ...control.primitives.combinators import combinator_matrix
from ...control.primitives.convergence_points import (
    expected_combinator_energy,
    minimum_combinator_energy,
    table5_points,
)
from ...control.primitives.primitive_set import table4_primitives
from ...control.primitives.time_scaling import TimeScaledPrimitives
from ...plants import Chain
from ...plants.urdf import to_pinocchio
from ..base import Check, Experiment, ExperimentConfig, Result, Table, invariant, register, seed

# ----------------------------------------------------------------- tolerances

#: Table 2 prints 4 decimals: each printed coefficient is within half a unit of its
#: last digit (5e-5) of the value it rounds.
PRINT_HALF_UNIT = 5e-5
#: Float64 round-off of the closed forms here: eps = 2.2e-16 times the condition
#: numbers of M and J at the postures (below 100) and a few dozen operations on
#: values below 10 (SI units of each check).
ROUND_OFF = 1e-12
#: Round-off of y'' = J qdd + Jdot qd under a linearizing torque: u up to 10 N m through
#: M^-1 and J^-1 (conditions below 100 each) [m/s^2].
ACCELERATION_ROUND_OFF = 1e-10
#: The library's minimum-jerk gains (matrix exponentials of the triple integrator's
#: Hamiltonian) agree with the closed-form quintic to 1e-10 relative (their test);
#: Table 4's values here are below 10 [m, m/s, m/s^2].
TABLE4_TOLERANCE = 1e-9

# ----------------------------------------------------------------- the seed, as printed

#: Table 2's M(q) [kg m^2]: M = TABLE2_M[..., 0] + TABLE2_M[..., 1] cos q2.
TABLE2_M = np.array([[[0.1529, 0.0953], [0.0368, 0.0477]], [[0.0368, 0.0477], [0.0368, 0.0]]])
#: Table 2's C(q, qd) [kg m^2 / s]: C = sin q2 (TABLE2_C @ qd), its first row read as
#: the 2 x 2 matrix's [-h qd2, -h (qd1 + qd2)] (cells 2 and 3 one sum, signs negative).
TABLE2_C = np.array([[[0.0, -0.0477], [-0.0477, -0.0477]], [[0.0477, 0.0], [0.0, 0.0]]])
#: The first row of Table 2's C, cell by cell, as the seed's text prints it.
TABLE2_C_FIRST_ROW = ("0477 sin(q2) qd2", "0477 sin(q2) qd1", "0477 sin(q2) qd2")
#: Table 3's link lengths in h and J [m].
TABLE3_LENGTHS = (0.33, 0.34)
#: Table 3 measures the angles from the y axis: its output is ours with x and y exchanged.
TABLE3_AXES = np.array([1, 0])
#: Table 4's profiles, each a sum of c t^a / T^b over the terms (c, a, b):
#: zeta^k = (y0 - y_f^k) ZETA, z_d^k = [y0 + (y0 - y_f^k) POSITION; (y0 - y_f^k) VELOCITY].
TABLE4_ZETA = ((180.0, 2, 4), (-120.0, 3, 5), (-60.0, 1, 3))
TABLE4_POSITION = ((15.0, 4, 4), (-6.0, 5, 5), (-10.0, 3, 3))
TABLE4_VELOCITY = ((60.0, 3, 4), (-30.0, 4, 5), (-30.0, 2, 3))
#: Eq. (42)'s Lambda for Table 4's convergence points.
EQ42_LAMBDA = np.array([[1.0, 0.0, 1.0], [0.0, 1.0, 1.0], [1.0, 1.0, 1.0]])

#: Table 2's entries in the figure: (matrix, (row, column), marker).
ENTRIES = (
    ("m", (0, 0), "C0o"),
    ("m", (0, 1), "C1s"),
    ("m", (1, 1), "C2^"),
    ("c", (0, 0), "C4v"),
    ("c", (0, 1), "C5D"),
    ("c", (1, 0), "C6P"),
)
#: Table 2's distinct coefficients: M11 = a + b cos q2, M12 = c + d cos q2, M22 = e and
#: C = h sin q2 [kg m^2] (the names read 'entry: what the coefficient multiplies').
COEFFICIENT_NAMES = ("M11: 1", "M11: cos q2", "M12: 1", "M12: cos q2", "M22: 1", "C: h/sin q2")
#: Postures at which the chain's M and C give those coefficients: q2 = pi/2 (cos = 0)
#: and q2 = 0, with qd = (1, 0) so that C21 = h qd1.
COEFFICIENT_POSTURES = np.array([[0.0, np.pi / 2, 1.0, 0.0], [0.0, 0.0, 1.0, 0.0]])

TABLE2_M_CLAIM = (
    "Table 2: M(q) = [[.0953 cos q2 + .1529, .0477 cos q2 + .0368], [.0477 cos q2 + "
    ".0368, .0368]] kg m^2 for the arm of Table 1"
)
TABLE2_C_CLAIM = (
    "Table 2: C(q, qd) = [[-.0477 sin(q2) qd2, -.0477 sin(q2) (qd1 + qd2)], [.0477 "
    "sin(q2) qd1, 0]] kg m^2/s for the arm of Table 1 (its first row read as a 2 x 2 row: "
    "see 'Table 2: C's first row')"
)
TABLE3_HJ_CLAIM = (
    "Table 3: h(q) = [0.33 sin q1 + 0.34 sin(q1 + q2), 0.33 cos q1 + 0.34 cos(q1 + q2)], "
    "J(q) = [[0.33 cos q1 + 0.34 cos(q1 + q2), 0.34 cos(q1 + q2)], [-0.33 sin q1 - 0.34 "
    "sin(q1 + q2), -0.34 sin(q1 + q2)]]"
)
TABLE3_BETA_CLAIM = (
    "Table 3: beta(x) = [-C(q, qd) + M(q) J(q) dJ/dt] qd, so that u = alpha v + beta "
    "gives y'' = v (eqs. (34)-(35))"
)
TABLE4_ZETA_CLAIM = (
    "Table 4: zeta^k(z0, t) = (y0 - y_f^k) [180 t^2/T^4 - 120 t^3/T^5 - 60 t/T^3] "
    "(minimum jerk, eq. (40), null initial and final velocity)"
)
TABLE4_NOMINAL_CLAIM = (
    "Table 4: z_d^k(z0, t) = [y0 + (y0 - y_f^k)(15 s^4 - 6 s^5 - 10 s^3); (y0 - y_f^k) "
    "(60 t^3/T^4 - 30 t^4/T^5 - 30 t^2/T^3)], s = t / T"
)
EQ42_CLAIM = "eq. (42): lambda(y_f) = Lambda^-1 y_f, Lambda = [[1, 0, 1], [0, 1, 1], [1, 1, 1]]"
TABLE5_CLAIM = (
    "Table 5: the optimally positioned convergence points z_f^1 = 3^(-1/4) [0, -sqrt(2/3), "
    "0, 0], z_f^2 = 3^(-1/4) [-1/sqrt(2), 1/sqrt(6), 0, 0], z_f^3 = 3^(-1/4) [1/sqrt(2), "
    "1/sqrt(6), 0, 0] (minimum E[lambda^T lambda], Prop. 9)"
)
APPENDIX_D_TARGET_CLAIM = (
    "Appendix D: this observation suggests a way for finding v in (29) so as to drive the "
    "system from [q_i; qd_i] to [q_i; qd_f] in the time interval [0, T / alpha]"
)
APPENDIX_D_STATES_CLAIM = (
    "Appendix D: the input (62) drives the system (29) from [q_i; q_i] to [q_f; q_f] in "
    "the time interval [0, T / alpha]"
)
EQ59_CLAIM = (
    "Appendix C, eq. (59): the trajectory in response to lambda_1 zeta^1 + lambda_2 zeta^2 "
    "is z(z0, t) = e^{AT} z0 + lambda_1 I_1(z0, t) + lambda_2 I_2(z0, t)"
)


@dataclass(frozen=True)
class NFTables(Experiment):
    """The seed's printed tables against their derivation (Nori & Frezza 2005, section 8).

    Table 2: M and C of the Table 1 arm (`plants.get("nori_frezza_arm")`: CRBA and the
    Christoffel symbols, checked against Pinocchio) at the `postures` (q, qd) [rad,
    rad/s], beside the printed expressions `TABLE2_M`, `TABLE2_C`; their least-squares
    ratio derived/printed, with the bound that Table 2's 4 decimals allow. Table 3: h
    and J as printed (angles from the y axis, `TABLE3_AXES`), alpha = M J^-1 and the
    printed beta, whose y'' = v is measured under the arm's forward dynamics with the
    command `v` [m/s^2] (our choice). Table 4: the printed minimum-jerk zeta^k and z_d^k
    against `table4_primitives(T)` (T = `movement_time` [s], the seed gives none; the
    printed forms hold for any T) from rest at `table4_starts` [m] at `table4_times`
    samples; eq. (42)'s Lambda. Table 5: the printed points' E[lambda^T lambda] against
    Appendix F's minimum (targets uniform on the unit disk). Appendix D: the state that
    eq. (62) drives `timescale_start` to `timescale_goal` (Appendix D's minimum-energy
    primitives, n = 4) at t = 0 and T / `alpha`. Appendix C: eq. (59) against the
    superposition (61) of Table 4's feedforward primitives from `eq59_start` (moving)
    towards `eq59_target` [m]. Every size runs the same closed forms.
    """

    id: ClassVar[str] = "nf-tables"
    title: ClassVar[str] = "Nori-Frezza Tables 2-5: printed values against their derivation"
    seed: ClassVar[str] = (
        "nori-frezza-2005-motion-primitives: section 8, Tables 1-5, eqs. (34)-(35), (42), "
        "(59), (62)"
    )
    description: ClassVar[str] = (
        "Section 8 prints the arm's M and C (Table 2, from Table 1), its input-output "
        "linearization alpha, beta (Table 3, eqs. (34)-(35)), the minimum-jerk primitives "
        "(Table 4, eqs. (40)-(42)) and the optimal convergence points (Table 5, eq. (39)); "
        "each printed value is put beside its derivation at a few postures. Table 2 "
        "prints M and C at half their value, Table 3's beta does not give y'' = v, and "
        "eqs. (42), (59) and Appendix D's prose have typos; Tables 4 and 5 are reproduced."
    )

    postures: tuple[tuple[float, float, float, float], ...] = (
        (0.3, 0.4, 1.0, -0.5),
        (-0.8, 1.2, -2.0, 1.5),
        (1.1, 2.0, 0.7, 2.2),
        (0.5, -1.6, -1.2, -0.8),
    )
    v: tuple[float, float] = (1.0, -0.5)
    movement_time: float = 1.0
    table4_starts: tuple[tuple[float, float], ...] = ((0.1, 0.45), (-0.2, 0.3))
    table4_times: int = 6
    alpha: float = 2.0
    timescale_start: tuple[float, float, float, float] = (0.2, -0.1, 0.3, 0.5)
    timescale_goal: tuple[float, float, float, float] = (0.6, 0.4, -0.2, 0.1)
    eq59_start: tuple[float, float, float, float] = (0.1, 0.45, 0.3, -0.2)
    eq59_target: tuple[float, float] = (0.3, 0.6)

    def __post_init__(self):
        postures = np.asarray(self.postures, dtype=float)
        if postures.ndim != 2 or postures.shape[1] != 4 or not np.all(np.isfinite(postures)):
            raise ValueError(
                f"postures must be finite states (q1, q2, qd1, qd2), got {self.postures!r}"
            )
        if np.min(np.abs(np.sin(postures[:, 1]))) < 0.1:
            raise ValueError(
                "every posture needs |sin q2| >= 0.1 (J invertible for Table 3, C nonzero for "
                f"Table 2), got q2 = {postures[:, 1].tolist()}"
            )
        if not (self.movement_time > 0 and self.alpha > 0 and self.table4_times >= 2):
            raise ValueError(
                "movement_time and alpha must be > 0 and table4_times >= 2, got "
                f"{self.movement_time!r}, {self.alpha!r}, {self.table4_times!r}"
            )

    def run(self, config: ExperimentConfig) -> Result:
        """Derive every table's quantities and evaluate the printed ones (closed forms)."""
        arm = plants.get("nori_frezza_arm")
        states = np.asarray(self.postures, dtype=float)
        terms = _chain_terms(arm, np.concatenate([states, COEFFICIENT_POSTURES]))
        derived = {k: v[: len(states)] for k, v in terms.items()}
        table2 = _table2(derived, states)
        return {
            "postures": states,
            **{f"derived_{k}": v for k, v in derived.items()},
            **{f"pinocchio_{k}": v for k, v in _pinocchio_terms(arm, states).items()},
            **table2,
            **_table2_coefficients(terms, len(states)),
            **_table3(arm, states, derived, table2, np.asarray(self.v, dtype=float)),
            **self._table4(),
            **_table5(),
            **self._appendix_d(),
        }

    def _table4(self) -> Result:
        """Table 4's zeta^k, z_d^k printed and derived, eq. (42)'s Lambda, and eq. (59)."""
        T = self.movement_time
        primitive_set = table4_primitives(T)
        times = np.linspace(0.0, T, self.table4_times)
        y0 = np.asarray(self.table4_starts, dtype=float)
        rest = np.concatenate([y0, np.zeros_like(y0)], axis=1)
        starts = np.vstack([rest, np.asarray(self.eq59_start, dtype=float)])
        feedforward, nominal = _primitive_profiles(primitive_set, starts, times)  # one compile
        goals = np.asarray(primitive_set.task_points)
        d = y0[:, None, None, :] - goals[None, None, :, :]  # (starts, 1, K, 2)
        at = _table4_profile
        printed_nominal = np.concatenate(
            [
                y0[:, None, None, :] + d * at(TABLE4_POSITION, times, T),
                d * at(TABLE4_VELOCITY, times, T),
            ],
            axis=-1,
        )
        return {
            "table4_times": times,
            "table4_derived_zeta": feedforward[: len(rest)],
            "table4_printed_zeta": d * at(TABLE4_ZETA, times, T),
            "table4_derived_nominal": nominal[: len(rest)],
            "table4_printed_nominal": printed_nominal,
            "eq42_derived_lambda": np.asarray(combinator_matrix(goals)),
            "eq42_target_size": np.asarray(goals.shape[1]),
            **self._eq59(primitive_set, times, nominal[-1]),
        }

    def _eq59(self, primitive_set, times: np.ndarray, nominal: np.ndarray) -> Result:
        """Eq. (59) as printed, e^{AT} z0 + sum_k lambda_k I_k(z0, t), I_k = z^k - e^{At} z0,
        beside the superposition (61) sum_k lambda_k z^k (Prop. 3, `PrimitiveSet.trajectory`),
        from the primitives' trajectories z^k(z0, t) (times, K, n) from `eq59_start`."""
        z0 = np.asarray(self.eq59_start, dtype=float)
        target = jnp.asarray(self.eq59_target, dtype=float)
        lam = np.asarray(primitive_set.combinators(target))
        A = np.asarray(primitive_set.problem.A)
        free = np.stack([scipy.linalg.expm(A * t) @ z0 for t in times])  # e^{At} z0
        integrals = nominal - free[:, None, :]
        end = scipy.linalg.expm(A * self.movement_time) @ z0
        return {
            "eq59_printed": end + np.einsum("k,tkn->tn", lam, integrals),
            "eq59_superposition": np.asarray(
                jax.vmap(lambda t: primitive_set.trajectory(jnp.asarray(z0), t, target))(
                    jnp.asarray(times)
                )
            ),
        }

    def _appendix_d(self) -> Result:
        """The state eq. (62) drives the start to at t = 0 and t = T / alpha."""
        T, alpha = self.movement_time, self.alpha
        primitives = TimeScaledPrimitives(minimum_energy(*integrator_chain(2, 2), T))
        z0, zf = (jnp.asarray(z, dtype=float) for z in (self.timescale_start, self.timescale_goal))
        at = jax.jit(jax.vmap(lambda t: primitives.scaled_nominal(z0, zf, t, alpha)))
        return {
            "timescale_start": np.asarray(z0),
            "timescale_goal": np.asarray(zf),
            "timescale_states": np.asarray(at(jnp.array([0.0, T / alpha]))),
        }

    def checks(self, result: Result) -> list[Check]:
        """Invariants: the derivations hold without the seed. Seed: each printed table."""
        return [
            *_derivation_invariants(result),
            *_table2_checks(result),
            *_table3_checks(result),
            *_table4_checks(result),
            _table5_check(result),
            *_appendix_checks(result),
        ]

    def plot(self, result: Result, folder: Path) -> list[Path]:
        """Table 2's entries derived / printed over the postures, and y'' - v under Table
        3's printed beta and under ours (log axis)."""
        figure = Figure(figsize=(11, 4.5), layout="constrained")
        ratios, residuals = figure.subplots(1, 2)
        postures = np.arange(1, len(result["postures"]) + 1)
        for k, (name, (i, j), marker) in enumerate(ENTRIES):
            derived, printed = result[f"derived_{name}"], result[f"table2_printed_{name}"]
            shown = np.abs(printed[:, i, j]) > 0
            ratio = derived[shown, i, j] / printed[shown, i, j]
            offset = 0.06 * (k - (len(ENTRIES) - 1) / 2)  # side by side at each posture
            label = f"{name.upper()}{i + 1}{j + 1}"
            ratios.plot(postures[shown] + offset, ratio, marker, linestyle="none", label=label)
        ratios.axhline(1.0, color="C3", lw=1, label="as printed (ratio 1)")
        ratios.axhline(2.0, color="0.4", lw=1, ls="--", label="ratio 2")
        ratios.set(
            xlabel="posture",
            ylabel="derived from Table 1 / printed in Table 2",
            title="Table 2: every entry of M and C is printed at half",
            ylim=(0.8, 2.2),
            xticks=postures,
        )
        ratios.legend(fontsize="small", ncols=2, loc="center right")
        floor = 1e-17  # m/s^2: exact zeros shown at the axis floor
        for key, label, marker in (
            ("table3_printed_residual", "Table 3's beta as printed (Table 1's M, C)", "C3o"),
            ("table3_table2_residual", "Table 3's beta as printed (2 x Table 2's M, C)", "C1x"),
            ("table3_ours_residual", "beta of io_linearization (corrected)", "C0s"),
        ):
            residual = np.linalg.norm(result[key], axis=-1)
            residuals.semilogy(postures, np.maximum(residual, floor), marker, label=label)
        residuals.axhline(ACCELERATION_ROUND_OFF, color="0.4", lw=1, ls=":", label="round-off")
        residuals.set(
            xlabel="posture",
            ylabel="|y'' - v| [m/s^2]",
            title="Table 3: does u = alpha v + beta give y'' = v?",
            xticks=postures,
        )
        residuals.legend(fontsize="small", loc="center right")
        figure.suptitle(self.title)
        path = Path(folder) / "tables.png"
        figure.savefig(path, dpi=110)
        return [path]

    def tables(self, result: Result) -> dict[str, Table]:
        """Table 2's coefficients: printed, derived from Table 1, and their ratio."""
        printed, derived = result["table2_printed_coefficients"], result["table2_coefficients"]
        return {
            "Table 2 coefficients [kg m^2]": {
                "coefficient": np.array(COEFFICIENT_NAMES),
                "printed": printed,
                "derived (Table 1)": derived,
                "derived / printed": derived / printed,
            }
        }


# ----------------------------------------------------------------- derivations


def _chain_terms(arm: Chain, states: np.ndarray) -> dict[str, np.ndarray]:
    """M, C, the hand Jacobian J, Jdot qd, alpha and beta (eq. (34)) of the chain at
    each state [q, qd] (P, 4): one compiled call, vmapped over the states."""

    def one(x):
        q, qd = x[:2], x[2:]
        alpha, beta = io_linearization(arm, x)
        return {
            "m": arm.mass_matrix(q),
            "c": arm.coriolis_matrix(q, qd),
            "fk": arm.output(x),
            "j": arm.output_jacobian(q),
            "jdot_qd": arm.output_jdot_qdot(q, qd),
            "alpha": alpha,
            "beta": beta,
        }

    terms = jax.jit(jax.vmap(one))(jnp.asarray(states))
    return {k: np.asarray(v) for k, v in terms.items()}


def _output_acceleration(arm: Chain, states: np.ndarray, torques: np.ndarray) -> np.ndarray:
    """y'' = J qdd + Jdot qd (..., 2) [m/s^2] under the torques u (S, ..., 2) [N m] at
    the states (S, 4), qdd from the chain's forward dynamics (eq. (1))."""

    def one(x, u):
        q, qd = x[:2], x[2:]
        qdd = arm.forward_dynamics(q, qd, u)
        return arm.output_jacobian(q) @ qdd + arm.output_jdot_qdot(q, qd)

    batch = jax.vmap(jax.vmap(one, in_axes=(None, 0)))
    return np.asarray(jax.jit(batch)(jnp.asarray(states), jnp.asarray(torques)))


def _pinocchio_terms(arm: Chain, states: np.ndarray) -> dict[str, np.ndarray]:
    """M (crba), C (computeCoriolisMatrix), the hand Jacobian and Jdot qd (the tip's
    classical acceleration at qdd = 0) by Pinocchio at each state (P, 4)."""
    import pinocchio as pin  # here, not at import: registering the experiments stays light

    model, tip = to_pinocchio(arm)
    data = model.createData()
    axes = np.asarray(arm.task_axes)
    frame = pin.LOCAL_WORLD_ALIGNED
    out = {"m": [], "c": [], "j": [], "jdot_qd": []}
    for x in states:
        q, qd = x[:2], x[2:]
        upper = np.triu(pin.crba(model, data, q))
        out["m"].append(upper + np.triu(upper, 1).T)
        out["c"].append(np.array(pin.computeCoriolisMatrix(model, data, q, qd)))
        pin.forwardKinematics(model, data, q, qd, np.zeros(2))
        pin.updateFramePlacements(model, data)
        jacobian = pin.computeFrameJacobian(model, data, q, tip, frame)
        out["j"].append(jacobian[axes])
        acceleration = pin.getFrameClassicalAcceleration(model, data, tip, frame)
        out["jdot_qd"].append(acceleration.linear[axes])
    return {k: np.stack(v) for k, v in out.items()}


def _printed_entries(coefficients: np.ndarray, basis: np.ndarray):
    """A printed table's entries sum_b coefficients[i, j, b] basis[p, b] (P, 2, 2) and
    the bound on their print error, PRINT_HALF_UNIT sum_b |basis[p, b]| over the
    printed (nonzero) coefficients (each rounded to 4 decimals)."""
    values = np.einsum("ijb,pb->pij", coefficients, basis)
    bound = PRINT_HALF_UNIT * np.einsum("ijb,pb->pij", coefficients != 0, np.abs(basis))
    return values, bound


def _scale(derived: np.ndarray, printed: np.ndarray, bound: np.ndarray) -> tuple[float, float]:
    """The least-squares ratio s = sum D P / sum P^2 of derived D to printed P entries and
    the bound sum |P| e / sum P^2 on |s / s_true - 1| that the print errors e allow when
    D = s_true P_exact exactly."""
    norm = np.sum(printed**2)
    return float(np.sum(derived * printed) / norm), float(np.sum(np.abs(printed) * bound) / norm)


def _table2(derived: dict[str, np.ndarray], states: np.ndarray) -> Result:
    """Table 2's M and C as printed at the states (P, 4) beside the derived ones, the
    bounds on their print errors, and the least-squares ratios derived / printed."""
    q2, qd = states[:, 1], states[:, 2:]
    printed_m, bound_m = _printed_entries(TABLE2_M, np.stack([np.ones_like(q2), np.cos(q2)], 1))
    printed_c, bound_c = _printed_entries(TABLE2_C, np.sin(q2)[:, None] * qd)
    scale_m, scale_m_bound = _scale(derived["m"], printed_m, bound_m)
    scale_c, scale_c_bound = _scale(derived["c"], printed_c, bound_c)
    return {
        "table2_printed_m": printed_m,
        "table2_bound_m": bound_m,
        "table2_printed_c": printed_c,
        "table2_bound_c": bound_c,
        "table2_m_scale": np.asarray(scale_m),
        "table2_m_scale_bound": np.asarray(scale_m_bound),
        "table2_c_scale": np.asarray(scale_c),
        "table2_c_scale_bound": np.asarray(scale_c_bound),
    }


def _table2_coefficients(terms: dict[str, np.ndarray], first: int) -> Result:
    """Table 2's distinct coefficients (`COEFFICIENT_NAMES`) derived from the chain's M
    and C at `COEFFICIENT_POSTURES` (rows `first`, `first` + 1 of `terms`) and printed."""
    m_half, m_zero = terms["m"][first], terms["m"][first + 1]
    derived = [m_half[0, 0], m_zero[0, 0] - m_half[0, 0], m_half[0, 1]]
    derived += [m_zero[0, 1] - m_half[0, 1], m_half[1, 1], terms["c"][first, 1, 0]]
    printed = [*TABLE2_M[0, 0], *TABLE2_M[0, 1], TABLE2_M[1, 1, 0], TABLE2_C[1, 0, 0]]
    return {
        "table2_coefficients": np.asarray(derived),
        "table2_printed_coefficients": np.asarray(printed),
    }


def _table3_h(q: np.ndarray) -> np.ndarray:
    """Table 3's h(q) as printed (P, 2) [m], q (P, 2)."""
    l1, l2 = TABLE3_LENGTHS
    q1, q12 = q[:, 0], q[:, 0] + q[:, 1]
    return np.stack([l1 * np.sin(q1) + l2 * np.sin(q12), l1 * np.cos(q1) + l2 * np.cos(q12)], 1)


def _table3_j(q: np.ndarray) -> np.ndarray:
    """Table 3's J(q) as printed (P, 2, 2) [m], q (P, 2)."""
    l1, l2 = TABLE3_LENGTHS
    q1, q12 = q[:, 0], q[:, 0] + q[:, 1]
    first = np.stack([l1 * np.cos(q1) + l2 * np.cos(q12), l2 * np.cos(q12)], -1)
    second = np.stack([-l1 * np.sin(q1) - l2 * np.sin(q12), -l2 * np.sin(q12)], -1)
    return np.stack([first, second], 1)


def _table3_beta(m: np.ndarray, c: np.ndarray, j: np.ndarray, jdot_qd, qd) -> np.ndarray:
    """Table 3's beta as printed, [-C + M J dJ/dt] qd = -C qd + M J (Jdot qd) (P, 2) [N m],
    for M, C, a J (P, 2, 2) and Jdot qd, qd (P, 2)."""
    return -np.einsum("pij,pj->pi", c, qd) + np.einsum("pij,pjk,pk->pi", m, j, jdot_qd)


def _table3(arm: Chain, states: np.ndarray, derived, table2: Result, v: np.ndarray) -> Result:
    """Table 3's h, J, alpha and beta as printed (in its frame, angles from the y axis)
    beside ours, and y'' - v under u = alpha v + beta for the printed beta (with Table
    1's M and C, and with Table 2's doubled) and for ours."""
    q, qd = states[:, :2], states[:, 2:]
    m, c = derived["m"], derived["c"]
    j3 = _table3_j(q)
    jdot_qd3 = derived["jdot_qd"][:, TABLE3_AXES]  # Table 3's frame: x and y exchanged
    m2, c2 = 2 * table2["table2_printed_m"], 2 * table2["table2_printed_c"]
    alpha3 = m @ np.linalg.inv(j3)
    command = np.broadcast_to(v, qd.shape)
    laws = (
        (alpha3, _table3_beta(m, c, j3, jdot_qd3, qd)),
        (m2 @ np.linalg.inv(j3), _table3_beta(m2, c2, j3, jdot_qd3, qd)),
        (derived["alpha"], derived["beta"]),
    )
    torques = np.stack([np.einsum("pij,pj->pi", a, command) + b for a, b in laws], 1)
    ydd = _output_acceleration(arm, states, torques)  # (P, 3, 2), our frame
    return {
        "table3_h": _table3_h(q),
        "table3_j": j3,
        "table3_alpha": alpha3,
        "table3_flipped_beta": _table3_beta(m, c, np.linalg.inv(j3), jdot_qd3, qd),
        "table3_v": command,
        "table3_printed_residual": ydd[:, 0, TABLE3_AXES] - command,
        "table3_table2_residual": ydd[:, 1, TABLE3_AXES] - command,
        "table3_ours_residual": ydd[:, 2] - command,
    }


def _primitive_profiles(primitive_set, starts: np.ndarray, times: np.ndarray):
    """zeta^k(z0, t) (S, T, K, m) and z_d^k(z0, t) (S, T, K, n) of a `PrimitiveSet` for
    the starts z0 (S, n) at the times (T,): one compiled call."""

    def one(z0, t):
        return primitive_set.feedforward(z0, t), primitive_set.nominal(z0, t)

    batch = jax.vmap(jax.vmap(one, in_axes=(None, 0)), in_axes=(0, None))
    feedforward, nominal = jax.jit(batch)(jnp.asarray(starts), jnp.asarray(times))
    return np.asarray(feedforward), np.asarray(nominal)


def _table4_profile(terms, times: np.ndarray, T: float) -> np.ndarray:
    """sum over (c, a, b) of c t^a / T^b at the times, shaped (1, T, 1, 1) to broadcast
    over (starts, times, primitives, coordinates)."""
    values = sum(c * times**a / T**b for c, a, b in terms)
    return values[None, :, None, None]


def _table5() -> Result:
    """Table 5's printed points, their E[lambda^T lambda] and Appendix F's minimum (unit
    disk, n = 2)."""
    points = table5_points()
    return {
        "table5_points": points,
        "table5_energy": np.asarray(expected_combinator_energy(points[:, :2])),
        "minimum_energy": np.asarray(minimum_combinator_energy(2)),
    }


# ----------------------------------------------------------------- checks


def _relative(a: np.ndarray, b: np.ndarray) -> float:
    """max |a - b| / max |b|."""
    return float(np.max(np.abs(a - b)) / np.max(np.abs(b)))


def _derivation_invariants(result: Result) -> list[Check]:
    """The derivations hold independently of the seed: Pinocchio's dynamics, twice
    Table 2, y'' = v under our alpha, beta, the corrected beta and eq. (62)'s end states."""
    pinocchio = max(
        _relative(result[f"derived_{k}"], result[f"pinocchio_{k}"])
        for k in ("m", "c", "j", "jdot_qd")
    )
    twice = [
        np.abs(result[f"derived_{k}"] - 2 * result[f"table2_printed_{k}"])
        / (2 * result[f"table2_bound_{k}"] + ROUND_OFF)
        for k in ("m", "c")
    ]
    states = result["timescale_states"]
    targets = np.stack([result["timescale_start"], result["timescale_goal"]])
    flipped = np.max(np.abs(result["derived_beta"] + result["table3_flipped_beta"]))
    return [
        invariant(
            "Table 1 dynamics = Pinocchio",
            "M, C, the hand Jacobian J and Jdot qd of the Table 1 arm (CRBA, Christoffel "
            "symbols, autodiff) equal Pinocchio's (crba, computeCoriolisMatrix, frame "
            "Jacobian, classical acceleration) to round-off, relative",
            pinocchio,
            "<=",
            ROUND_OFF,
            note=f"largest relative difference over M, C, J and Jdot qd at "
            f"{len(result['postures'])} postures (q, qd) = "
            + "; ".join(_posture(x) for x in result["postures"]),
        ),
        invariant(
            "2 x Table 2 = Table 1's M and C",
            "every entry of M and C derived from Table 1 is within print precision of twice "
            "Table 2's (each printed coefficient within 5e-5 of half the derived one)",
            float(max(np.max(t) for t in twice)),
            "<=",
            1.0,
            note="largest |derived - 2 printed| in units of the bound twice the print "
            "precision (4 decimals, 5e-5 per printed coefficient) allows; Table 2's C read "
            "as the 2 x 2 [-h qd2, -h (qd1 + qd2)], [h qd1, 0].",
        ),
        invariant(
            "eq. (35): y'' = v under our alpha, beta",
            "u = alpha v + beta of `io_linearization` gives y'' = v at every posture (the "
            "arm's forward dynamics, y'' = J qdd + Jdot qd) [m/s^2]",
            float(np.max(np.abs(result["table3_ours_residual"]))),
            "<=",
            ACCELERATION_ROUND_OFF,
            note=f"v = {result['table3_v'][0].tolist()} m/s^2 at every posture",
        ),
        invariant(
            "Table 3's beta corrected",
            "beta of `io_linearization` = C qd - M J^-1 (dJ/dt) qd, the negative of the "
            "printed [-C + M J dJ/dt] qd with J^-1 for J (N = 0 for this arm) [N m]",
            float(flipped),
            "<=",
            ROUND_OFF,
        ),
        invariant(
            "eq. (62) from z0 to z_f in T / alpha",
            "the state (62) drives z0 = [q_0; qd_0] to is z0 at t = 0 and z_f = [q_f; qd_f] "
            "at t = T / alpha (`TimeScaledPrimitives.scaled_nominal`, minimum energy)",
            float(np.max(np.abs(states - targets))),
            "<=",
            ROUND_OFF,
            note=f"z0 = {result['timescale_start'].tolist()}, z_f = "
            f"{result['timescale_goal'].tolist()} (rad, rad/s); the experiment nf-timescale "
            "reaches such targets by rollouts of eq. (63)",
        ),
    ]


def _posture(x: np.ndarray) -> str:
    """(q1, q2, qd1, qd2) as text."""
    return f"({x[0]:g}, {x[1]:g}, {x[2]:g}, {x[3]:g})"


def _table2_checks(result: Result) -> list[Check]:
    """Table 2's M and C against Table 1's (errata: half), and C's garbled first row."""
    derived, printed = result["table2_coefficients"], result["table2_printed_coefficients"]
    pairs = [
        f"{name} {d:.5f} (printed {p:.4f})"
        for name, d, p in zip(COEFFICIENT_NAMES, derived, printed, strict=True)
    ]
    checks = []
    for key, claim, what, coefficients in (
        ("m", TABLE2_M_CLAIM, "M", pairs[:-1]),
        ("c", TABLE2_C_CLAIM, "C", pairs[-1:]),
    ):
        scale = float(result[f"table2_{key}_scale"])
        bound = float(result[f"table2_{key}_scale_bound"])
        checks.append(
            seed(
                f"Table 2: {what}",
                claim,
                scale,
                "==",
                bound,
                expected=1.0,
                note=f"least-squares ratio of {what} derived from Table 1 to {what} as printed, "
                f"over the entries at {len(result['postures'])} postures; Table 2's 4 decimals "
                f"(5e-5 per coefficient) allow |ratio - 1| <= {bound:.2g}. It is {scale:.4f}, "
                f"2 within print precision (invariant '2 x Table 2 = Table 1's M and C'). "
                f"Derived coefficients: {', '.join(coefficients)}.",
                erratum=_table2_erratum(key, derived),
            )
        )
    checks.append(
        seed(
            "Table 2: C's first row",
            "Table 2: C's first row = [" + " | ".join(TABLE2_C_FIRST_ROW) + "] (as printed)",
            len(TABLE2_C_FIRST_ROW),
            "==",
            0,
            expected=2,
            note="cells in the first row of the printed C (a 2 x 2 matrix for the 2 joints). "
            "Read as [-h qd2, -h (qd1 + qd2)], cells 2 and 3 one sum with the illegible signs "
            "negative, it is the Coriolis matrix (Christoffel symbols) of Table 2's own M: "
            "its h = .0477 is half M11's cos q2 coefficient .0953, as it must be, and the "
            "invariant '2 x Table 2 = Table 1's M and C' holds with it.",
            erratum="Table 2 prints three cells in C's first row (`0477 sin(q2) qd2 | 0477 "
            "sin(q2) qd1 | 0477 sin(q2) qd2`, signs and decimal points illegible); the row is "
            "[-h qd2, -h (qd1 + qd2)] with h = 0.0953 sin q2 kg m^2 (Table 1).",
        )
    )
    return checks


def _table2_erratum(key: str, coefficients: np.ndarray) -> str:
    """The erratum of Table 2's M ("m") or C ("c"), with the derived coefficients."""
    a, b, c, d, e, h = coefficients
    if key == "m":
        return (
            "Table 2 prints every coefficient of M at half the value Table 1's parameters "
            f"give (e.g. M22 = .0368 kg m^2 where I2 + m2 c2^2 = {e:.4f}); the right M is "
            f"[[{b:.4f} cos q2 + {a:.4f}, {d:.4f} cos q2 + {c:.4f}], [{d:.4f} cos q2 + "
            f"{c:.4f}, {e:.4f}]] kg m^2, twice the printed one."
        )
    return (
        "Table 2 prints C's coefficient h = .0477 sin q2 at half the m2 l1 c2 sin q2 = "
        f"{h:.4f} sin q2 kg m^2 that Table 1 gives; the right C is twice the printed one."
    )


def _table3_checks(result: Result) -> list[Check]:
    """Table 3's h, J and alpha (reproduced) and beta (erratum)."""
    swap = TABLE3_AXES
    hj = max(
        np.max(np.abs(result["table3_h"] - result["derived_fk"][:, swap])),
        np.max(np.abs(result["table3_j"] - result["derived_j"][:, swap])),
    )
    alpha = _relative(result["table3_alpha"], result["derived_alpha"][:, :, swap])
    printed = float(np.max(np.abs(result["table3_printed_residual"])))
    table2 = float(np.max(np.abs(result["table3_table2_residual"])))
    return [
        seed(
            "Table 3: h and J",
            TABLE3_HJ_CLAIM,
            float(hj),
            "<=",
            ROUND_OFF,
            note="largest |printed - ours with x and y exchanged| [m] of h and J: Table 3 "
            "measures the angles from the y axis (the same arm, a convention, not an error); "
            "every Table 3 check works in its frame.",
        ),
        seed(
            "Table 3: alpha = M J^-1",
            "Table 3: alpha(x) = M(q) J^-1(q)",
            alpha,
            "<=",
            ROUND_OFF,
            note="largest relative difference between M J^-1 with Table 3's J and alpha of "
            "`io_linearization` (its columns in Table 3's frame)",
        ),
        seed(
            "Table 3: beta",
            TABLE3_BETA_CLAIM,
            printed,
            "<=",
            ACCELERATION_ROUND_OFF,
            note=f"largest |y'' - v| [m/s^2] at the postures under u = alpha v + beta with "
            f"the printed beta and Table 1's M and C (with Table 2's M and C, doubled: "
            f"{table2:.3g} m/s^2). The invariant 'Table 3's beta corrected' shows the "
            "printed form with J^-1 for J is exactly -beta; the invariant 'eq. (35): y'' = "
            "v under our alpha, beta' that the corrected beta is right.",
            erratum="Table 3 prints beta = [-C + M J dJ/dt] qd; the right beta is "
            "C qd - M J^-1 (dJ/dt) qd (+ N): both signs are flipped and J stands where J^-1 "
            "belongs.",
        ),
    ]


def _table4_checks(result: Result) -> list[Check]:
    """Table 4's zeta^k and z_d^k, eq. (42)'s Lambda (reproduced) and its lambda (erratum)."""
    zeta = np.max(np.abs(result["table4_printed_zeta"] - result["table4_derived_zeta"]))
    nominal = np.max(np.abs(result["table4_printed_nominal"] - result["table4_derived_nominal"]))
    lam = np.max(np.abs(EQ42_LAMBDA - result["eq42_derived_lambda"]))
    samples = f"{len(result['table4_times'])} times in [0, T]"
    return [
        seed(
            "Table 4: zeta^k",
            TABLE4_ZETA_CLAIM,
            float(zeta),
            "<=",
            TABLE4_TOLERANCE,
            note=f"largest |printed - `table4_primitives`' feedforward| [m/s^2], 3 primitives, "
            f"2 rest starts, {samples}: the Flash-Hogan quintic's acceleration, written with "
            "(y0 - y_f) and the signs flipped.",
        ),
        seed(
            "Table 4: z_d^k",
            TABLE4_NOMINAL_CLAIM,
            float(nominal),
            "<=",
            TABLE4_TOLERANCE,
            note=f"largest |printed - `table4_primitives`' nominal| [m, m/s], {samples}",
        ),
        seed(
            "eq. (42): Lambda",
            "eq. (42): Lambda = [[1, 0, 1], [0, 1, 1], [1, 1, 1]] for Table 4's z_f^k",
            float(lam),
            "<=",
            0.0,
            note="largest |printed - eq. (19)'s [y_f^1 y_f^2 y_f^3; 1 1 1]| of Table 4's points",
        ),
        seed(
            "eq. (42): lambda = Lambda^-1 y_f",
            EQ42_CLAIM,
            float(result["eq42_target_size"]),
            "==",
            0,
            expected=EQ42_LAMBDA.shape[1],
            note="entries of y_f, the vector eq. (42) multiplies by the 3 x 3 Lambda^-1: the "
            "product is undefined. Eq. (19), which (42) generalizes, multiplies [y_f; 1]; "
            "`PrimitiveSet.combinators` does, and its combinators sum to one.",
            erratum="Eq. (42) prints lambda(y_f) = Lambda^-1 y_f, a 3 x 3 matrix applied to the "
            "2-vector y_f; right (eq. (19)) is lambda(y_f) = Lambda^-1 [y_f; 1].",
        ),
    ]


def _table5_check(result: Result) -> Check:
    """Table 5's points attain Appendix F's minimum (reproduced)."""
    return seed(
        "Table 5: optimal points",
        TABLE5_CLAIM,
        float(result["table5_energy"]),
        "==",
        ROUND_OFF,
        expected=float(result["minimum_energy"]),
        note="E[lambda^T lambda] of the printed points (position part, targets uniform on "
        "the unit disk) against Appendix F's minimum n (n+1)^(1/n) / (n+2) + 1/(n+1), n = 2. "
        "Table 5's points are not eq. (39)'s with our L (the upper Cholesky factor): they "
        "are their image by an orthogonal map, which Note 12 allows (any L with L^T L = M; "
        "nf-fig4-table5 compares them), a choice, not an error.",
    )


def _appendix_checks(result: Result) -> list[Check]:
    """Appendix D's prose around eq. (62) and Appendix C's eq. (59) (errata)."""
    start, end = result["timescale_states"]
    q_i, q_f = result["timescale_start"][:2], result["timescale_goal"][:2]
    eq59 = np.max(np.abs(result["eq59_printed"] - result["eq59_superposition"]))
    return [
        seed(
            "Appendix D: (62) ends at [q_i; qd_f]",
            APPENDIX_D_TARGET_CLAIM,
            float(np.max(np.abs(end[:2] - q_i))),
            "<=",
            ROUND_OFF,
            note="largest |q(T / alpha) - q_i| [rad] of the state (62) drives [q_i; qd_i] to "
            f"(q_i = {q_i.tolist()}, q_f = {q_f.tolist()}): it ends at q_f (invariant 'eq. "
            "(62) from z0 to z_f in T / alpha'); the matrix equations (62)-(63) are right.",
            erratum="Appendix D says the time-scaled input drives the system from [q_i; qd_i] "
            "to [q_i; qd_f]; the target is [q_f; qd_f].",
        ),
        seed(
            "Appendix D: (62) from [q_i; q_i] to [q_f; q_f]",
            APPENDIX_D_STATES_CLAIM,
            float(max(np.max(np.abs(start[2:] - q_i)), np.max(np.abs(end[2:] - q_f)))),
            "<=",
            ROUND_OFF,
            note="largest |qd - q| [rad/s vs rad] at t = 0 (qd_i against q_i) and t = T / "
            "alpha (qd(T / alpha) against q_f): the velocities are qd_i and qd_f, not the "
            "positions (the dots of qd_i, qd_f are missing).",
            erratum="Appendix D says (62) drives the system from [q_i; q_i] to [q_f; q_f]; it "
            "drives it from [q_i; qd_i] to [q_f; qd_f].",
        ),
        seed(
            "Appendix C: eq. (59)",
            EQ59_CLAIM,
            float(eq59),
            "<=",
            ROUND_OFF,
            note="largest |printed (59) - superposition (61)| [m, m/s] over the times, Table "
            "4's three feedforward primitives from a moving start (I_k = z^k - e^{At} z0; "
            "e^{At} by SciPy): the difference is (e^{AT} - e^{At}) z0, nonzero when z0 "
            "moves. Eq. (60) has the right e^{At}.",
            erratum="Eq. (59) prints z(z0, t) = e^{AT} z0 + lambda_1 I_1 + lambda_2 I_2; the "
            "free response is e^{At} z0, as eq. (60) has it.",
        ),
    ]


register(NFTables())
