"""report.html for a run directory. The evaluation package renders the report; this
module only loads the run for it, so the engine does not depend on its internals."""

from __future__ import annotations

from pathlib import Path


def write_report(run_dir: Path) -> Path:
    from readtheroom.evaluation.report import write_report as render
    from readtheroom.evaluation.rundir import load_run

    return render(load_run(run_dir))
