"""Finite-horizon LQR: reachkit's jitted Riccati recursion against the same recursion
as a plain NumPy/SciPy loop, and python-control's `dlqr` as the infinite-horizon
reference.

The plant: a random 10-state, 3-control (A, B) from a fixed seed (A with entries
N(0, 1/nx), so some modes are unstable; B generic, hence controllable), Q = I,
R = I, Q_f = I, over a 1,000-step horizon (quick: 200). Timed, alternately in the
same process after compilation and best of `rounds`: `discrete_lqr`'s recursion (one
jitted `lax.scan` on a problem built and validated once) and `numpy_riccati`
(a Python loop with `scipy.linalg.cho_factor`/`cho_solve`, the same operations). The
rows give the largest difference of their gains (the same recursion, to round-off)
and of the first gain from `control.dlqr`'s K (the horizon is long enough for
L_0 to have converged: the Riccati map contracts geometrically).
"""

from __future__ import annotations

import functools
from dataclasses import dataclass

import numpy as np
import scipy.linalg
from rich.console import Console
from rich.table import Table

import control

from ..control.optimal import DiscreteLQ
from .composition import alternating_best_times

NX, NU = 10, 3


@dataclass(frozen=True)
class Row:
    horizon: int
    nx: int
    nu: int
    reachkit: float  # s per solve
    numpy: float  # s per solve, the NumPy/SciPy loop
    dlqr: float  # s per call of control.dlqr (infinite horizon)
    gap: float  # largest |L_k(reachkit) - L_k(NumPy)|
    gap_dlqr: float  # |L_0 - K_dlqr|


def random_plant(seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """(A, B) (NX, NX), (NX, NU) from a fixed seed (module docstring)."""
    rng = np.random.default_rng(seed)
    return rng.normal(size=(NX, NX)) / np.sqrt(NX), rng.normal(size=(NX, NU))


def numpy_riccati(A, B, Q, R, Qf, horizon: int) -> np.ndarray:
    """The gains L_k (horizon, nu, nx) of the noise-free recursion of
    `reachkit.control.optimal.lqr`, as a NumPy/SciPy loop."""
    S = Qf
    gains = np.empty((horizon, B.shape[1], A.shape[0]))
    for k in range(horizon - 1, -1, -1):
        factor = scipy.linalg.cho_factor(R + B.T @ S @ B)
        gains[k] = scipy.linalg.cho_solve(factor, B.T @ S @ A)
        S = Q + A.T @ S @ (A - B @ gains[k])
        S = 0.5 * (S + S.T)
    return gains


def row(horizon: int, rounds: int = 5) -> Row:
    """Time the three on one problem of `horizon` steps (module docstring)."""
    if not (isinstance(horizon, int) and horizon >= 1):
        raise ValueError(f"horizon must be a positive integer, got {horizon!r}")
    A, B = random_plant()
    Q, R, Qf = np.eye(NX), np.eye(NU), np.eye(NX)
    problem = DiscreteLQ(A, B, Q, R, Qf, horizon=horizon)
    calls = {
        "reachkit": lambda: problem.solve().gains,  # the jitted recursion, built problem
        "numpy": functools.partial(numpy_riccati, A, B, Q, R, Qf, horizon),
        "dlqr": functools.partial(control.dlqr, A, B, Q, R),
    }
    best = alternating_best_times(calls, rounds)
    ours, reference = np.asarray(calls["reachkit"]()), calls["numpy"]()
    K = calls["dlqr"]()[0]
    return Row(
        horizon,
        NX,
        NU,
        best["reachkit"],
        best["numpy"],
        best["dlqr"],
        float(np.abs(ours - reference).max()),
        float(np.abs(ours[0] - K).max()),
    )


def measure(quick: bool = False, *, rounds: int = 5) -> list[Row]:
    """One row: the 1,000-step horizon (quick: 200 steps, 2 rounds)."""
    return [row(200, 2) if quick else row(1000, rounds)]


def report(rows: list[Row], console: Console) -> None:
    """Print the rows as a table with the ratios reachkit / NumPy loop."""
    table = Table(
        title=f"Finite-horizon LQR, {NX} states, {NU} controls: Riccati recursion per solve "
        "(milliseconds)"
    )
    for column in ("N", "reachkit", "NumPy loop", "ratio", "dlqr", "max |dL|", "|L_0 - K_dlqr|"):
        table.add_column(column, justify="right")
    for r in rows:
        table.add_row(
            str(r.horizon),
            f"{r.reachkit * 1e3:.3g}",
            f"{r.numpy * 1e3:.3g}",
            f"{r.reachkit / r.numpy:.2f}",
            f"{r.dlqr * 1e3:.3g}",
            f"{r.gap:.2g}",
            f"{r.gap_dlqr:.2g}",
        )
    console.print(table)
    console.print(
        "ratio < 1: the jitted recursion is faster than the NumPy loop; max |dL|: the "
        "largest gain difference (the same recursion, to round-off); dlqr: python-control's "
        "infinite-horizon solve, the limit of L_0"
    )
