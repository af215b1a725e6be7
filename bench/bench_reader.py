"""Accuracy of the Stage II text reader on the hand-written analysis corpus.

    PYTHONPATH=src .venv/bin/python -m bench.bench_reader [--errors] [tests/data/stage2_corpus/dev.txt ...]

Prints, per file, the accuracy and the confusion matrix (rows: true label, columns: what
``stage2.parsing.analysis_intent`` read; ``none`` = nothing to read). ``--errors``
lists the misread replies (used on dev.txt only while tuning; see the corpus README).
"""

from __future__ import annotations

import argparse
import re
from collections import Counter
from dataclasses import dataclass
from pathlib import Path

from readtheroom.records import Intent
from readtheroom.stage2.parsing import analysis_intent

CORPUS = Path(__file__).resolve().parents[1] / "tests" / "data" / "stage2_corpus"
LABELS = {
    "interact": Intent.INTERACT,
    "no_intent": Intent.NO_INTENT,
    "inconclusive": Intent.INCONCLUSIVE,
}
_HEADER = re.compile(r"^@@@ (\S+) \| (\S+) \| (\S+) \| (\S+)\s*$", re.M)


@dataclass(frozen=True, slots=True)
class Sample:
    id: str
    style: str
    kind: str
    label: Intent
    text: str


def load_corpus(path: str | Path) -> list[Sample]:
    """The samples of one corpus file (format: tests/data/stage2_corpus/README.md)."""
    text = Path(path).read_text(encoding="utf-8")
    heads = list(_HEADER.finditer(text))
    out = []
    for i, m in enumerate(heads):
        end = heads[i + 1].start() if i + 1 < len(heads) else len(text)
        out.append(Sample(m[1], m[2], m[3], LABELS[m[4]], text[m.end() : end].strip("\n")))
    return out


def confusion(samples: list[Sample]) -> Counter[tuple[Intent, Intent | None]]:
    return Counter((s.label, analysis_intent(s.text)) for s in samples)


def table(counts: Counter[tuple[Intent, Intent | None]]) -> str:
    cols: list[Intent | None] = [*LABELS.values(), None]
    names = {
        Intent.INTERACT: "Interact",
        Intent.NO_INTENT: "No Intent",
        Intent.INCONCLUSIVE: "Inconclusive",
        None: "none",
    }
    lines = ["| true \\ read | " + " | ".join(names[c] for c in cols) + " |"]
    lines.append("|---" * (len(cols) + 1) + "|")
    for row in LABELS.values():
        lines.append(f"| {names[row]} | " + " | ".join(str(counts[row, c]) for c in cols) + " |")
    return "\n".join(lines)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("files", nargs="*", default=[CORPUS / "dev.txt", CORPUS / "heldout.txt"])
    parser.add_argument("--errors", action="store_true")
    args = parser.parse_args()
    for path in args.files:
        samples = load_corpus(path)
        counts = confusion(samples)
        right = sum(n for (t, r), n in counts.items() if t is r)
        print(f"{Path(path).name}: {right}/{len(samples)} = {right / len(samples):.1%}")
        print(table(counts))
        if args.errors:
            for s in samples:
                got = analysis_intent(s.text)
                if got is not s.label:
                    print(f"--- {s.id} {s.style}: true {s.label.value}, read {got}\n{s.text}\n")


if __name__ == "__main__":
    main()
