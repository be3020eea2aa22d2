"""The benchmark runner (`reachkit bench [--quick]`, or `python -m reachkit.benchmarks`):
run the benchmarks and print their ratios."""

from __future__ import annotations

import argparse

from rich.console import Console
from rich.table import Table

import reachkit  # noqa: F401  (float64)

from . import composition, dynamics, hierarchical, ilqg, lqr, multiref, muscle, primitives, trig


def _us(seconds: float) -> str:
    return f"{seconds * 1e6:.3g}"


def report_dynamics(rows: list[dynamics.Row], console: Console) -> None:
    table = Table(title="Chain dynamics and simulation step, per state (microseconds)")
    for column in (
        "model",
        "n",
        "batch",
        "M+bias",
        "pin crba+nle",
        "ratio",
        "step",
        "pin aba",
        "ratio",
    ):
        table.add_column(column, justify="right")
    for r in rows:
        table.add_row(
            r.model,
            str(r.n),
            str(r.batch),
            _us(r.ours_dynamics),
            _us(r.pin_dynamics),
            f"{r.ours_dynamics / r.pin_dynamics:.2f}",
            _us(r.ours_step),
            _us(r.pin_step),
            f"{r.ours_step / r.pin_step:.2f}",
        )
    console.print(table)
    for batch in sorted({r.batch for r in rows}):
        ours = dynamics.growth_exponent(rows, batch, "ours_dynamics")
        pin = dynamics.growth_exponent(rows, batch, "pin_dynamics")
        step = dynamics.growth_exponent(rows, batch, "ours_step")
        console.print(
            f"growth exponent of cost vs n (planar chains, batch {batch}): "
            f"M+bias {ours:.2f} (Pinocchio {pin:.2f}), step {step:.2f}"
        )
    target = [r for r in rows if r.model.startswith("panda") and r.batch == 4096]
    for r in target:
        ratio = r.ours_step / r.pin_step
        verdict = "met" if ratio <= 1 else "NOT met"
        console.print(
            f"target (7-DOF robot, batch 4096: one step per state <= one Pinocchio call): "
            f"ratio {ratio:.2f}, {verdict}"
        )


def _ms(seconds: float) -> str:
    return f"{seconds * 1e3:.3g}"


def report_primitives(rows: primitives.Rows, console: Console) -> None:
    synthesis = Table(
        title="Motion primitives: synthesis and evaluation at one time (Table 1 arm, T = 0.5 s)"
    )
    for column in (
        "problem",
        "K",
        "n",
        "construct (ms)",
        "first eval (ms)",
        "eval (us)",
        "scipy expm (us)",
        "eval / expm",
        "synthesis / expm",
    ):
        synthesis.add_column(column, justify="right")
    for r in rows.synthesis:
        synthesis.add_row(
            r.problem,
            str(r.K),
            str(r.n),
            _ms(r.construct),
            _ms(r.first_eval),
            _us(r.evaluate),
            _us(r.expm),
            f"{r.evaluate / r.expm:.2f}",
            f"{(r.construct + r.first_eval) / r.expm:.3g}",
        )
    console.print(synthesis)
    console.print(
        "synthesis = construct (steady) + first eval (trace + compile); eval: all K "
        "primitives at one time, steady state; expm: SciPy expm of the Hamiltonian"
    )
    steps = Table(
        title="Primitive control step in simulate_batch, per state (microseconds, dt = 1 ms)"
    )
    for column in (
        "controller",
        "integrator",
        "batch",
        "step",
        "JointPD step",
        "ratio",
        "pin aba",
        "ratio",
    ):
        steps.add_column(column, justify="right")
    for r in rows.steps:
        steps.add_row(
            r.controller,
            r.integrator,
            str(r.batch),
            _us(r.ours),
            _us(r.joint_pd),
            f"{r.ours / r.joint_pd:.2f}",
            _us(r.pin_aba),
            f"{r.ours / r.pin_aba:.2f}",
        )
    console.print(steps)
    r = rows.reaches
    reaches = Table(title=f"{r.reaches:,} reaches of the Table 1 arm (Table 4 primitives, RK4)")
    for column in ("quantity", "value"):
        reaches.add_column(column, justify="right")
    per_reach = 1.0 / r.steady_rate
    for name, value in (
        ("chunks x reaches", f"{r.chunks} x {r.reaches // r.chunks:,}"),
        ("wall time, compilation included (s)", f"{r.wall:.3g}"),
        ("reaches per second (after the first chunk)", f"{r.steady_rate:,.0f}"),
        ("per reach (ms)", _ms(per_reach)),
        (
            f"NumPy + Pinocchio loop, per reach (ms) ({r.reference_reaches} reaches)",
            _ms(r.reference_per_reach),
        ),
        ("ratio (per reach)", f"{per_reach / r.reference_per_reach:.3g}"),
        ("loop, extrapolated to the batch (s)", f"{r.reference_per_reach * r.reaches:.3g}"),
        ("endpoint error, max (mm)", f"{1e3 * r.max_error:.3g}"),
        ("endpoint error, median (mm)", f"{1e3 * r.median_error:.3g}"),
        ("finite endpoints", f"{r.finite:,} / {r.reaches:,}"),
        ("|y(T) loop - y(T) batch|, max (m)", f"{r.reference_gap:.2g}"),
    ):
        reaches.add_row(name, value)
    console.print(reaches)


def report_composition(rows: list[composition.Row], console: Console) -> None:
    table = Table(
        title="Composition: Cascade(MinimumJerkReference, ComputedTorqueTracker) against "
        "ComputedTorque, per state and step (microseconds, Table 1 arm, dt = 1 ms, RK4)"
    )
    for column in ("space", "batch", "steps", "cascade", "ComputedTorque", "ratio", "max |dx_T|"):
        table.add_column(column, justify="right")
    for r in rows:
        table.add_row(
            r.space,
            str(r.batch),
            str(r.steps),
            _us(r.cascade),
            _us(r.direct),
            f"{r.cascade / r.direct:.2f}",
            f"{r.gap:.2g}",
        )
    console.print(table)
    console.print(
        "ratio 1: the composition costs nothing; max |dx_T|: the largest difference of "
        "the two controllers' final states (the same trajectories to round-off)"
    )


def report_multiref(rows: multiref.Rows, console: Console) -> None:
    steps = Table(
        title=f"Multi-referential step (eqs. 19-27, hoap2_arm, hb-fig7's gamma = "
        f"{multiref.GAMMA:g} in length unit {multiref.LENGTH_UNIT:g} m), "
        "per trajectory-step (microseconds, float64)"
    )
    columns = (
        "batch",
        "steps",
        "reachkit",
        "threads",
        "reachkit on threads",
        "NumPy",
        "vmapped",
        "ratio",
        "ratio on threads",
        "goal",
        "max |dtheta|",
        "agree",
    )
    for column in columns:
        steps.add_column(column, justify="right")
    for r in rows.steps:
        ratio = r.jax_threads / r.numpy
        verdict = "met" if ratio <= multiref.GOAL_RATIO else "NOT met"
        steps.add_row(
            str(r.batch),
            str(r.steps),
            _us(r.jax),
            str(r.threads),
            _us(r.jax_threads),
            _us(r.numpy),
            _us(r.vmapped),
            f"{r.jax / r.numpy:.3g}",
            f"{ratio:.3g}",
            f"<= {multiref.GOAL_RATIO:g}: {verdict}",
            f"{r.gap:.2g}",
            f"{100 * r.within:.1f} %",
        )
    console.print(steps)
    console.print(
        "reachkit: the sweep's step (MultiReferential.advance in entry form, batch_last) "
        "in a jitted lax.scan block (on threads: the batch split over the threads, as a "
        "sweep's streams); NumPy: the same step vectorized (NumpyMultiref, one thread); "
        "vmapped: MultiReferential.advance vmapped (batch-first); max |dtheta|: the largest "
        "difference of theta, theta_T after the block; agree: trajectories within their "
        "round-off bound (the others: e.g. eq. 27's active set fixed two joints, a "
        "rank-deficient solve set by round-off); float64 (Vite casts to float64)"
    )
    s = rows.sweep
    sweep = Table(
        title=f"hb-fig7 sweep: {s.trajectories:,} trajectories, reached when "
        f"|K(theta) - x_T| < {1e3 * s.tol:g} mm within {s.max_steps:,} steps"
    )
    for column in ("quantity", "value"):
        sweep.add_column(column, justify="right")
    goal = multiref.GOAL_SECONDS
    verdict = "met" if s.projected <= goal else "NOT met"
    for name, value in (
        ("initial states (theta_T sampled), s", f"{s.initial:.3g}"),
        ("converge (blocks, compaction, re-sampling), s", f"{s.converge:.3g}"),
        ("reached", f"{100 * s.reached:.2f} %"),
        ("trajectory-steps taken (sum of steps to reach)", f"{s.trajectory_steps:,}"),
        ("converge per trajectory-step taken (us)", _us(s.per_trajectory_step)),
        ("per 1,000,000 trajectories (s, extrapolated)", f"{s.per_million:.4g}"),
        (
            f"{multiref.GOAL_TRAJECTORIES:,} x {s.max_steps:,} steps, one gamma (s)",
            f"{s.projected:.4g} (goal {goal:g}: {verdict})",
        ),
    ):
        sweep.add_row(name, value)
    console.print(sweep)
    profile = Table(
        title=f"Parts of a step, each vmapped and jitted alone, batch {rows.profile_batch} "
        "(microseconds per trajectory)"
    )
    for column in ("part", "time"):
        profile.add_column(column, justify="right")
    for name, seconds in rows.profile.items():
        profile.add_row(name, _us(seconds))
    console.print(profile)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="reachkit bench", description=__doc__)
    parser.add_argument("--quick", action="store_true", help="fewer chain sizes, smaller batches")
    args = parser.parse_args(argv)
    console = Console()
    report_dynamics(dynamics.measure(quick=args.quick), console)
    report_primitives(primitives.measure(quick=args.quick), console)
    report_composition(composition.measure(quick=args.quick), console)
    trig.report(trig.measure(quick=args.quick), console)
    report_multiref(multiref.measure(quick=args.quick), console)
    lqr.report(lqr.measure(quick=args.quick), console)
    ilqg.report(ilqg.measure(quick=args.quick), console)
    hierarchical.report(hierarchical.measure(quick=args.quick), console)
    muscle.report(muscle.measure(quick=args.quick), console)
    return 0
