"""Reports: run experiments, write their check tables and print them.

`run_experiment(id, out_dir)` writes ``out_dir/ID/`` (figures, ``arrays.npz``,
``checks.json``) and prints the experiment's tables and checks.
"""

from .checks import FIELDS as FIELDS
from .checks import check_record as check_record
from .checks import print_checks as print_checks
from .checks import print_table as print_table
from .checks import read_checks as read_checks
from .checks import write_checks as write_checks
from .runner import ExperimentOutcome as ExperimentOutcome
from .runner import run_experiment as run_experiment
from .runner import summary_table as summary_table
