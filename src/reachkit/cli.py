"""The `reachkit` command: models, one-off rollouts, experiments and benchmarks.

Generated results go below ``results/`` in the current directory unless
``--out`` says otherwise, never into the source tree.
"""

from __future__ import annotations

import shlex
import time
from contextlib import contextmanager
from datetime import UTC, datetime
from enum import StrEnum
from pathlib import Path
from typing import Annotated, NoReturn

import jax
import jax.numpy as jnp
import numpy as np
import typer
from matplotlib.figure import Figure
from rich.console import Console
from rich.markup import escape
from rich.progress import BarColumn, Progress, SpinnerColumn, TimeElapsedColumn
from rich.table import Table

from . import analysis, experiments, plants
from .control import ComputedTorque, JointPD
from .plants import Chain
from .report import (
    ExperimentOutcome,
    compact_line,
    environment,
    load_outcome,
    read_arrays,
    read_outcome,
    run_experiment,
    select_ids,
    summary_table,
)
from .report.document import write_report
from .report.runner import ERROR_FILE, format_seconds, print_outcome
from .report.timings import expected_run_seconds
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


#: The size options of `run` and `reproduce`.
QUICK_HELP = "A CI-sized smoke run."
FULL_HELP = "The seeds' sizes where they state one, larger samples otherwise (long)."


def _size(quick: bool, full: bool) -> str:
    """The run size that the --quick and --full flags select."""
    if quick and full:
        _fail("--quick and --full are exclusive: give one of them, or neither for the default size")
    return "quick" if quick else "full" if full else "default"


def _known(experiment_id: str) -> None:
    """Exit cleanly, listing the known ids, when `experiment_id` is not registered."""
    try:
        experiments.get(experiment_id)
    except ValueError as error:
        _fail(str(error))


@app.command()
def run(
    experiment_id: Annotated[str, typer.Argument(metavar="ID", help="See `reachkit list`.")],
    quick: Annotated[bool, typer.Option("--quick", help=QUICK_HELP)] = False,
    full: Annotated[bool, typer.Option("--full", help=FULL_HELP)] = False,
    out: Annotated[Path, typer.Option(help="Output folder (writes OUT/ID/).")] = DEFAULT_OUT,
) -> None:
    """Run one experiment and print its tables and checks; the exit status is 1 when an
    invariant fails, a figure cannot be written or the experiment raises."""
    size = _size(quick, full)
    _known(experiment_id)
    console = Console()
    with _spinner(console, f"running {experiment_id} ({size})"):
        outcome = run_experiment(experiment_id, out, size, console=console)
    if outcome.error:
        console.print(
            f"[bold red]raised[/] (traceback in {escape(str(outcome.folder / ERROR_FILE))})"
        )
    if outcome.failed_invariants:
        console.print(f"[bold red]{len(outcome.failed_invariants)} invariant(s) FAILED[/]")
    if outcome.plot_error:
        console.print("[bold red]figures FAILED[/] (checks.json and arrays.npz are written)")
    if not outcome.passed:
        raise typer.Exit(1)
    console.print("[green]all invariants passed[/]")


def _duration(seconds: float) -> str:
    """An expected duration: "40 s" below 90 s, else whole minutes."""
    return f"{seconds:.0f} s" if seconds < 90 else f"{seconds / 60:.0f} min"


def _announce(console: Console, ids: list[str], finished: dict, size: str, out: Path) -> None:
    """Say what will run, at which size, what is reused and how long it should take."""
    to_run = [i for i in ids if i not in finished]
    reused = f"; {len(finished)} finished run(s) to reuse" if finished else ""
    console.print(
        f"reproducing {len(ids)} experiment(s) at size {size} into {escape(str(out))}{reused}"
    )
    if size == "full":
        chosen = {i: experiments.get(i) for i in to_run}
        larger = [i for i, e in chosen.items() if e.work("full") > e.work("default")]
        console.print(f"at a larger size than the default: {escape(', '.join(larger) or 'none')}")
    if not to_run:
        console.print("nothing to run: every experiment is reused (--rerun runs them again)")
        return
    console.print(escape(_expectation(to_run, size)))


def _expectation(ids: list[str], size: str) -> str:
    """How long running `ids` at `size` should take (`expected_run_seconds`), or why
    that is unknown."""
    try:
        seconds, missing = expected_run_seconds(ids, size)
    except (OSError, ValueError) as error:  # an estimate is advice: never stop the run for it
        return f"expected time unknown ({error})"
    unknown = f"no reference time for {', '.join(missing)}"
    if len(missing) == len(ids):
        return f"expected time unknown ({unknown})"
    return f"expected about {_duration(seconds)}" + (f" ({unknown})" if missing else "")


def _command(size: str, only: list[str] | None, out: Path, rerun: bool) -> str:
    """The command line of a reproduce run (for the report)."""
    words = ["reachkit", "reproduce", *([f"--{size}"] if size != "default" else [])]
    words += [w for pattern in only or () for w in ("--only", pattern)]
    return shlex.join([*words, "--out", str(out), *(["--rerun"] if rerun else [])])


def _run_all(
    ids: list[str],
    finished: dict[str, ExperimentOutcome],
    out: Path,
    size: str,
    console: Console,
    on_outcome,
) -> list[ExperimentOutcome]:
    """Run (or reuse from `finished`) each experiment in order under a progress display:
    a line per running experiment (spinner, id, elapsed) and an overall bar, transient;
    after each, one compact line that stays, and ``on_outcome(outcomes so far)``."""
    columns = (SpinnerColumn(), "{task.description}", BarColumn(), "{task.fields[count]}")
    width = max(map(len, ids), default=0)
    outcomes = []
    with Progress(
        *columns,
        TimeElapsedColumn(),
        console=console,
        transient=True,
        disable=not console.is_terminal,
    ) as progress:
        overall = progress.add_task("reproduce", total=len(ids), count=f"0/{len(ids)}")
        for experiment_id in ids:
            outcome = finished.get(experiment_id)
            if outcome is None:
                task = progress.add_task(escape(experiment_id), total=None, count="")
                outcome = run_experiment(experiment_id, out, size)
                # Each compiled program keeps its code mapped (an iLQG solve thousands of
                # memory maps); over a whole reproduce they would pass Linux's default
                # vm.max_map_count (65,530) and LLVM would fail to allocate. Experiments
                # share no compiled code, so drop it between them.
                jax.clear_caches()
                progress.remove_task(task)
            outcomes.append(outcome)
            progress.console.print(
                compact_line(outcome, width), no_wrap=True, overflow="ellipsis", highlight=False
            )
            on_outcome(outcomes)
            progress.update(overall, advance=1, count=f"{len(outcomes)}/{len(ids)}")
    return outcomes


def _print_summary(console: Console, outcomes: list, files, seconds: float) -> None:
    """The summary table, what was reused, the report's paths and what failed."""
    console.print(summary_table(outcomes))
    reused = sum(o.reused for o in outcomes)
    if reused:
        console.print(
            f"reused {reused} of {len(outcomes)} finished run(s) (same size, parameters and "
            "source; --rerun runs them again)"
        )
    for label, path in (("report", files.html), ("markdown", files.markdown)):
        console.print(f"{label}: {escape(str(path))}")
    console.print(f"summary: {escape(str(files.summary))}")
    failed = {
        "invariants FAILED in": [o.id for o in outcomes if o.failed_invariants],
        "figures FAILED in": [o.id for o in outcomes if o.plot_error],
        f"raised (traceback in OUT/ID/{ERROR_FILE}) in": [o.id for o in outcomes if o.error],
    }
    for what, ids_failed in failed.items():
        if ids_failed:
            console.print(f"[bold red]{escape(what)}: {escape(', '.join(ids_failed))}[/]")
    console.print(f"wall time {format_seconds(seconds)}")
    if all(o.passed for o in outcomes):
        console.print("[green]all invariants passed[/]")


@app.command()
def reproduce(
    quick: Annotated[bool, typer.Option("--quick", help=QUICK_HELP)] = False,
    full: Annotated[
        bool, typer.Option("--full", help=f"{FULL_HELP} Prints the expected time first.")
    ] = False,
    only: Annotated[
        list[str] | None,
        typer.Option(
            metavar="PATTERN",
            help="Only the experiments whose id matches this glob (repeatable, or "
            "comma-separated), e.g. 'nf-fig*'.",
        ),
    ] = None,
    out: Annotated[
        Path, typer.Option(help="Output folder (OUT/ID/ and OUT/report.html).")
    ] = DEFAULT_OUT,
    rerun: Annotated[
        bool, typer.Option("--rerun", help="Run again the experiments already finished.")
    ] = False,
) -> None:
    """Run every registered experiment, grouped by seed, and write OUT/report.html,
    OUT/report.md and OUT/summary.json; a finished run of the same size, parameters
    and source is reused (an interrupted run resumes). The exit status is 1 when any
    invariant fails, any figure cannot be written or any experiment raises."""
    size = _size(quick, full)
    try:
        ids = select_ids(only)
    except ValueError as error:
        _fail(str(error))
    console = Console()
    started = datetime.now(UTC)
    begin = time.perf_counter()
    finished = {} if rerun else {i: load_outcome(i, out, size) for i in ids}
    finished = {i: outcome for i, outcome in finished.items() if outcome is not None}
    _announce(console, ids, finished, size, out)
    record = {
        "size": size,
        "only": ",".join(only) if only else None,
        "command": _command(size, only, out, rerun),
        "started_utc": started.isoformat(),
        **environment(),
    }

    def write(outcomes: list[ExperimentOutcome]):
        seconds = time.perf_counter() - begin
        return write_report(outcomes, out, {**record, "wall_seconds": seconds})

    try:
        outcomes = _run_all(ids, finished, out, size, console, write)
    except KeyboardInterrupt:
        console.print(
            f"[bold yellow]interrupted[/]: {escape(str(out / 'report.html'))} covers the "
            "experiments that finished; the same command resumes"
        )
        raise typer.Exit(130) from None
    files = write(outcomes)
    _print_summary(console, outcomes, files, time.perf_counter() - begin)
    if not all(o.passed for o in outcomes):
        raise typer.Exit(1)


@app.command()
def show(
    experiment_id: Annotated[str, typer.Argument(metavar="ID", help="See `reachkit list`.")],
    out: Annotated[Path, typer.Option(help="The folder of the run (reads OUT/ID/).")] = DEFAULT_OUT,
) -> None:
    """Print the full tables and check tables of a finished run of one experiment."""
    _known(experiment_id)
    outcome = read_outcome(experiment_id, out)
    folder = out / experiment_id
    if outcome is None:
        error_file = folder / ERROR_FILE
        if error_file.is_file():
            Console(stderr=True).print(escape(error_file.read_text()), highlight=False)
            _fail(f"the last run of {experiment_id} in {folder} raised (traceback above)")
        _fail(
            f"no finished run of {experiment_id} in {folder}: run `reachkit run "
            f"{experiment_id} --out {out}` or `reachkit reproduce --out {out}` first"
        )
    experiment = experiments.get(experiment_id)
    print_outcome(experiment, outcome, read_arrays(outcome.folder), Console())


@app.command()
def bench(quick: Annotated[bool, typer.Option(help="Short benchmarks.")] = False) -> None:
    """Run the benchmarks (reachkit.benchmarks) and print their ratios."""
    from .benchmarks.runner import main

    raise typer.Exit(main(["--quick"] if quick else []) or 0)
