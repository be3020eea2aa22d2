"""`python -m benchmarks [--quick]`: run the benchmarks and print their ratios."""

from __future__ import annotations

import argparse

from rich.console import Console
from rich.table import Table

import reachkit  # noqa: F401  (float64)

from . import dynamics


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


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m benchmarks", description=__doc__)
    parser.add_argument("--quick", action="store_true", help="fewer chain sizes")
    args = parser.parse_args(argv)
    console = Console()
    report_dynamics(dynamics.measure(quick=args.quick), console)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
