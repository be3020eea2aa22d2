"""The `reachkit` command: models, one-off rollouts, experiments and benchmarks.

Generated results go below ``results/`` in the current directory unless
``--out`` says otherwise, never into the source tree.
"""

from __future__ import annotations

from contextlib import contextmanager
from enum import StrEnum
from pathlib import Path
from typing import Annotated, NoReturn

import jax.numpy as jnp
import numpy as np
import typer
from matplotlib.figure import Figure
from rich.console import Console
from rich.markup import escape
from rich.progress import BarColumn, MofNCompleteColumn, Progress, SpinnerColumn, TimeElapsedColumn
from rich.table import Table

from . import analysis, experiments, plants
from .control import ComputedTorque, JointPD
from .plants import Chain
from .report import ExperimentOutcome, run_experiment, summary_table
from .sim import Task, Trajectory, simulate

app = typer.Typer(
    help="Bio-inspired control of redundant limbs: models, rollouts and seed experiments.",
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_show_locals=False,
)

DEFAULT_OUT = Path("results")
#: The arrays of trajectory.npz.
TRAJECTORY_FIELDS = ("times", "states", "controls", "outputs", "targets", "finite")
#: Default initial joint position of the `simulate` command [rad or m].
DEFAULT_JOINT = 0.4


class ControllerName(StrEnum):
    computed_torque = "computed-torque"
    pd = "pd"


class SpaceName(StrEnum):
    output = "output"
    joint = "joint"


def _fail(message: str) -> NoReturn:
    """Print an error (no traceback) and exit with status 1."""
    Console(stderr=True).print(f"[bold red]error:[/] {escape(message)}")
    raise typer.Exit(1)


@contextmanager
def _spinner(console: Console, description: str):
    """A spinner with the elapsed time while a step runs (compiling takes seconds)."""
    columns = (SpinnerColumn(), "{task.description}", TimeElapsedColumn())
    with Progress(
        *columns, console=console, transient=True, disable=not console.is_terminal
    ) as progress:
        progress.add_task(escape(description), total=None)
        yield


def _numbers(text: str, option: str) -> np.ndarray:
    """Comma-separated numbers, e.g. "0.1,0.45"."""
    try:
        return np.array([float(v) for v in text.split(",")])
    except ValueError:
        _fail(f"{option} needs comma-separated numbers, got {text!r}")


def _value(text: str) -> int | float | str:
    """A parameter value: an int, else a float, else the text itself."""
    for kind in (int, float):
        try:
            return kind(text)
        except ValueError:
            pass
    return text


def _parameters(pairs: list[str]) -> dict:
    """Model parameters from NAME=VALUE pairs."""
    params = {}
    for pair in pairs:
        name, sep, value = pair.partition("=")
        if not sep or not name:
            _fail(f"--param needs NAME=VALUE, got {pair!r}")
        params[name] = _value(value)
    return params


def _joint_unit(chain: Chain) -> str:
    """The unit of the chain's joint positions."""
    return "rad" if set(chain.joint_types) == {"revolute"} else "rad or m"


def default_q0(chain: Chain) -> np.ndarray:
    """0.4 rad (or m) on every joint, clipped 10% inside finite joint limits.

    A bent posture away from the straight-arm singularity of the planar arms.
    """
    lower, upper = np.asarray(chain.lower), np.asarray(chain.upper)
    span = np.where(np.isfinite(upper - lower), upper - lower, 0.0)
    low = np.where(np.isfinite(lower), lower + 0.1 * span, -np.inf)
    high = np.where(np.isfinite(upper), upper - 0.1 * span, np.inf)
    return np.clip(np.full(chain.nq, DEFAULT_JOINT), low, high)


@app.command()
def models() -> None:
    """List the models with their kind, dimensions and a one-line summary."""
    table = Table(title="Models (reachkit.plants.get)", title_justify="left")
    for column in ("name", "kind", "nx", "nu", "ny", "defaults", "summary"):
        table.add_column(column, overflow="fold")
    for name in plants.names():
        info = plants.describe(name)
        defaults = ", ".join(f"{k}={v}" for k, v in plants.DEFAULT_PARAMETERS.get(name, {}).items())
        row = (name, info["kind"], info["nx"], info["nu"], info["ny"], defaults, info["summary"])
        table.add_row(*(escape(str(v)) for v in row))
    Console().print(table)


def _build(
    model: str, params: dict, controller: ControllerName, space: SpaceName | None
) -> tuple[Chain, ComputedTorque | JointPD, str]:
    """The plant, its controller (with the plant as exact model) and the task space."""
    try:
        plant = plants.get(model, **params)
    except (ValueError, TypeError) as error:
        _fail(str(error))
    if not isinstance(plant, Chain):
        _fail(
            f"simulate drives serial chains; {model} is a {type(plant).__name__} "
            "(the computed-torque and PD controllers need a chain model)"
        )
    if controller is ControllerName.pd:
        if space is SpaceName.output:
            _fail("the pd controller tracks joint-space targets: use --space joint")
        return plant, JointPD(plant), "joint"
    return plant, ComputedTorque(plant), (space or SpaceName.output).value


def _plot_rollout(trajectory: Trajectory, chain: Chain, space: str, path: Path) -> Path:
    """Output path (x-y, or y against time for one output) and joint positions over time."""
    figure = Figure(figsize=(10, 4.5), layout="constrained")
    outputs_axes, joints_axes = figure.subplots(1, 2)
    y = np.asarray(trajectory.outputs)
    times = np.asarray(trajectory.times)
    if y.shape[1] >= 2:
        outputs_axes.plot(y[:, 0], y[:, 1])
        outputs_axes.plot(*y[0, :2], "k+", markersize=10, label="start")
        if space == "output":
            outputs_axes.plot(*np.asarray(trajectory.targets)[-1, :2], "ro", label="target")
        outputs_axes.set(xlabel="y1 [m]", ylabel="y2 [m]", aspect="equal", title="output path")
        outputs_axes.legend()
    else:
        outputs_axes.plot(times, y[:, 0])
        outputs_axes.set(xlabel="time [s]", ylabel="y [m]", title="output")
    q = np.asarray(trajectory.states)[:, : chain.nq]
    for i in range(chain.nq):
        joints_axes.plot(times, q[:, i], label=f"q{i + 1}")
    ylabel = f"joint position [{_joint_unit(chain)}]"
    joints_axes.set(xlabel="time [s]", ylabel=ylabel, title="joints")
    joints_axes.legend()
    figure.suptitle(chain.name)
    figure.savefig(path, dpi=120)
    return path


@app.command("simulate")
def simulate_command(
    model: Annotated[str, typer.Argument(help="A model name (see `reachkit models`).")],
    target: Annotated[
        str, typer.Option(help="Target: X,Y[,Z] in output space [m], or joint positions.")
    ],
    controller: Annotated[ControllerName, typer.Option()] = ControllerName.computed_torque,
    space: Annotated[
        SpaceName | None,
        typer.Option(help="Task space (default: output for computed-torque, joint for pd)."),
    ] = None,
    duration: Annotated[float, typer.Option(help="Movement time T [s].")] = 0.5,
    dt: Annotated[float, typer.Option(help="Step length [s].")] = 0.001,
    steps: Annotated[int | None, typer.Option(help="Number of steps (default: T / dt).")] = None,
    q0: Annotated[
        str | None,
        typer.Option(help="Initial joint positions, comma-separated (default: 0.4 each)."),
    ] = None,
    param: Annotated[
        list[str] | None, typer.Option(help="Model parameter NAME=VALUE (repeatable).")
    ] = None,
    out: Annotated[Path, typer.Option(help="Output folder.")] = DEFAULT_OUT / "simulate",
) -> None:
    """Simulate one rollout from rest (RK4); write trajectory.npz and trajectory.png."""
    chain, control, task_space = _build(model, _parameters(param or []), controller, space)
    q_start = default_q0(chain) if q0 is None else _numbers(q0, "--q0")
    if q_start.shape != (chain.nq,):
        _fail(f"--q0 needs {chain.nq} joint positions for {model}, got {q_start.size}")
    goal = _numbers(target, "--target")
    if not dt > 0:
        _fail(f"--dt must be a positive number of seconds, got {dt}")
    x0 = jnp.concatenate([jnp.asarray(q_start), jnp.zeros(chain.nq)])
    n_steps = round(duration / dt) if steps is None else steps
    console = Console()
    try:
        task = Task.reach(goal, duration, space=task_space)
        with _spinner(console, f"simulating {model} ({n_steps} steps)"):
            trajectory = simulate(chain, control, x0, task, dt, n_steps, integrator="rk4")
            trajectory.states.block_until_ready()
    except ValueError as error:
        _fail(str(error))
    out.mkdir(parents=True, exist_ok=True)
    arrays = {f: np.asarray(getattr(trajectory, f)) for f in TRAJECTORY_FIELDS}
    np.savez(out / "trajectory.npz", **arrays)
    _plot_rollout(trajectory, chain, task_space, out / "trajectory.png")
    reached = arrays["outputs"] if task_space == "output" else arrays["states"][:, : chain.nq]
    error = float(analysis.endpoint_error(reached, goal)) if arrays["finite"].all() else np.nan
    unit = "m" if task_space == "output" else _joint_unit(chain)
    console.print(f"start output y0 = {np.round(arrays['outputs'][0], 4).tolist()}")
    console.print(f"endpoint error at t = {arrays['times'][-1]:.3f} s: {error:.3e} {unit}")
    console.print(f"wrote {escape(str(out / 'trajectory.npz'))} and trajectory.png")
    if not arrays["finite"].all():
        _fail("the rollout diverged (non-finite states)")


@app.command("list")
def list_experiments() -> None:
    """List the registered experiments."""
    table = Table(title="Experiments (reachkit run ID)", title_justify="left")
    for column in ("id", "title", "seed"):
        table.add_column(column, overflow="fold")
    for experiment_id in experiments.ids():
        experiment = experiments.get(experiment_id)
        table.add_row(*(escape(v) for v in (experiment.id, experiment.title, experiment.seed)))
    Console().print(table)


def _run_one(experiment_id: str, out: Path, quick: bool, console: Console) -> ExperimentOutcome:
    """Run one experiment under a spinner; unknown ids exit cleanly."""
    try:
        experiments.get(experiment_id)
    except ValueError as error:
        _fail(str(error))
    with _spinner(console, f"running {experiment_id}"):
        return run_experiment(experiment_id, out, quick=quick, console=console)


@app.command()
def run(
    experiment_id: Annotated[str, typer.Argument(metavar="ID", help="See `reachkit list`.")],
    quick: Annotated[bool, typer.Option(help="A CI-sized run.")] = False,
    out: Annotated[Path, typer.Option(help="Output folder (writes OUT/ID/).")] = DEFAULT_OUT,
) -> None:
    """Run one experiment; the exit status is 1 when an invariant fails or a figure
    cannot be written."""
    console = Console()
    outcome = _run_one(experiment_id, out, quick, console)
    if outcome.failed_invariants:
        console.print(f"[bold red]{len(outcome.failed_invariants)} invariant(s) FAILED[/]")
    if outcome.plot_error:
        console.print("[bold red]figures FAILED[/] (checks.json and arrays.npz are written)")
    if not outcome.passed:
        raise typer.Exit(1)
    console.print("[green]all invariants passed[/]")


@app.command()
def reproduce(
    quick: Annotated[bool, typer.Option(help="CI-sized runs.")] = False,
    out: Annotated[Path, typer.Option(help="Output folder (writes OUT/ID/).")] = DEFAULT_OUT,
) -> None:
    """Run every registered experiment; the exit status is 1 when any invariant fails or
    any figure cannot be written."""
    console = Console()
    ids = experiments.ids()
    columns = (SpinnerColumn(), "{task.description}", BarColumn(), MofNCompleteColumn())
    outcomes = []
    with Progress(
        *columns, TimeElapsedColumn(), console=console, disable=not console.is_terminal
    ) as progress:
        task = progress.add_task("experiments", total=len(ids))
        for experiment_id in ids:
            progress.update(task, description=escape(experiment_id))
            outcomes.append(run_experiment(experiment_id, out, quick=quick, console=console))
            progress.advance(task)
    console.print(summary_table(outcomes))
    failed = {
        "invariants": [o.id for o in outcomes if o.failed_invariants],
        "figures": [o.id for o in outcomes if o.plot_error],
    }
    for what, ids_failed in failed.items():
        if ids_failed:
            console.print(f"[bold red]{what} FAILED in: {escape(', '.join(ids_failed))}[/]")
    if not all(o.passed for o in outcomes):
        raise typer.Exit(1)
    console.print("[green]all invariants passed[/]")


@app.command()
def bench(quick: Annotated[bool, typer.Option(help="Short benchmarks.")] = False) -> None:
    """Run the benchmarks (reachkit.benchmarks) and print their ratios."""
    from .benchmarks.runner import main

    raise typer.Exit(main(["--quick"] if quick else []) or 0)
