"""Fault injection at the format boundary (issue 16): keypoints, annotations, models and
manifests. Recordings are in tests/test_recordings_bad.py.

The per-column cases are generated from the formats' own schemas
(``KEYPOINT_SCHEMA``, ``ANNOTATION_SCHEMA``), so a new column gets its bad cases for
free. Every case runs the CLI (``main(argv)``, in process to stay fast) and asserts: exit
2, exactly one line on stderr naming the file and the field, no traceback, and the output
file that was already there is left as it was (nothing already computed is lost).
"""

from __future__ import annotations

import json
import os
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
import pytest

from readtheroom.cli.main import main
from readtheroom.formats.annotations import ANNOTATION_SCHEMA, write_annotations
from readtheroom.formats.keypoints import KEYPOINT_SCHEMA, write_keypoints
from readtheroom.records import COCO17
from readtheroom.stage1 import GazeShiftDetector
from readtheroom.stage1.features import FEATURE_NAMES

SENTINEL = b"computed before: must survive\n"

# -- shared fixtures -----------------------------------------------------------------


def _good_keypoints(n_frames: int = 45) -> pd.DataFrame:
    rng = np.random.default_rng(0)
    rows: list[dict[str, Any]] = []
    for f in range(n_frames):
        for tid in (1, 2):
            row: dict[str, Any] = {"frame": f, "t_s": f / 15, "track_id": tid}
            x0 = 100.0 * tid
            row |= {"bbox_x1": x0, "bbox_y1": 50.0, "bbox_x2": x0 + 80, "bbox_y2": 250.0}
            row["distance_m"] = 3.0 - f / n_frames
            for k, name in enumerate(COCO17):
                row[f"{name}_x"] = x0 + 5 * k + rng.normal(0, 1)
                row[f"{name}_y"] = 60 + 10 * k + rng.normal(0, 1)
                row[f"{name}_conf"] = 0.9
            rows.append(row)
    return pd.DataFrame(rows)


@pytest.fixture(scope="module")
def base(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    root = tmp_path_factory.mktemp("faults")
    rng = np.random.default_rng(0)
    x = rng.normal(size=(60, len(FEATURE_NAMES)))
    det = GazeShiftDetector(max_iter=3, max_depth=2).fit(x, (x[:, 0] > 0).astype(int))
    det.save(root / "model.skops")
    write_keypoints(root / "keypoints.parquet", _good_keypoints())
    (root / "rec").mkdir()
    return {"root": root, "model": root / "model.skops", "kp": root / "keypoints.parquet"}


@pytest.fixture(scope="module")
def good_table(base: dict[str, Path]) -> pd.DataFrame:
    return pd.read_parquet(base["kp"])


@pytest.fixture(autouse=True, scope="module")
def _one_parser() -> Any:
    """Build the CLI parser once for the module: ``main(argv)`` then runs as it always does,
    without rebuilding every subcommand's parser for each of the hundreds of cases."""
    import functools

    import readtheroom.cli.main as cli_main

    real = cli_main.build_parser
    cli_main.build_parser = functools.cache(real)  # type: ignore[assignment]
    yield
    cli_main.build_parser = real  # type: ignore[assignment]


def _cli(argv: list[str], out: Path, capsys: pytest.CaptureFixture[str]) -> tuple[int, str]:
    out.write_bytes(SENTINEL)
    code = main(argv)
    err = capsys.readouterr().err
    return code, err


def _assert_refused(
    code: int, err: str, out: Path, *needles: str
) -> None:  # the contract of every case
    assert "Traceback" not in err
    lines = err.strip().splitlines()
    assert code == 2, err
    assert len(lines) == 1, err
    for needle in needles:
        assert needle in lines[0], (needle, lines[0])
    assert out.read_bytes() == SENTINEL


# -- keypoints -----------------------------------------------------------------------

Edit = Callable[[pd.DataFrame], pd.DataFrame]


def _set(col: str, value: object, row: int = 7) -> Edit:
    def edit(df: pd.DataFrame) -> pd.DataFrame:
        out = df.copy()
        if isinstance(value, str):
            out[col] = out[col].astype(str)
        else:
            out[col] = out[col].astype("float64")
        out.loc[row, col] = value
        return out

    return edit


def _keypoint_cases() -> dict[str, tuple[Edit, str]]:
    """name -> (edit of a good table, the text the one-line error must contain)."""
    cases: dict[str, tuple[Edit, str]] = {}
    for spec in KEYPOINT_SCHEMA:
        c = spec.name
        cases[f"missing-{c}"] = (lambda df, c=c: df.drop(columns=[c]), c)
        cases[f"text-{c}"] = (_set(c, "abc"), c)
        cases[f"inf-{c}"] = (_set(c, np.inf), c)
        if not spec.nan_ok:
            cases[f"nan-{c}"] = (_set(c, np.nan), c)
        if np.isfinite(spec.min_value):
            cases[f"below-{c}"] = (_set(c, spec.min_value - 0.5), c)
        if np.isfinite(spec.max_value):
            cases[f"above-{c}"] = (_set(c, spec.max_value + 0.5), c)
        if spec.integer:
            cases[f"fraction-{c}"] = (_set(c, 1.5), c)
    cases["every-column-missing"] = (lambda df: pd.DataFrame({"other": [1, 2]}), "lacks column")
    cases["duplicated-row"] = (lambda df: pd.concat([df, df.iloc[[3]]], ignore_index=True), "row")
    cases["reversed-time"] = (
        lambda df: df.assign(t_s=(df["frame"].max() - df["frame"]) / 15.0),
        "goes back in time",
    )
    cases["two-times-in-a-frame"] = (_set("t_s", 9.0, row=1), "different t_s")
    return cases


KEYPOINT_CASES = _keypoint_cases()


def _keypoint_file_cases() -> dict[str, Callable[[Path, bytes], bytes]]:
    return {
        "zero-bytes": lambda _p, _good: b"",
        "random-bytes": lambda _p, _good: os.urandom(4096),
        "truncated": lambda _p, good: good[: len(good) // 2],
    }


@pytest.mark.parametrize("case", sorted(KEYPOINT_CASES))
def test_bad_keypoints(
    case: str,
    base: dict[str, Path],
    good_table: pd.DataFrame,
    tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
) -> None:
    edit, needle = KEYPOINT_CASES[case]
    bad = tmp_path / "kp.parquet"
    edit(good_table).to_parquet(bad, index=False)
    out = tmp_path / "events.jsonl"
    argv = ["detect", str(base["root"] / "rec"), "--detector", str(base["model"])]
    code, err = _cli([*argv, "--keypoints", str(bad), "--out", str(out)], out, capsys)
    _assert_refused(code, err, out, str(bad), needle)


@pytest.mark.parametrize("case", sorted(_keypoint_file_cases()))
def test_bad_keypoints_file(
    case: str, base: dict[str, Path], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    bad = tmp_path / "kp.parquet"
    bad.write_bytes(_keypoint_file_cases()[case](bad, base["kp"].read_bytes()))
    out = tmp_path / "events.jsonl"
    argv = ["detect", str(base["root"] / "rec"), "--detector", str(base["model"])]
    code, err = _cli([*argv, "--keypoints", str(bad), "--out", str(out)], out, capsys)
    _assert_refused(code, err, out, str(bad), "Parquet")


def test_good_keypoints_pass_the_cli(
    base: dict[str, Path], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    # the baseline every bad case edits: without the edit, the command succeeds
    out = tmp_path / "events.jsonl"
    argv = ["detect", str(base["root"] / "rec"), "--detector", str(base["model"])]
    assert main([*argv, "--keypoints", str(base["kp"]), "--out", str(out)]) == 0
    assert out.is_file()


def test_detect_with_keypoints_and_a_missing_recording(
    base: dict[str, Path], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "events.jsonl"
    rec = tmp_path / "no_such_bag"
    argv = ["detect", str(rec), "--detector", str(base["model"]), "--keypoints", str(base["kp"])]
    code, err = _cli([*argv, "--out", str(out)], out, capsys)
    _assert_refused(code, err, out, str(rec), "not found")


# -- annotations ---------------------------------------------------------------------


def _good_annotations() -> pd.DataFrame:
    rows = []
    for annotator in ("a", "b"):
        for pid in (1, 2):
            for i in range(4):
                rows.append(
                    {
                        "episode_id": "e1",
                        "person_id": pid,
                        "annotator": annotator,
                        "t_start_s": 2.0 * i,
                        "t_end_s": 2.0 * i + 2,
                        "preamble": "gaze-shift" if i == 1 else "none",
                        "cue": "none",
                        "signal": "none",
                        "decision": "approach" if i >= 2 + (annotator == "b") else "probe",
                    }
                )
    return pd.DataFrame(rows)


def _cell(col: str, value: str, row: int = 5) -> Callable[[pd.DataFrame], pd.DataFrame]:
    def edit(df: pd.DataFrame) -> pd.DataFrame:
        out = df.astype(str)
        out.loc[row, col] = value
        return out

    return edit


_BAD_CELLS = {
    "text": {"blank": ""},
    "integer": {"text": "x", "fraction": "1.5", "blank": "", "inf": "inf"},
    "seconds": {"text": "abc", "inf": "inf", "minus-inf": "-inf", "nan": "nan", "negative": "-1"},
    "vocab": {"unknown": "bogus"},
}


def _annotation_cases() -> dict[str, tuple[Callable[[pd.DataFrame], pd.DataFrame], str]]:
    cases: dict[str, tuple[Callable[[pd.DataFrame], pd.DataFrame], str]] = {}
    for spec in ANNOTATION_SCHEMA:
        c = spec.name
        cases[f"missing-{c}"] = (lambda df, c=c: df.drop(columns=[c]), c)
        for label, value in _BAD_CELLS[spec.kind].items():
            cases[f"{label}-{c}"] = (_cell(c, value), c)
    dup = lambda df: pd.concat([df, df.iloc[[5]]], ignore_index=True)  # noqa: E731
    cases["duplicated-row"] = (dup, "duplicates")
    cases["fully-overlapping"] = (
        lambda df: pd.concat([df, df.iloc[[5]].assign(decision="leave")], ignore_index=True),
        "duplicates",
    )
    cases["overlapping"] = (
        lambda df: pd.concat(
            [df, df.iloc[[5]].assign(t_start_s=df["t_start_s"].iloc[5] + 1, t_end_s=99.0)],
            ignore_index=True,
        ),
        "overlaps",
    )
    cases["reversed-interval"] = (_cell("t_end_s", "0.5", row=6), "not after")
    return cases


ANNOTATION_CASES = _annotation_cases()


def _encoded(text: str) -> dict[str, bytes]:
    return {
        "utf-16": text.encode("utf-16"),
        "latin-1": text.replace("e1", "é1").encode("latin-1"),
        "binary": os.urandom(300),
        "zero-bytes": b"",
    }


@pytest.mark.parametrize("case", sorted(ANNOTATION_CASES))
def test_bad_annotations(case: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    edit, needle = ANNOTATION_CASES[case]
    bad = tmp_path / "ann.csv"
    edit(_good_annotations()).to_csv(bad, index=False)
    out = tmp_path / "kappa.txt"  # kappa writes nothing; the sentinel checks it stays so
    code, err = _cli(["annotations", "kappa", str(bad)], out, capsys)
    _assert_refused(code, err, out, str(bad), needle)


@pytest.mark.parametrize("case", sorted(_encoded("")))
def test_bad_annotations_encoding(
    case: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    bad = tmp_path / "ann.csv"
    bad.write_bytes(_encoded(_good_annotations().to_csv(index=False))[case])
    out = tmp_path / "kappa.txt"
    code, err = _cli(["annotations", "kappa", str(bad)], out, capsys)
    _assert_refused(code, err, out, str(bad))


def test_good_annotations_pass_the_cli(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    good = tmp_path / "ann.csv"
    _good_annotations().to_csv(good, index=False)
    assert main(["annotations", "kappa", str(good)]) == 0
    assert "Cohen's kappa" in capsys.readouterr().out
    # a UTF-8 byte-order mark (Excel's "CSV UTF-8") is read as UTF-8
    good.write_bytes(b"\xef\xbb\xbf" + good.read_bytes())
    assert main(["annotations", "kappa", str(good)]) == 0


# -- manifests (and annotations that need one) ----------------------------------------


def _one_annotator() -> pd.DataFrame:
    df = _good_annotations()
    return df[df["annotator"] == "a"].reset_index(drop=True)


def _dataset(root: Path, manifest: Any) -> Path:
    root.mkdir(parents=True, exist_ok=True)
    write_keypoints(root / "kp.parquet", _good_keypoints())
    write_annotations(root / "ann.csv", _one_annotator())
    text = manifest if isinstance(manifest, str) else json.dumps(manifest)
    (root / "dataset.json").write_text(text)
    return root


def _episode_edit(field: str, value: object, person: bool = False) -> Callable[[dict], dict]:
    def edit(m: dict) -> dict:
        target = m["episodes"][1]["people"][0] if person else m["episodes"][1]
        target[field] = value
        return m

    return edit


MANIFEST_CASES: dict[str, tuple[Callable[[dict], Any], str]] = {
    "not-json": (lambda m: "{'episodes': [", "not valid JSON"),
    "a-list": (lambda m: [m], "JSON object"),
    "no-episodes": (lambda m: {"fps": 15}, "episodes"),
    "episodes-not-a-list": (lambda m: {**m, "episodes": {"e1": 1}}, "episodes"),
    "episode-not-an-object": (lambda m: {**m, "episodes": ["e1"]}, "episodes[0]"),
    "fps-text": (lambda m: {**m, "fps": "fast"}, "fps"),
    "fps-zero": (lambda m: {**m, "fps": 0}, "fps"),
    "fps-nan": (lambda m: json.dumps(m).replace('"fps": 15.0', '"fps": NaN'), "fps"),
    "deep-nesting": (lambda m: "[" * 30_000 + "]" * 30_000, "not valid JSON"),
    "duplicate-episode": (_episode_edit("episode_id", "e1"), "used twice"),
    "missing-episode_id": (lambda m: (m["episodes"][1].pop("episode_id"), m)[1], "episode_id"),
    "missing-day": (lambda m: (m["episodes"][1].pop("day"), m)[1], "episodes[1].day"),
    "day-text": (_episode_edit("day", "two"), "episodes[1].day"),
    "day-fraction": (_episode_edit("day", 1.5), "episodes[1].day"),
    "day-bool": (_episode_edit("day", True), "episodes[1].day"),
    "split-unknown": (_episode_edit("split", "validation"), "episodes[1].split"),
    "duration-negative": (_episode_edit("duration_s", -3), "episodes[1].duration_s"),
    "group-string-false": (_episode_edit("group", "false"), "episodes[1].group"),
    "files-a-list": (_episode_edit("files", ["kp.parquet"]), "episodes[1].files"),
    "files-absolute": (
        _episode_edit("files", {"keypoints": "/etc/passwd"}),
        "episodes[1].files.keypoints",
    ),
    "files-escape": (
        _episode_edit("files", {"keypoints": "../../kp.parquet"}),
        "episodes[1].files.keypoints",
    ),
    "people-not-a-list": (_episode_edit("people", "1, 2"), "episodes[1].people"),
    "person-id-text": (_episode_edit("person_id", "1", person=True), "people[0].person_id"),
    "person-role-unknown": (_episode_edit("role", "boss", person=True), "people[0].role"),
    "interactant-string-false": (
        _episode_edit("interactant", "false", person=True),
        "people[0].interactant",
    ),
    "person-twice": (
        _episode_edit("people", [{"person_id": 1}, {"person_id": 1}]),
        "twice",
    ),
}


def _base_manifest() -> dict:
    files = {"keypoints": "kp.parquet", "annotations": "ann.csv"}
    people = [{"person_id": 1, "role": "main"}, {"person_id": 2, "role": "companion"}]
    return {
        "version": 1,
        "fps": 15.0,
        "episodes": [
            {"episode_id": "e1", "day": 2, "files": files, "people": list(people)},
            {"episode_id": "e2", "day": 1, "files": files, "people": [dict(p) for p in people]},
        ],
    }


@pytest.mark.parametrize("case", sorted(MANIFEST_CASES))
def test_bad_manifest(case: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    edit, needle = MANIFEST_CASES[case]
    root = _dataset(tmp_path / "ds", edit(_base_manifest()))
    out = tmp_path / "model.skops"
    code, err = _cli(["train", str(root), "--out", str(out)], out, capsys)
    _assert_refused(code, err, out, str(root / "dataset.json"), needle)


UNKNOWN_CASES = {
    "unknown-episode": (lambda df: _cell("episode_id", "e9")(df), "e9"),
    "unknown-person": (lambda df: _cell("person_id", "7")(df), "person 7"),
}


@pytest.mark.parametrize("case", sorted(UNKNOWN_CASES))
def test_annotations_unknown_to_the_manifest(
    case: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    # `train` (and `eval stage1`, through the same loader) check annotations against the
    # manifest's episodes and people
    edit, needle = UNKNOWN_CASES[case]
    root = _dataset(tmp_path / "ds", _base_manifest())
    edit(_one_annotator()).to_csv(root / "ann.csv", index=False)
    out = tmp_path / "model.skops"
    code, err = _cli(["train", str(root), "--out", str(out)], out, capsys)
    _assert_refused(code, err, out, str(root / "ann.csv"), needle)


def test_good_dataset_reads(tmp_path: Path) -> None:
    from readtheroom.formats import read_dataset
    from readtheroom.stage1.dataset import load_annotations

    ds = read_dataset(_dataset(tmp_path / "ds", _base_manifest()))
    assert len(load_annotations(ds, ds.episodes)) == 8


# -- models --------------------------------------------------------------------------


def _skops(obj: Any) -> bytes:
    import skops.io as sio

    return sio.dumps(obj)


def _model_cases() -> dict[str, tuple[Callable[[bytes], bytes], str]]:
    from sklearn.linear_model import LogisticRegression
    from sklearn.preprocessing import FunctionTransformer

    from readtheroom.stage1.features import FEATURE_VERSION

    def lr() -> LogisticRegression:
        return LogisticRegression().fit(np.arange(8.0).reshape(-1, 2), [0, 1, 0, 1])

    meta = {"feature_version": FEATURE_VERSION}
    return {
        "zero-bytes": (lambda good: b"", "not a skops model file"),
        "random-bytes": (lambda good: os.urandom(2048), "not a skops model file"),
        "truncated": (lambda good: good[: len(good) // 2], "not a skops model file"),
        "plain-dict": (lambda good: _skops({"a": 1}), "holds a dict"),
        "bare-logistic-regression": (lambda good: _skops(lr()), "LogisticRegression"),
        "payload-with-foreign-model": (
            lambda good: _skops({"metadata": meta, "params": {}, "classes": [0, 1], "model": lr()}),
            "LogisticRegression",
        ),
        "untrusted-type": (
            lambda good: _skops({"metadata": meta, "model": FunctionTransformer(func=os.system)}),
            "refusing to load",
        ),
        "other-feature-version": (
            lambda good: _skops({"metadata": {"feature_version": -1}, "params": {}}),
            "feature version -1",
        ),
    }


MODEL_CASES = sorted(_model_cases())


@pytest.mark.parametrize("case", MODEL_CASES)
def test_bad_model(
    case: str, base: dict[str, Path], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    make, needle = _model_cases()[case]
    bad = tmp_path / "model.skops"
    bad.write_bytes(make(base["model"].read_bytes()))
    out = tmp_path / "events.jsonl"
    argv = [
        "detect",
        str(base["root"] / "rec"),
        "--detector",
        str(bad),
        "--keypoints",
        str(base["kp"]),
    ]
    code, err = _cli([*argv, "--out", str(out)], out, capsys)
    _assert_refused(code, err, out, str(bad), needle)
