"""Experiments: one per figure or table of a seed (run, check, plot), found by id.

One sub-package per seed (`nori_frezza`, later `hersch_billard` and
`todorov_li_pan`) and `demo` for demonstrations; one module per figure or table.
Registration is automatic: every module of a sub-package is imported here, and a
module registers its experiment with `register` when it is imported, so adding a
module is enough. `ids()` lists the registered experiments (`ordered_ids()` in the
report's order, grouped by seed) and `get(id)` returns one; the report
(`reachkit.report.run_experiment`) runs it and writes its outputs.
"""

import importlib
import pkgutil

from .base import COMPARISONS as COMPARISONS
from .base import KINDS as KINDS
from .base import OTHER_GROUP as OTHER_GROUP
from .base import SIZES as SIZES
from .base import Check as Check
from .base import Experiment as Experiment
from .base import ExperimentConfig as ExperimentConfig
from .base import Result as Result
from .base import Table as Table
from .base import by_size as by_size
from .base import count_check as count_check
from .base import get as get
from .base import group as group
from .base import ids as ids
from .base import invariant as invariant
from .base import register as register
from .base import seed as seed
from .chunks import chunk_path as chunk_path
from .chunks import run_chunks as run_chunks

#: The sub-packages that hold experiments, one per seed (and the demonstrations).
SEED_PACKAGES = ("demo", "nori_frezza", "hersch_billard", "todorov_li_pan")


def ordered_ids() -> list[str]:
    """The registered ids in the report's order: grouped by seed sub-package (`group`)
    in `SEED_PACKAGES` order, then any other group by name; by id within a group."""

    def key(experiment_id: str) -> tuple[int, str, str]:
        name = group(get(experiment_id))
        rank = SEED_PACKAGES.index(name) if name in SEED_PACKAGES else len(SEED_PACKAGES)
        return rank, name, experiment_id

    return sorted(ids(), key=key)


def _import_experiment_modules() -> None:
    """Import every module of the seed sub-packages, which registers their experiments."""
    for package_name in SEED_PACKAGES:
        package = importlib.import_module(f"{__name__}.{package_name}")
        for module in pkgutil.iter_modules(package.__path__):
            importlib.import_module(f"{package.__name__}.{module.name}")


_import_experiment_modules()

from .demo.demo_reach import DemoReach as DemoReach  # noqa: E402
