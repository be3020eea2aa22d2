"""Provenance of an experiment's run: what produced ``OUT/ID/`` and under which options.

``provenance.json`` sits beside ``checks.json``: the reachkit version and the git
commit of its source tree (with whether that tree had uncommitted changes), the
Python, JAX and NumPy versions, the platform, the run's options (quick or not,
the experiment's parameters) and when it started and how long it took.
"""

from __future__ import annotations

import dataclasses
import json
import math
import os
import platform
import subprocess
from collections.abc import Mapping
from datetime import UTC, datetime
from pathlib import Path

import jax
import numpy as np

from .. import __version__
from ..experiments.base import Experiment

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


def provenance(experiment: Experiment, *, quick: bool, started: datetime, seconds: float) -> dict:
    """The provenance record of one run of `experiment`.

    started: when the run began (timezone-aware, written in UTC ISO 8601);
    seconds: its wall-clock time [s].
    """
    if started.tzinfo is None:
        raise ValueError("started must be a timezone-aware datetime (e.g. datetime.now(UTC))")
    return {
        "experiment": experiment.id,
        "reachkit": __version__,
        "git": git_state(),
        "python": platform.python_version(),
        "jax": jax.__version__,
        "jax_backend": jax.default_backend(),
        "numpy": np.__version__,
        "platform": {
            "platform": platform.platform(),
            "machine": platform.machine(),
            "processors": os.cpu_count(),
        },
        "options": {"quick": quick, "parameters": parameters(experiment)},
        "started_utc": started.astimezone(UTC).isoformat(),
        "wall_seconds": seconds,
    }


def write_provenance(record: Mapping, folder: Path) -> Path:
    """Write `record` (from `provenance`) to ``folder/provenance.json``."""
    path = Path(folder) / PROVENANCE_FILE
    path.write_text(json.dumps(json_ready(record), indent=2) + "\n")
    return path


def read_provenance(folder: Path) -> dict:
    """The record in ``folder/provenance.json``."""
    return json.loads((Path(folder) / PROVENANCE_FILE).read_text())
