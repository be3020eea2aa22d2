"""Reports: run experiments, write their check tables and print them.

`run_experiment(id, out_dir, size)` writes ``out_dir/ID/`` (``arrays.npz``,
``checks.json``, figures, and ``provenance.json`` last) and contains the
experiment's failures; `load_outcome` reads back a finished run to reuse and
`read_outcome` any finished run. `write_report(outcomes, out_dir, run)` gathers a
run's outcomes into ``out_dir/report.html``, ``report.md`` and ``summary.json``.
"""

from .checks import FIELDS as FIELDS
from .checks import check_record as check_record
from .checks import format_requirement as format_requirement
from .checks import print_checks as print_checks
from .checks import print_table as print_table
from .checks import read_checks as read_checks
from .checks import write_checks as write_checks
from .document import RUN_FIELDS as RUN_FIELDS
from .document import ReportFiles as ReportFiles
from .document import render_html as render_html
from .document import render_markdown as render_markdown
from .document import summary as summary
from .document import write_report as write_report
from .provenance import PROVENANCE_FILE as PROVENANCE_FILE
from .provenance import environment as environment
from .provenance import git_state as git_state
from .provenance import provenance as provenance
from .provenance import read_provenance as read_provenance
from .provenance import source_digest as source_digest
from .provenance import write_provenance as write_provenance
from .runner import ExperimentOutcome as ExperimentOutcome
from .runner import compact_line as compact_line
from .runner import load_outcome as load_outcome
from .runner import read_arrays as read_arrays
from .runner import read_outcome as read_outcome
from .runner import run_experiment as run_experiment
from .runner import select_ids as select_ids
from .runner import status_word as status_word
from .runner import summary_table as summary_table
