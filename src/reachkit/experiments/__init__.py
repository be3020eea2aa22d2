"""Experiments: one per figure or table of a seed (run, check, plot), found by id.

`ids()` lists the registered experiments and `get(id)` returns one; the report
(`reachkit.report.run_experiment`) runs it and writes its outputs.
"""

from . import demo_reach as demo_reach
from . import nf_fig2 as nf_fig2
from . import nf_fig3 as nf_fig3
from . import nf_fig4_table5 as nf_fig4_table5
from . import nf_growth as nf_growth
from . import nf_robustness as nf_robustness
from . import nf_timescale as nf_timescale
from .base import KINDS as KINDS
from .base import Check as Check
from .base import Experiment as Experiment
from .base import ExperimentConfig as ExperimentConfig
from .base import Result as Result
from .base import Table as Table
from .base import get as get
from .base import ids as ids
from .base import invariant as invariant
from .base import register as register
from .base import seed as seed
from .chunks import chunk_path as chunk_path
from .chunks import run_chunks as run_chunks
from .demo_reach import DemoReach as DemoReach
