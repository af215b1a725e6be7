"""The import graph between subpackages goes downhill (docs/architecture.md): a package
may import the ones below it, never one above. Parsed with ``ast``, so lazy imports
inside functions count as much as the ones at the top of a module."""

from __future__ import annotations

import ast
from pathlib import Path

import readtheroom

SRC = Path(readtheroom.__file__).parent

# Lower number = lower in the graph. Packages of one rank may import each other.
RANK = {
    # the shared base: records, errors, the registry, atomic writes
    "records": 0,
    "errors": 0,
    "registry": 0,
    "options": 0,
    "atomic": 0,
    "executors": 0,  # where tasks run (local, Ray): knows nothing of what they do
    "recordings": 1,
    "formats": 1,
    "sim": 2,  # a source of datasets beside the recordings; only the CLI drives it
    "perception": 3,
    "stage1": 4,
    "stage2": 5,
    "decisions": 6,
    "evaluation": 7,
    "engine": 8,
    "export": 8,  # beside the engine: reads run directories, imports no engine code
    "cli": 9,
}

# (importing file, imported package) pairs that break the rule today, each to be fixed
# and then deleted from here. Empty: keep it so, a new entry needs a reason beside it.
KNOWN_EXCEPTIONS: set[tuple[str, str]] = set()

# Nothing in the library drives the simulator: it makes data, the pipeline reads data.
ONLY_CLI_IMPORTS = {"sim", "cli"}


def _package(path: Path) -> str:
    rel = path.relative_to(SRC)
    return rel.parts[0] if len(rel.parts) > 1 else rel.stem


def _imported_packages(path: Path) -> set[str]:
    out = set()
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
        names: list[str] = []
        if isinstance(node, ast.Import):
            names = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            names = [node.module]
        for name in names:
            parts = name.split(".")
            if parts[0] == "readtheroom" and len(parts) > 1:
                out.add(parts[1])
    return out


def _edges() -> list[tuple[str, str, str]]:
    """(file relative to the package root, its package, a package it imports)."""
    edges = []
    for path in sorted(SRC.rglob("*.py")):
        here = _package(path)
        for there in _imported_packages(path):
            if there != here:
                edges.append((str(path.relative_to(SRC)), here, there))
    return edges


def test_every_package_has_a_rank() -> None:
    packages = {_package(p) for p in SRC.rglob("*.py")} - {"__init__", "__main__"}
    assert packages <= set(RANK), (
        f"rank these in RANK and docs/architecture.md: {packages - set(RANK)}"
    )


def test_imports_go_downhill() -> None:
    uphill = [
        f"{file} ({here}) imports {there}"
        for file, here, there in _edges()
        if RANK[there] > RANK[here] and (file, there) not in KNOWN_EXCEPTIONS
    ]
    assert not uphill, "imports against the graph of docs/architecture.md:\n" + "\n".join(uphill)


def test_only_the_cli_drives_the_simulator_and_the_cli() -> None:
    offenders = [
        f"{file} ({here}) imports {there}"
        for file, here, there in _edges()
        if there in ONLY_CLI_IMPORTS and here != "cli"
    ]
    assert not offenders, "\n".join(offenders)


def test_known_exceptions_are_still_needed() -> None:
    # An exception that no longer happens is deleted, so the list only ever shrinks.
    real = {(file, there) for file, _, there in _edges()}
    assert real >= KNOWN_EXCEPTIONS, KNOWN_EXCEPTIONS - real


def test_the_checker_sees_a_lazy_import(tmp_path: Path) -> None:
    module = tmp_path / "m.py"
    module.write_text(
        "def f():\n    from readtheroom.engine import Engine\n    import readtheroom.cli.main\n"
    )
    assert _imported_packages(module) == {"engine", "cli"}
