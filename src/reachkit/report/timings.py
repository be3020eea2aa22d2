"""Run-time estimates: reference timings of the default run, scaled by each experiment's work.

``reference_timings.json`` (package data, beside this module) holds the wall-clock
seconds of every experiment's default-size run on one machine, with that machine
and the environment (reachkit version, git commit and whether the tree was dirty,
Python, JAX, NumPy) taken from the runs' ``provenance.json``. The estimate of a run
of `size` is

    expected_seconds(id, size) = reference(id) * work(size) / work("default"),

`Experiment.work` being proportional to the run time (e.g. trajectories x steps).

Limit of the estimate: it scales the whole default time, compilation and other fixed
costs included. Write the default time D = C + W, C the part that does not grow with
the work (mostly JAX compiling, which dominates small runs) and W the part that does;
a size with work ratio r = work(size) / work("default") takes about C + r W, so the
estimate r D is off by (r - 1) C. For r >= 1 (full) it overestimates, by a factor of
at most D / W = 1 / (1 - c), c = C / D the fixed share of the default run; for r < 1
(quick) it underestimates. A machine other than the reference's scales every time by
its own speed.

Regenerate the data file from a finished default run (every experiment, on the
reference machine, with nothing else running)::

    reachkit reproduce --out /tmp/default-run
    python -m reachkit.report.timings /tmp/default-run

It reads ``RESULTS_DIR/ID/provenance.json`` (wall_seconds; options.size, or
options.quick for records that predate sizes) and writes the package's
``reference_timings.json`` (``--output PATH`` writes elsewhere).
"""

from __future__ import annotations

import argparse
import json
import math
import numbers
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from importlib import resources
from pathlib import Path
from typing import Any

from .. import experiments
from ..experiments.base import SIZES
from .provenance import ENVIRONMENT_FIELDS, PROVENANCE_FILE

#: The reference timings shipped with reachkit (package data of reachkit.report).
REFERENCE_NAME = "reference_timings.json"
#: The size the reference timings are measured at.
REFERENCE_SIZE = "default"


@dataclass(frozen=True)
class Timings:
    """Reference timings: `seconds` (experiment id -> wall-clock seconds of its
    default-size run, figures included), `environment` (the `ENVIRONMENT_FIELDS` of
    the runs' provenance: machine, versions, git commit) and `measured_utc` (when the
    first of the runs started, ISO 8601).

    Raises TypeError or ValueError for seconds that are not positive finite numbers.
    """

    seconds: Mapping[str, float]
    environment: Mapping[str, Any]
    measured_utc: str

    def __post_init__(self):
        for experiment_id, value in self.seconds.items():
            if isinstance(value, bool) or not isinstance(value, numbers.Real):
                raise TypeError(f"the timing of {experiment_id!r} must be a number, got {value!r}")
            if not (math.isfinite(value) and value > 0):
                raise ValueError(
                    f"the timing of {experiment_id!r} must be a positive number of seconds, "
                    f"got {value!r}"
                )


def _check_size(size: str) -> None:
    if size not in SIZES:
        raise ValueError(f"size must be one of {SIZES}, got {size!r}")


def read_timings(path: Path | None = None) -> Timings:
    """The timings in `path`, or the reference shipped with reachkit when None.

    Raises ValueError for a file that is not a timings file (missing keys).
    """
    text = (
        resources.files(__package__).joinpath(REFERENCE_NAME).read_text()
        if path is None
        else Path(path).read_text()
    )
    data = json.loads(text)
    missing = {"seconds", "environment", "measured_utc"} - set(data)
    if missing:
        raise ValueError(f"{path or REFERENCE_NAME} is not a timings file: no {sorted(missing)}")
    return Timings(dict(data["seconds"]), dict(data["environment"]), data["measured_utc"])


def write_timings(timings: Timings, path: Path) -> Path:
    """Write `timings` to `path` (JSON, ids sorted) and return the path."""
    data = {
        "about": (
            f"wall-clock seconds of each experiment's {REFERENCE_SIZE}-size run on the "
            "machine in 'environment'; regenerate with `python -m reachkit.report.timings "
            "RESULTS_DIR` (see reachkit.report.timings)"
        ),
        "size": REFERENCE_SIZE,
        "measured_utc": timings.measured_utc,
        "environment": dict(timings.environment),
        "seconds": {k: round(timings.seconds[k], 3) for k in sorted(timings.seconds)},
    }
    path = Path(path)
    path.write_text(json.dumps(data, indent=2) + "\n")
    return path


def expected_seconds(
    experiment_id: str, size: str, *, timings: Timings | None = None
) -> float | None:
    """The expected wall-clock time [s] of the registered experiment `experiment_id` at
    `size`: its reference default time x work(size) / work("default") (the module's
    docstring states the estimate's limit). None when `timings` (the shipped reference
    when None) has no time for it.

    Raises ValueError for an unknown size or experiment id, or an experiment whose work
    is not a positive finite number.
    """
    _check_size(size)
    experiment = experiments.get(experiment_id)
    timings = read_timings() if timings is None else timings
    reference = timings.seconds.get(experiment_id)
    if reference is None:
        return None
    work = {s: experiment.work(s) for s in (size, REFERENCE_SIZE)}
    for s, value in work.items():
        if not (isinstance(value, numbers.Real) and math.isfinite(value) and value > 0):
            raise ValueError(
                f"{experiment_id}.work({s!r}) must be a positive finite number, got {value!r}"
            )
    return reference * work[size] / work[REFERENCE_SIZE]


def expected_run_seconds(
    ids: Iterable[str], size: str, *, timings: Timings | None = None
) -> tuple[float, list[str]]:
    """The expected wall-clock time [s] of running the experiments `ids` at `size` one
    after the other (the sum of `expected_seconds`), and the ids without a reference
    time (not counted in the sum). Raises as `expected_seconds`.
    """
    timings = read_timings() if timings is None else timings
    total, missing = 0.0, []
    for experiment_id in ids:
        seconds = expected_seconds(experiment_id, size, timings=timings)
        if seconds is None:
            missing.append(experiment_id)
        else:
            total += seconds
    return total, missing


def _record_size(record: Mapping) -> str | None:
    """The size of a provenance record: options.size, or for a record that predates
    sizes "quick" / "default" from options.quick; None when neither is there."""
    options = record.get("options", {})
    if "size" in options:
        return options["size"]
    if "quick" in options:
        return "quick" if options["quick"] else REFERENCE_SIZE
    return None


def _skip_reason(record: Mapping) -> str | None:
    """Why a provenance record cannot serve as a reference timing; None when it can."""
    size = _record_size(record)
    if size != REFERENCE_SIZE:
        return f"size {size!r}, not {REFERENCE_SIZE!r}"
    if record.get("error") is not None or record.get("complete") is False:
        return "the run did not complete"
    return None


def timings_from_results(results_dir: Path) -> tuple[Timings, dict[str, str]]:
    """Reference timings from a finished default run: every ``RESULTS_DIR/ID/
    provenance.json`` of a complete default-size run, and {id: why it was skipped}
    for the other records (another size, a failed run).

    Raises ValueError when no usable record is found, or when the records disagree on
    an `ENVIRONMENT_FIELDS` field (one reference is one machine, commit and software).
    """
    results_dir = Path(results_dir)
    seconds, skipped, environments, started = {}, {}, {}, []
    for path in sorted(results_dir.glob(f"*/{PROVENANCE_FILE}")):
        record = json.loads(path.read_text())
        experiment_id = record.get("experiment", path.parent.name)
        reason = _skip_reason(record)
        if reason is not None:
            skipped[experiment_id] = reason
            continue
        seconds[experiment_id] = float(record["wall_seconds"])
        environments[experiment_id] = {k: record[k] for k in ENVIRONMENT_FIELDS if k in record}
        started.append(record["started_utc"])
    if not seconds:
        raise ValueError(
            f"no complete {REFERENCE_SIZE}-size run in {results_dir} (looked for "
            f"ID/{PROVENANCE_FILE}; skipped: {skipped or 'none'})"
        )
    environment = next(iter(environments.values()))
    differing = sorted(
        {
            k
            for env in environments.values()
            for k in ENVIRONMENT_FIELDS
            if env.get(k) != environment.get(k)
        }
    )
    if differing:
        raise ValueError(
            f"the runs in {results_dir} differ in {differing}: reference timings come from "
            "one run of every experiment on one machine and commit"
        )
    return Timings(seconds, environment, min(started)), skipped


def main(argv: Sequence[str] | None = None) -> int:
    """``python -m reachkit.report.timings RESULTS_DIR [--output PATH]``: regenerate the
    reference timings from a finished default run (see the module's docstring)."""
    parser = argparse.ArgumentParser(
        prog="python -m reachkit.report.timings",
        description="Write reference timings from a finished default run's provenance.",
    )
    parser.add_argument("results_dir", type=Path, help="the OUT folder of a default run")
    parser.add_argument(
        "--output",
        type=Path,
        default=Path(__file__).with_name(REFERENCE_NAME),
        help="where to write the timings (default: reachkit's reference_timings.json)",
    )
    args = parser.parse_args(argv)
    try:
        timings, skipped = timings_from_results(args.results_dir)
    except ValueError as error:
        parser.exit(1, f"error: {error}\n")
    path = write_timings(timings, args.output)
    for experiment_id, seconds in sorted(timings.seconds.items()):
        print(f"{experiment_id:<30} {seconds:9.1f} s")
    for experiment_id, reason in sorted(skipped.items()):
        print(f"{experiment_id:<30} skipped: {reason}")
    platform = timings.environment.get("platform", {})
    print(
        f"total {sum(timings.seconds.values()):.1f} s on {platform.get('processors', '?')} "
        f"processors ({platform.get('platform', 'unknown platform')}); wrote {path}"
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
