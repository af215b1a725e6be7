"""GazeShiftDetector: the scikit-learn contract, the packed forest, skops persistence."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from sklearn.ensemble import HistGradientBoostingClassifier
from sklearn.utils.estimator_checks import parametrize_with_checks
from threadpoolctl import threadpool_limits

from readtheroom.errors import NotFittedError, StageOneError
from readtheroom.stage1 import FEATURE_VERSION, GazeShiftDetector


def data(n: int = 300, seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    x = rng.normal(size=(n, 21))
    y = (x[:, 0] + 0.5 * x[:, 4] + rng.normal(0, 0.5, n) > 0).astype(int)
    x[rng.random(x.shape) < 0.05] = np.nan  # missing features are part of the design
    return x, y


@parametrize_with_checks([GazeShiftDetector(max_iter=5, max_depth=3, min_samples_leaf=1)])
def test_sklearn_contract(estimator, check) -> None:  # type: ignore[no-untyped-def]
    check(estimator)


def test_defaults_are_the_papers_best() -> None:
    p = GazeShiftDetector().get_params()
    assert (p["learning_rate"], p["max_depth"], p["max_iter"], p["min_samples_leaf"]) == (
        0.1,
        7,
        100,
        8,
    )


def test_packed_forest_matches_sklearn_exactly() -> None:
    x, y = data()
    det = GazeShiftDetector(max_iter=30).fit(x, y)
    with threadpool_limits(1, user_api="openmp"):  # OpenMP threads thrash on a busy machine
        ref = HistGradientBoostingClassifier(
            max_iter=30, max_depth=7, min_samples_leaf=8, early_stopping=False, random_state=0
        ).fit(x, y)
    xt, _ = data(500, seed=1)
    with threadpool_limits(1, user_api="openmp"):
        expected = ref.predict_proba(xt)
    np.testing.assert_array_equal(det.predict_proba(xt), expected)
    np.testing.assert_array_equal(det.score_windows(xt), expected[:, 1])
    # row independence: scoring one row alone gives the same number as in a batch
    assert det.score_windows(xt[3:4])[0] == det.score_windows(xt)[3]


def test_unfitted_use_raises() -> None:
    with pytest.raises(NotFittedError, match="not fitted"):
        GazeShiftDetector().predict_proba(np.zeros((1, 21)))


def test_paper_features_use_the_first_21_columns_only() -> None:
    x, y = data()
    wide = np.column_stack((x, np.random.default_rng(3).normal(size=(len(x), 5))))
    det = GazeShiftDetector(max_iter=10, paper_features=True).fit(wide, y)
    assert det.n_features_in_ == 26 and det.model_.n_features_in_ == 21
    other = wide.copy()
    other[:, 21:] = 0.0  # the direction features do not matter to it
    np.testing.assert_array_equal(det.predict_proba(other), det.predict_proba(wide))
    np.testing.assert_array_equal(det.score_windows(other), det.predict_proba(wide)[:, 1])
    assert "paper's 21 features only" in det.describe()


def test_save_load_roundtrip(tmp_path: Path) -> None:
    x, y = data()
    det = GazeShiftDetector(max_iter=20, fps=15.0, window_s=2.0).fit(x, y)
    path = tmp_path / "m.skops"
    det.save(path, extra={"val_f1": 0.7})
    back = GazeShiftDetector.load(path)
    np.testing.assert_array_equal(back.predict_proba(x), det.predict_proba(x))
    assert back.metadata_["feature_version"] == FEATURE_VERSION == 2
    assert back.metadata_["fps"] == 15.0 and back.metadata_["window_s"] == 2.0
    assert back.metadata_["val_f1"] == 0.7 and "sklearn_version" in back.metadata_
    assert back.get_params() == det.get_params()


def test_other_feature_version_is_refused(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    import readtheroom.stage1.detector as mod

    x, y = data()
    det = GazeShiftDetector(max_iter=5).fit(x, y)
    path = tmp_path / "old.skops"
    monkeypatch.setattr(mod, "FEATURE_VERSION", 0)
    det.save(path)
    monkeypatch.undo()
    with pytest.raises(StageOneError, match=r"old\.skops.*feature version 0.*readtheroom train"):
        GazeShiftDetector.load(path)


def test_bad_model_files(tmp_path: Path) -> None:
    with pytest.raises(StageOneError, match=r"not found.*readtheroom train"):
        GazeShiftDetector.load(tmp_path / "missing.skops")
    junk = tmp_path / "junk.skops"
    junk.write_bytes(b"not a zip")
    with pytest.raises(StageOneError, match=r"junk\.skops.*not a skops"):
        GazeShiftDetector.load(junk)


def test_the_geometric_detector_s_run_imports_no_scikit_learn() -> None:
    # scikit-learn and its scipy.stats cost a run ~3 s of CPU at start-up; only the
    # learned detector (or training) may import it, on first use of its name.
    import subprocess
    import sys

    code = (
        "import sys\n"
        "from readtheroom.cli.main import main\n"
        "import readtheroom.engine.engine as engine, readtheroom.engine.run\n"
        "from readtheroom.decisions import DecisionLayer\n"
        "try:\n"
        "    main(['run', '--help'])\n"
        "except SystemExit:\n"
        "    pass\n"
        "engine.load_detector('geometric'); DecisionLayer()\n"
        "print('sklearn' in sys.modules)\n"
        "import readtheroom.stage1 as s1\n"
        "s1.GazeShiftDetector\n"
        "print('sklearn' in sys.modules)\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.splitlines()[-2:] == ["False", "True"]
