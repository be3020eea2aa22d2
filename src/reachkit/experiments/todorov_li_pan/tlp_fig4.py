"""Todorov, Li & Pan 2005, section 5.1 (Fig. 4): five ways to turn a desired hand
acceleration into torques on the planar manipulators of 2 to 10 links.

For each manipulator (`planar_family(n)`), random states q in [-pi, pi]^n, qd in
[-1, 1]^n and desired hand accelerations p''* in [-10, 10]^2 m/s^2; each method computes
tau: the hierarchical controller (eq. 53) and the operational space formulation (eq.
45), the dynamic methods, and the kinematic ones of eq. (56) (Moore-Penrose,
dynamically consistent, impedance, each by section 5.1's recipe with dt = 0.01 s and
Jdot qd compensated; the literal recipe is computed too, for the 2-DOF claim). Fig. 4b's
index is the control energy |tau|^2, Fig. 4c's the hand acceleration error |p'' -
p''*| under control-multiplicative noise tau_i (1 + 0.1 eps_i), averaged over the
states (and their medians).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import ClassVar

import jax
import jax.numpy as jnp
import numpy as np
from matplotlib.figure import Figure

from ... import plants
from ..._linalg import condition_bound, spd_solve
from ...control.baselines import (
    hierarchical_torque,
    kinematic_torque,
    operational_space_torque,
)
from ...control.baselines.operational_space import HandTerms, hand_acceleration, hand_terms
from ...plants.chain import Chain
from ..base import (
    Check,
    Experiment,
    ExperimentConfig,
    Result,
    Table,
    by_size,
    invariant,
    register,
    seed,
)

#: Fig. 4's methods, in the seed's order of performance (best first).
METHODS = (
    "hierarchical",
    "operational_space",
    "dynamically_consistent",
    "impedance",
    "moore_penrose",
)
KINEMATIC = METHODS[2:]
LABELS = {
    "hierarchical": "hierarchical (eq. 53)",
    "operational_space": "operational space (eq. 45)",
    "dynamically_consistent": "dynamically consistent",
    "impedance": "impedance control",
    "moore_penrose": "Moore-Penrose",
}
NOISE = 0.1  # the seed's control-multiplicative noise level
LOOKAHEAD = 0.01  # s, section 5.1's dt of the kinematic methods
#: Round-off allowance of a torque's solves, in eps times cond(J M^-1)^2 cond(M) |p''*|
#: (a Gram solve of J M^-1 and one of M, each backward stable).
ROUND_OFF = 1e3
RESIDUAL = 1e-8  # m/s^2, the bound on the noiseless residual away from singularities
SEED_IDENTICAL = "In the nonredundant case [DOF = 2] all methods are identical (section 5.1)."
SEED_REACH = (
    "Despite this complication, both kinematic and dynamic methods achieved the desired "
    "end-effector acceleration in the absence of noise. (section 5.1)"
)
SEED_ENERGY = (
    "The dynamic methods outperform the kinematic ones, and in particular our method "
    "(hierarchical control) outperforms all others. (section 5.1, Fig. 4b)"
)
SEED_ERROR = (
    "The results in Figure 4(c) are not identical to Figure 4(b) ... But the rank order of "
    "the five methods remains unchanged. (section 5.1, Fig. 4c)"
)


def method_torques(chain: Chain, q, qd, pdd, terms: HandTerms) -> dict[str, jax.Array]:
    """Every method's torque (n,) [N m] for one state and desired hand acceleration;
    the kinematic methods also literally (key suffix "/literal")."""
    taus = {
        "hierarchical": hierarchical_torque(chain, q, qd, pdd, terms),
        "operational_space": operational_space_torque(chain, q, qd, pdd, terms),
    }
    for method in KINEMATIC:
        for compensated, suffix in ((True, ""), (False, "/literal")):
            taus[method + suffix] = kinematic_torque(
                chain, q, qd, pdd, method, dt=LOOKAHEAD, compensated=compensated, terms=terms
            )
    return taus


def evaluate(chain: Chain, q, qd, pdd, eps) -> dict[str, jax.Array]:
    """For one state: each method's energy |tau|^2, noiseless residual |p'' - p''*|,
    noisy error with tau (1 + NOISE eps) (eps (n,) standard normal, the same draw for
    every method), the miss of the literal recipe less |Jdot qd| (largest over the
    kinematic methods), and the state's round-off allowances (`allowance`) for p''*
    and for the literal recipe's p''* + Jdot qd."""
    terms = hand_terms(chain, q, qd)
    taus = method_torques(chain, q, qd, pdd, terms)
    names = list(taus)
    stacked = jnp.stack([taus[name] for name in names])
    clean = hand_acceleration(terms, stacked)
    noisy = hand_acceleration(terms, stacked * (1 + NOISE * eps))
    out = {"allowance": allowance(terms, jnp.linalg.norm(pdd))}
    misses = jnp.linalg.norm(clean - pdd, axis=-1)
    for i, name in enumerate(names):
        out[f"{name}/energy"] = stacked[i] @ stacked[i]
        out[f"{name}/residual"] = misses[i]
        out[f"{name}/error"] = jnp.linalg.norm(noisy[i] - pdd)
        out[f"{name}/tau"] = stacked[i]
    literal = jnp.stack([misses[names.index(f"{m}/literal")] for m in KINEMATIC])
    jdot_qd = jnp.linalg.norm(terms.jdot_qd)
    out["literal_gap"] = jnp.max(jnp.abs(literal - jdot_qd))
    # The literal torques aim at p''* and the arm gets p''* + Jdot qd: the same solves,
    # at the scale of both.
    out["literal_allowance"] = allowance(terms, jnp.linalg.norm(pdd) + jdot_qd)
    return out


def allowance(terms: HandTerms, magnitude) -> jax.Array:
    """ROUND_OFF eps cond(J M^-1)^2 cond(M) a [m/s^2] for a hand acceleration of
    magnitude a [m/s^2] (|p''*|): cond(J M^-1)^2 is the
    condition of the 2 x 2 Gram (J M^-1)(J M^-1)^T (exact, closed form), cond(M) is
    bounded above by cond_inf(M) (`reachkit._linalg.condition_bound`, within a factor
    n), both without an eigenvalue decomposition, so the database vmaps without LAPACK."""
    jm = spd_solve(terms.M, terms.J.T).T
    cond = condition_bound(jm @ jm.T) * condition_bound(terms.M)
    return ROUND_OFF * jnp.finfo(jnp.float64).eps * cond * magnitude


#: States per vmapped call of `evaluate_database`: memory, not speed, sets it (the time
#: per state is flat from about 1,000 states on).
CHUNK = 8192

_evaluate_chunk = jax.jit(jax.vmap(evaluate, in_axes=(None, 0, 0, 0, 0)))


def evaluate_database(chain: Chain, q, qd, pdd, eps) -> dict[str, np.ndarray]:
    """`evaluate` over the database (arrays with one row per state), vmapped and jitted,
    up to CHUNK states per call; the last chunk is padded with copies of the first
    state so that one compilation serves every chunk. Every solve of the methods is
    pure JAX (`reachkit._linalg`): under vmap a LAPACK solve becomes one call per
    state, and jaxlib 0.10's batched CPU kernels can deadlock a 2-core machine's
    thread pool."""
    database = [np.asarray(a, float) for a in (q, qd, pdd, eps)]
    count = len(database[0])
    chunk = min(CHUNK, count)
    padding = -count % chunk
    database = [np.concatenate([a, np.repeat(a[:1], padding, axis=0)]) for a in database]
    parts = [
        _evaluate_chunk(chain, *(jnp.asarray(a[start : start + chunk]) for a in database))
        for start in range(0, count + padding, chunk)
    ]
    return {
        key: np.concatenate([np.asarray(part[key]) for part in parts])[:count] for key in parts[0]
    }


@dataclass(frozen=True)
class TLPFig4(Experiment):
    """Fig. 4 of section 5.1 on `planar_family(n)`, n in `dofs`.

    The seed's database: `states` entries per manipulator (50,000 in the seed and at
    the full size), q uniform in [-pi, pi], qd in [-1, 1], p''* in [-10, 10] (each
    component), one noise draw eps ~ N(0, I) per state. Kinematic methods: rest
    posture q0 = 0 (the straight arm of Fig. 4a, `planar_family`'s reference
    configuration) for the impedance weight; dt = 0.01 s. Reported per manipulator and
    method: mean and median energy and noisy error, and the share of states where the
    seed's order (hierarchical < operational space < every kinematic method) holds.
    """

    id: ClassVar[str] = "tlp-fig4"
    title: ClassVar[str] = (
        "Todorov-Li-Pan section 5.1, Fig. 4: hierarchical, operational space and kinematic "
        "control of planar manipulators"
    )
    seed: ClassVar[str] = "todorov-li-pan-2005-hierarchical-control, section 5.1, Fig. 4"
    description: ClassVar[str] = (
        "Section 5.1 (Fig. 4): on planar manipulators of 2 to 10 links, random states and "
        "desired hand accelerations are turned into torques by the hierarchical controller "
        "(eq. 53), the operational space formulation (eq. 45) and three kinematic "
        "redundancy resolutions (eq. 56). Control energy (Fig. 4b) and the hand "
        "acceleration error under 10% control-multiplicative noise (Fig. 4c)."
    )

    dofs: tuple[int, ...] = (2, 3, 4, 5, 6, 7, 8, 9, 10)
    quick_dofs: tuple[int, ...] = (2, 3, 5)

    def manipulators(self, size: str) -> tuple[int, ...]:
        """The links of the manipulators run at `size`: a few at quick (each compiles its
        own evaluation), all of `dofs` otherwise."""
        return by_size(size, quick=self.quick_dofs, default=self.dofs, full=self.dofs)

    def states(self, size: str) -> int:
        """Database entries per manipulator at `size`."""
        return by_size(size, quick=200, default=5_000, full=50_000)

    def work(self, size: str) -> float:
        """Method evaluations, weighted by links (a state's cost grows with them)."""
        links = sum(self.manipulators(size))
        return float(links * self.states(size) * (len(METHODS) + len(KINEMATIC)))

    def run(self, config: ExperimentConfig) -> Result:
        """The database and every method's indices, manipulator by manipulator."""
        count = self.states(config.size)
        dofs = self.manipulators(config.size)
        result: Result = {"dofs": np.asarray(dofs), "noise": np.asarray(NOISE)}
        for n in dofs:
            chain = plants.planar_family(n)
            rng = np.random.default_rng(n)
            q = rng.uniform(-np.pi, np.pi, (count, n))
            qd = rng.uniform(-1, 1, (count, n))
            pdd = rng.uniform(-10, 10, (count, 2))
            eps = rng.normal(size=(count, n))
            measured = evaluate_database(chain, q, qd, pdd, eps)
            for key, value in measured.items():
                if not key.endswith("/tau") or n == 2:
                    result[f"n{n}/{key}"] = np.asarray(value)
        return result

    def checks(self, result: Result) -> list[Check]:
        """Invariants (finite, the reaching methods reach p''* away from singular
        states, the literal recipe's miss is Jdot qd) and the seed's claims."""
        dofs = [int(n) for n in result["dofs"]]
        finite = all(
            np.all(np.isfinite(v)) for k, v in result.items() if k.startswith("n") and "/" in k
        )
        reaching = ("hierarchical", "operational_space", *KINEMATIC)
        worst, singular, states, above, everywhere = 0.0, 0, 0, 0, 0.0
        for n in dofs:
            regular = result[f"n{n}/allowance"] <= RESIDUAL
            singular += int(np.sum(~regular))
            states += regular.size
            residuals = np.max([result[f"n{n}/{name}/residual"] for name in reaching], axis=0)
            worst = max(worst, float(np.max(residuals[regular], initial=0)))
            above += int(np.sum(residuals > RESIDUAL))
            everywhere = max(everywhere, float(np.max(residuals)))
        literal, literal_gap = 0.0, 0.0
        for n in dofs:
            regular = result[f"n{n}/allowance"] <= RESIDUAL
            gaps = result[f"n{n}/literal_gap"][regular]
            ratios = gaps / result[f"n{n}/literal_allowance"][regular]
            literal = max(literal, float(np.max(ratios, initial=0)))
            literal_gap = max(literal_gap, float(np.max(gaps, initial=0)))
        checks = [
            invariant(
                "every index finite",
                "all torques, energies and errors finite (count of manipulators failing)",
                0 if finite else 1,
                "==",
                0,
                expected=0,
            ),
            invariant(
                "noiseless residual away from singular states [m/s^2]",
                f"largest |p'' - p''*| without noise over the five methods (kinematic ones "
                f"compensated) on the states whose round-off allowance is below "
                f"{RESIDUAL:g} m/s^2",
                worst,
                "<=",
                RESIDUAL,
                note=f"{singular} of {states} states left out as near singular (allowance "
                f"{ROUND_OFF:g} eps cond(J M^-1)^2 cond(M) |p''*| above the bound, a "
                f"worst-case bound); over all states, {above} have a residual above "
                f"{RESIDUAL:g} m/s^2 and the largest is {everywhere:.3g} m/s^2.",
            ),
            invariant(
                "the literal kinematic recipe misses by Jdot qd (in round-off allowances)",
                "largest ||p'' - p''*| - |Jdot qd|| of the literal recipe (p'*(dt) = J qd + "
                "dt p''*) over every kinematic method, relative to the state's round-off "
                "allowance at |p''*| + |Jdot qd|, on the states of the residual check",
                literal,
                "<=",
                1.0,
                note=f"the miss is exactly Jdot qd in exact arithmetic (J J_W^+ = I); the "
                f"largest difference is {literal_gap:.3g} m/s^2.",
            ),
        ]
        if 2 in dofs:
            checks.append(self._identical_check(result))
        redundant = [n for n in dofs if n >= 3]
        if redundant:
            for index, claim in (("energy", SEED_ENERGY), ("error", SEED_ERROR)):
                checks.extend(self._order_checks(result, redundant, index, claim))
            worst_reach = worst
            checks.append(
                seed(
                    "kinematic and dynamic methods reach p''* without noise [m/s^2]",
                    SEED_REACH,
                    worst_reach,
                    "<=",
                    RESIDUAL,
                    note="true of the compensated kinematic recipe; the literal one misses "
                    "by Jdot qd (invariant above).",
                )
            )
        return checks

    def _identical_check(self, result: Result) -> Check:
        taus = {m: result[f"n2/{m}/tau"] for m in METHODS}
        regular = result["n2/allowance"] <= RESIDUAL
        reference = taus["hierarchical"][regular]
        scale = np.maximum(np.abs(reference).max(axis=1), 1.0)
        gap = max(
            float(np.max(np.abs(t[regular] - reference).max(axis=1) / scale, initial=0))
            for t in taus.values()
        )
        literal = max(
            float(np.max(np.abs(result[f"n2/{m}/literal/tau"][regular] - reference).max(axis=1)))
            for m in KINEMATIC
        )
        return seed(
            "all methods identical at 2 DOF (relative torque difference)",
            SEED_IDENTICAL,
            gap,
            "<=",
            1e-8,
            note=f"with Jdot qd compensated; the literal kinematic recipe differs by up to "
            f"{literal:.3g} N m (it leaves Jdot qd uncorrected).",
        )

    def _order_checks(self, result: Result, dofs: list[int], index: str, claim: str) -> list[Check]:
        means = {m: np.array([result[f"n{n}/{m}/{index}"].mean() for n in dofs]) for m in METHODS}
        medians = {
            m: np.array([np.median(result[f"n{n}/{m}/{index}"]) for n in dofs]) for m in METHODS
        }
        kinematic_best = {
            stat: np.min([values[m] for m in KINEMATIC], axis=0)
            for stat, values in (("mean", means), ("median", medians))
        }
        orders = []
        for stat, values in (("mean", means), ("median", medians)):
            ok = (values["hierarchical"] < values["operational_space"]) & (
                values["operational_space"] < kinematic_best[stat]
            )
            orders.append(int(np.sum(ok)))
        share = np.mean(np.concatenate([_in_order(result, n, index) for n in dofs]))
        what = {"energy": "control energy |tau|^2", "error": "noisy hand acceleration error"}[index]
        return [
            seed(
                f"{index}: hierarchical < operational space < kinematic (means)",
                claim,
                orders[0],
                "==",
                0,
                expected=len(dofs),
                note=f"manipulators with 3..10 links whose mean {what} follows the order, "
                f"of {len(dofs)}; medians: {orders[1]} of {len(dofs)}; the order holds state "
                f"by state in {100 * share:.1f}% of the states.",
            ),
        ]

    def plot(self, result: Result, folder: Path) -> list[Path]:
        """Fig. 4b and 4c: mean energy and noisy error against the number of links."""
        dofs = [int(n) for n in result["dofs"]]
        figure = Figure(figsize=(11, 4.5), layout="constrained")
        axes = figure.subplots(1, 2)
        for ax, (index, label) in zip(
            axes,
            (
                ("energy", "control energy |tau|^2 [N^2 m^2]"),
                ("error", "acceleration error [m/s^2]"),
            ),
            strict=True,
        ):
            for i, method in enumerate(METHODS):
                values = [result[f"n{n}/{method}/{index}"].mean() for n in dofs]
                ax.plot(dofs, values, "o-", color=f"C{i}", label=LABELS[method])
            ax.set(xlabel="degrees of freedom", ylabel=label, yscale="log")
        axes[0].set_title("Fig. 4b: control energy (mean)")
        axes[1].set_title(f"Fig. 4c: error under {NOISE:.0%} multiplicative noise (mean)")
        axes[0].legend(fontsize="small")
        figure.suptitle(self.title)
        path = Path(folder) / "fig4.png"
        figure.savefig(path, dpi=90)
        return [path]

    def tables(self, result: Result) -> dict[str, Table]:
        """Mean and median of both indices per manipulator and method."""
        dofs = [int(n) for n in result["dofs"]]
        tables = {}
        for index in ("energy", "error"):
            rows: Table = {"DOF": np.asarray(dofs)}
            for method in METHODS:
                rows[f"{LABELS[method]} mean"] = np.array(
                    [result[f"n{n}/{method}/{index}"].mean() for n in dofs]
                )
                rows[f"{LABELS[method]} median"] = np.array(
                    [np.median(result[f"n{n}/{method}/{index}"]) for n in dofs]
                )
            tables[f"{index} per manipulator"] = rows
        return tables


def _in_order(result: Result, n: int, index: str) -> np.ndarray:
    """Per state of the n-link arm: hierarchical < operational space < every kinematic
    method in `index` ("energy" or "error")."""
    values = {m: result[f"n{n}/{m}/{index}"] for m in METHODS}
    kinematic = np.min([values[m] for m in KINEMATIC], axis=0)
    return (values["hierarchical"] < values["operational_space"]) & (
        values["operational_space"] < kinematic
    )


register(TLPFig4())
