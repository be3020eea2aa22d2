"""Provenance of an experiment's run: what produced ``OUT/ID/`` and under which options.

``provenance.json`` sits beside ``checks.json``: the reachkit version, the git
commit of its source tree (with whether that tree had uncommitted changes) and a
digest of the package's source files, the Python, JAX and NumPy versions, the
platform, the run's options (its size and the experiment's parameters), when it
started and finished and how long it took, the figures it wrote (or the exception
that plotting raised), the traceback summary when the experiment raised, and
whether the run is complete. It is written last, so a folder whose provenance says
"complete" holds a finished run.
"""

from __future__ import annotations

import dataclasses
import functools
import hashlib
import json
import math
import os
import platform
import subprocess
from collections.abc import Mapping, Sequence
from datetime import UTC, datetime, timedelta
from pathlib import Path

import jax
import numpy as np

from .. import __version__
from ..experiments.base import SIZES, Experiment

#: The file an experiment's provenance is written to, in its folder.
PROVENANCE_FILE = "provenance.json"
#: What a git field holds when the source is not a git checkout (or git is missing).
UNKNOWN = "unknown"
#: Seconds a git query may take before it counts as unknown.
GIT_TIMEOUT = 10.0

_PACKAGE_DIR = Path(__file__).resolve().parent.parent


def _git(args: list[str], folder: Path) -> str | None:
    """The stripped output of ``git ARGS`` run in `folder`; None when it fails."""
    try:
        done = subprocess.run(
            ["git", *args], cwd=folder, capture_output=True, text=True, timeout=GIT_TIMEOUT
        )
    except (OSError, subprocess.SubprocessError):
        return None
    return done.stdout.strip() if done.returncode == 0 else None


def git_state(folder: Path = _PACKAGE_DIR) -> dict[str, str | bool]:
    """{"commit": HEAD's hash, "dirty": uncommitted changes in the work tree} of the git
    checkout that tracks `folder` (reachkit's package folder by default).

    Both are "unknown" when `folder` is not tracked by a git checkout (e.g. an installed
    package inside an ignored virtual environment) or git cannot be run; never raises.
    """
    tracked = _git(["ls-files", "--error-unmatch", "--", "."], folder)
    commit = _git(["rev-parse", "HEAD"], folder) if tracked else None
    status = _git(["status", "--porcelain"], folder) if commit else None
    if commit is None or status is None:
        return {"commit": UNKNOWN, "dirty": UNKNOWN}
    return {"commit": commit, "dirty": bool(status)}


def json_ready(value):
    """`value` as plain JSON: NumPy scalars and arrays as numbers and lists, tuples as
    lists, non-finite floats as "nan" / "inf" / "-inf"; any other object (e.g. a
    model passed as a parameter) as its type's name in angle brackets."""
    if isinstance(value, np.ndarray | np.generic):
        return json_ready(value.tolist())
    if isinstance(value, Mapping):
        return {str(k): json_ready(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [json_ready(v) for v in value]
    if isinstance(value, float):
        return value if math.isfinite(value) else str(value)
    if value is None or isinstance(value, bool | int | str):
        return value
    return f"<{type(value).__qualname__}>"


def parameters(experiment: Experiment) -> dict:
    """The experiment's parameters: its dataclass fields and their values (JSON-ready);
    empty for an experiment that is not a dataclass."""
    if not dataclasses.is_dataclass(experiment):
        return {}
    return {f.name: json_ready(getattr(experiment, f.name)) for f in dataclasses.fields(experiment)}


@functools.cache
def source_digest(folder: Path = _PACKAGE_DIR) -> str:
    """SHA-256 of the Python source below `folder` (reachkit's package by default): every
    ``*.py`` file's path relative to `folder` and its bytes, in sorted order.

    It tells apart two runs of the same commit from work trees with different
    uncommitted changes, and two installed copies of the same version with different
    source. Computed once per process, on first use: files edited while a process
    runs do not change its digest (nor the code it has imported).
    """
    digest = hashlib.sha256()
    for path in sorted(folder.rglob("*.py")):
        digest.update(f"{path.relative_to(folder).as_posix()}\0".encode())
        digest.update(path.read_bytes())
        digest.update(b"\0")
    return digest.hexdigest()


#: The provenance fields that describe the machine and the software of a run (the keys
#: of `environment`): the same for every experiment of one run, and for every timing of
#: one reference (`reachkit.report.timings`).
ENVIRONMENT_FIELDS = (
    "reachkit",
    "git",
    "source_sha256",
    "python",
    "jax",
    "jax_backend",
    "numpy",
    "platform",
)


def environment() -> dict:
    """What produced a run, the same for every experiment of one process: the reachkit
    version, the git state (`git_state`), the source digest (`source_digest`), the
    Python, JAX and NumPy versions, JAX's default backend and the platform."""
    return {
        "reachkit": __version__,
        "git": git_state(),
        "source_sha256": source_digest(),
        "python": platform.python_version(),
        "jax": jax.__version__,
        "jax_backend": jax.default_backend(),
        "numpy": np.__version__,
        "platform": {
            "platform": platform.platform(),
            "machine": platform.machine(),
            "processors": os.cpu_count(),
        },
    }


def provenance(
    experiment: Experiment,
    *,
    size: str,
    started: datetime,
    seconds: float,
    figures: Sequence[str] = (),
    plot_error: str | None = None,
    error: str | None = None,
) -> dict:
    """The provenance record of one run of `experiment`: "experiment", the `environment`
    fields, "options" ({"size", "parameters"}), "started_utc" and "finished_utc"
    (ISO 8601), "wall_seconds", "figures", "plot_error", "error" and "complete".

    size: the run's size (one of `SIZES`). started: when the run began
    (timezone-aware, written in UTC); seconds: its wall-clock time [s], run, checks
    and figures. figures: the figures' paths relative to the experiment's folder.
    plot_error: the exception that plotting raised ("Type: message"), None when the
    figures were written. error: the traceback summary when the experiment's run or
    checks raised; then the run is not complete ("complete": false).

    Raises ValueError for an unknown size or a naive `started`.
    """
    if size not in SIZES:
        raise ValueError(f"size must be one of {SIZES}, got {size!r}")
    if started.tzinfo is None:
        raise ValueError("started must be a timezone-aware datetime (e.g. datetime.now(UTC))")
    started = started.astimezone(UTC)
    return {
        "experiment": experiment.id,
        **environment(),
        "options": {"size": size, "parameters": parameters(experiment)},
        "started_utc": started.isoformat(),
        "finished_utc": (started + timedelta(seconds=seconds)).isoformat(),
        "wall_seconds": seconds,
        "figures": list(figures),
        "plot_error": plot_error,
        "error": error,
        "complete": error is None,
    }


def write_provenance(record: Mapping, folder: Path) -> Path:
    """Write `record` (from `provenance`) to ``folder/provenance.json``."""
    path = Path(folder) / PROVENANCE_FILE
    path.write_text(json.dumps(json_ready(record), indent=2) + "\n")
    return path


def read_provenance(folder: Path) -> dict:
    """The record in ``folder/provenance.json``."""
    return json.loads((Path(folder) / PROVENANCE_FILE).read_text())
