"""``readtheroom annotations {kappa,merge,export,import,template}``: the 2 s interval CSV
(and its ELAN exchange)."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

HELP = "annotator agreement, merging, export of the 2 s interval labels"


def register(sub: Any) -> None:
    parser: argparse.ArgumentParser = sub.add_parser("annotations", help=HELP)
    cmds = parser.add_subparsers(dest="annotations_cmd", metavar="CMD", required=True)

    k = cmds.add_parser("kappa", help="Cohen's kappa between two annotators on decision timing")
    k.add_argument("a", type=Path, help="annotations CSV (holding both annotators, or the first)")
    k.add_argument("b", type=Path, nargs="?", help="a second CSV holding the other annotator")
    k.add_argument("--first", default="a", help="first annotator's name (default a)")
    k.add_argument("--second", default="b", help="second annotator's name (default b)")
    k.set_defaults(func=_kappa)

    m = cmds.add_parser("merge", help="merge two annotators by the earlier decision timing")
    m.add_argument("src", type=Path)
    m.add_argument("--out", type=Path, required=True)
    m.add_argument("--annotators", nargs=2, default=["a", "b"], metavar=("FIRST", "SECOND"))
    m.add_argument("--only-merged", action="store_true", help="write only the merged rows")
    m.set_defaults(func=_merge)

    e = cmds.add_parser(
        "export", help="export the review page's labels (or an annotations CSV) to CSV or ELAN"
    )
    e.add_argument("run_dir", type=Path, help="a run directory, or an annotations CSV")
    e.add_argument("--out", type=Path, required=True, help="CSV, .eaf, or a folder of .eaf")
    e.add_argument("--recording", help="only this recording's labels")
    e.add_argument("--format", choices=("csv", "eaf"), help="default: eaf if --out ends in .eaf")
    e.add_argument("--media", help="the video the .eaf links to (one episode)")
    e.set_defaults(func=_export)

    i = cmds.add_parser("import", help="read ELAN .eaf files back to an annotations CSV")
    i.add_argument("eaf", type=Path, nargs="+", help=".eaf files written by `export --format eaf`")
    i.add_argument("--out", type=Path, required=True)
    i.set_defaults(func=_import)

    t = cmds.add_parser("template", help="a CSV to fill in, prefilled from a run's events")
    t.add_argument("run_dir", type=Path)
    t.add_argument("--out", type=Path, required=True)
    t.add_argument("--annotator", default="a")
    t.set_defaults(func=_template)


def _kappa(args: argparse.Namespace) -> int:
    from readtheroom.evaluation.annotations_io import agreement, load_pair

    df = load_pair(args.a, args.b, args.first, args.second)
    print(agreement(df, args.first, args.second))
    return 0


def _merge(args: argparse.Namespace) -> int:
    from readtheroom.evaluation.annotations_io import merge_file

    df = merge_file(args.src, args.out, tuple(args.annotators), not args.only_merged)
    print(f"wrote {args.out}: {int((df['annotator'] == 'merged').sum())} merged rows")
    return 0


def _export(args: argparse.Namespace) -> int:
    from readtheroom.errors import EvaluationError
    from readtheroom.evaluation.annotations_io import export_labels
    from readtheroom.evaluation.rundir import load_run
    from readtheroom.evaluation.verdicts import VERDICTS_DB, VerdictStore

    if (args.format or ("eaf" if args.out.suffix == ".eaf" else "csv")) == "eaf":
        return _export_eaf(args)
    root = load_run(args.run_dir).root
    if not (root / VERDICTS_DB).is_file():
        raise EvaluationError(f"{root}: no {VERDICTS_DB}; annotate in `readtheroom review` first")
    n = export_labels(VerdictStore(root), args.out, args.recording)
    print(f"wrote {args.out}: {n} interval rows")
    return 0


def _template(args: argparse.Namespace) -> int:
    from readtheroom.evaluation.annotations_io import write_template
    from readtheroom.evaluation.rundir import load_run

    n = write_template(load_run(args.run_dir), args.out, args.annotator)
    print(f"wrote {args.out}: {n} interval rows to fill in")
    return 0


def _export_eaf(args: argparse.Namespace) -> int:
    from readtheroom.errors import EvaluationError
    from readtheroom.evaluation.annotations_io import labels_frame
    from readtheroom.evaluation.rundir import load_run
    from readtheroom.evaluation.verdicts import VERDICTS_DB, VerdictStore
    from readtheroom.export.elan import write_eaf
    from readtheroom.formats import read_annotations

    if args.run_dir.is_file():
        df = read_annotations(args.run_dir)
        if args.recording:
            df = df[df["episode_id"] == args.recording]
    else:
        root = load_run(args.run_dir).root
        if not (root / VERDICTS_DB).is_file():
            raise EvaluationError(
                f"{root}: no {VERDICTS_DB}; annotate in `readtheroom review` first"
            )
        df = labels_frame(VerdictStore(root), args.recording)
    paths = write_eaf(df, args.out, args.media, str(args.run_dir))
    print(f"wrote {len(paths)} ELAN file(s): {', '.join(map(str, paths))}")
    return 0


def _import(args: argparse.Namespace) -> int:
    from readtheroom.export.elan import read_eafs
    from readtheroom.formats import write_annotations

    df = read_eafs(args.eaf)
    write_annotations(args.out, df)
    print(f"wrote {args.out}: {len(df)} interval rows from {len(args.eaf)} ELAN file(s)")
    return 0
