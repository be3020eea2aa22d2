"""Reports: run experiments, write their check tables and print them.

`run_experiment(id, out_dir)` writes ``out_dir/ID/`` (``arrays.npz``,
``checks.json``, ``provenance.json``, figures) and prints the experiment's tables
and checks.
"""

from .checks import FIELDS as FIELDS
from .checks import check_record as check_record
from .checks import format_requirement as format_requirement
from .checks import print_checks as print_checks
from .checks import print_table as print_table
from .checks import read_checks as read_checks
from .checks import write_checks as write_checks
from .provenance import PROVENANCE_FILE as PROVENANCE_FILE
from .provenance import git_state as git_state
from .provenance import provenance as provenance
from .provenance import read_provenance as read_provenance
from .provenance import write_provenance as write_provenance
from .runner import ExperimentOutcome as ExperimentOutcome
from .runner import run_experiment as run_experiment
from .runner import summary_table as summary_table
