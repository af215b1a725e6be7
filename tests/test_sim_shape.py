"""The default simulated dataset has the paper's shape (keypoints-only, for speed)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from readtheroom.evaluation.agreement import decision_timing_kappa
from readtheroom.formats import read_annotations, read_dataset, read_keypoints
from readtheroom.formats.keypoints import keypoint_arrays
from readtheroom.formats.manifest import Dataset
from readtheroom.formats.merge import decision_timing
from readtheroom.records import COCO17, KP
from readtheroom.sim import simulate


@pytest.fixture(scope="module")
def dataset(tmp_path_factory: pytest.TempPathFactory) -> Dataset:
    out = tmp_path_factory.mktemp("sim") / "cafe"
    simulate(out, keypoints_only=True, jobs=2)
    return read_dataset(out)


@pytest.fixture(scope="module")
def tables(dataset: Dataset) -> tuple[pd.DataFrame, pd.DataFrame]:
    known = [e.episode_id for e in dataset.episodes]
    kps, anns = [], []
    for e in dataset.episodes:
        kp = read_keypoints(dataset.path(e, "keypoints"))
        kp["episode_id"] = e.episode_id
        kps.append(kp)
        anns.append(read_annotations(dataset.path(e, "annotations"), known_episodes=known))
    return pd.concat(kps, ignore_index=True), pd.concat(anns, ignore_index=True)


def test_days_and_splits(dataset: Dataset) -> None:
    assert len(dataset.episodes) == 106
    assert len(dataset.split("train")) == 76
    assert len(dataset.split("test")) == 30
    assert {e.day for e in dataset.split("train")} == {2, 3, 4}
    assert {e.day for e in dataset.split("test")} == {1, 5}
    assert len({e.episode_id for e in dataset.episodes}) == 106
    assert dataset.meta["simulator"]["seed"] == 0


def test_durations_groups_disposals(dataset: Dataset) -> None:
    d = np.array([e.duration_s for e in dataset.episodes])
    assert d.min() >= 2.0 and d.max() <= 31.0
    assert 12.0 <= d.mean() <= 14.5
    assert d.max() - d.min() > 20.0
    singles = [e for e in dataset.episodes if not e.group]
    assert 38 <= len(singles) <= 48
    for e in dataset.episodes:
        inter = [p for p in e.people if p.interactant]
        assert len(inter) == (1 if not e.group else len(inter))
        assert (len(inter) == 1) != e.group
        assert 1 <= len(inter) <= 3
        assert sum(p.role == "main" for p in e.people) == 1
        assert e.disposal == any(p.disposed for p in e.people)
    frac = np.mean([e.disposal for e in dataset.episodes])
    assert 0.33 <= frac <= 0.47
    assert 0.2 < np.mean([e.seated for e in dataset.episodes]) < 0.9


def test_interactants_and_bystanders(dataset: Dataset) -> None:
    test_inter = sum(p.interactant for e in dataset.split("test") for p in e.people)
    assert 45 <= test_inter <= 62  # the paper: 53 in 30 test episodes
    bystanders = [p for e in dataset.episodes for p in e.people if p.role == "bystander"]
    assert bystanders and not any(p.interactant for p in bystanders)
    intents = {p.intent for e in dataset.episodes for p in e.people}
    assert intents == {"interact", "donot", "unaware"}


def test_keypoint_files(dataset: Dataset, tables: tuple[pd.DataFrame, pd.DataFrame]) -> None:
    kp, _ = tables
    e = dataset.episodes[0]
    one = read_keypoints(dataset.path(e, "keypoints"))
    assert one.attrs["fps"] == 15.0 and one.attrs["source"] == "simulator"
    assert (one.attrs["width_px"], one.attrs["height_px"]) == (640, 360)
    assert np.allclose(kp["t_s"], kp["frame"] / 15.0)
    for ep in dataset.episodes[:10]:
        ids = set(kp.loc[kp["episode_id"] == ep.episode_id, "track_id"])
        assert ids <= {p.person_id for p in ep.people}
        assert ep.main_person is not None and ep.main_person.person_id in ids
        n_frames = round(ep.duration_s * 15)
        assert kp.loc[kp["episode_id"] == ep.episode_id, "frame"].max() < n_frames
    xy, conf = keypoint_arrays(kp)
    assert ((conf == 0) == np.isnan(xy[..., 0])).all()
    # bystanders beyond 4 m show up in the keypoints, some of them far away
    by = {
        (e.episode_id, p.person_id)
        for e in dataset.episodes
        for p in e.people
        if p.role == "bystander"
    }
    key = list(zip(kp["episode_id"], kp["track_id"], strict=True))
    far = kp.loc[[k in by for k in key], "distance_m"]
    assert (far > 4.0).mean() > 0.3


def test_ear_noise_exceeds_eye_noise(tables: tuple[pd.DataFrame, pd.DataFrame]) -> None:
    kp, _ = tables
    kp = kp.sort_values(["episode_id", "track_id", "frame"])
    xy, conf = keypoint_arrays(kp)
    same = (
        (kp["episode_id"].to_numpy()[1:] == kp["episode_id"].to_numpy()[:-1])
        & (kp["track_id"].to_numpy()[1:] == kp["track_id"].to_numpy()[:-1])
        & (np.diff(kp["frame"].to_numpy()) == 1)
    )
    # frame-to-frame motion relative to the nose, which removes the robot's ego-motion
    rel = xy - xy[:, [KP["nose"]]]
    step = np.linalg.norm(np.diff(rel, axis=0), axis=-1)[same]
    eye = np.nanmedian(step[:, [KP["left_eye"], KP["right_eye"]]])
    ear = np.nanmedian(step[:, [KP["left_ear"], KP["right_ear"]]])
    assert ear > 1.2 * eye
    # spurious jumps: the ears' tail is far heavier than the eyes'
    ear_tail = np.nanpercentile(step[:, [KP["left_ear"], KP["right_ear"]]], 99.5)
    eye_tail = np.nanpercentile(step[:, [KP["left_eye"], KP["right_eye"]]], 99.5)
    assert ear_tail > 2.0 * eye_tail
    ears = conf[:, [KP["left_ear"], KP["right_ear"]]]
    eyes = conf[:, [KP["left_eye"], KP["right_eye"]]]
    assert (ears == 0).mean() > 2 * (eyes == 0).mean()
    assert 0.005 < (ears == 0).mean() < 0.4
    assert len(COCO17) == xy.shape[1]


def _gaze_distances(tables: tuple[pd.DataFrame, pd.DataFrame]) -> np.ndarray:
    kp, ann = tables
    m = ann[(ann["annotator"] == "merged") & (ann["preamble"] == "gaze-shift")]
    kp_by = {k: g for k, g in kp.groupby(["episode_id", "track_id"])}
    out = []
    for r in m.itertuples():
        g = kp_by[(r.episode_id, r.person_id)]
        inside = g[(g["t_s"] >= r.t_start_s) & (g["t_s"] < r.t_end_s)]
        out.append(float(inside["distance_m"].mean()))
    return np.array(out)


def test_gaze_shift_distances(tables: tuple[pd.DataFrame, pd.DataFrame]) -> None:
    d = _gaze_distances(tables)
    d = d[np.isfinite(d)]
    assert len(d) > 80
    assert 1.0 <= np.median(d) <= 1.6
    assert 0.25 <= d.std() <= 0.75
    assert (d <= 3.0).mean() >= 0.95
    assert d.max() < 5.0
    # roughly bell-shaped: the bin around the mode holds more than the tails
    hist, _ = np.histogram(d, bins=[0, 0.75, 1.75, 2.75, 5.0])
    assert hist[1] > hist[0] and hist[1] > hist[2] > hist[3]


def test_annotations(dataset: Dataset, tables: tuple[pd.DataFrame, pd.DataFrame]) -> None:
    _, ann = tables
    assert set(ann["annotator"]) == {"a", "b", "merged"}
    assert np.allclose((ann["t_start_s"] % 2.0), 0.0)
    assert ((ann["t_end_s"] - ann["t_start_s"]) <= 2.0 + 1e-6).all()
    kappa = decision_timing_kappa(ann)
    assert 0.6 <= kappa <= 0.95
    intents = {(e.episode_id, p.person_id): p.intent for e in dataset.episodes for p in e.people}
    interactants = {
        (e.episode_id, p.person_id) for e in dataset.episodes for p in e.people if p.interactant
    }
    n_disagree = 0
    for (ep, pid), rows in ann.groupby(["episode_id", "person_id"]):
        assert (ep, pid) in interactants
        ta = decision_timing(rows[rows["annotator"] == "a"])
        tb = decision_timing(rows[rows["annotator"] == "b"])
        tm = decision_timing(rows[rows["annotator"] == "merged"])
        assert tm == min(ta, tb)
        n_disagree += ta != tb
        merged = rows[rows["annotator"] == "merged"].sort_values("t_start_s")
        decided = (merged["decision"] != "probe").to_numpy()
        assert (np.diff(decided.astype(int)) >= 0).all()  # probe, then the decision
        if intents[(ep, pid)] == "unaware":
            assert not (merged["preamble"] == "gaze-shift").any()
            assert set(merged["decision"]) <= {"probe", "leave"}
        if intents[(ep, pid)] == "interact":
            assert set(merged["decision"]) <= {"probe", "approach"}
    assert n_disagree > 10
    assert (ann["preamble"] == "proxemic-entry").any()
    assert {"wave", "posture-change", "look-away", "continue-activity"} <= set(ann["cue"])
    assert {"request", "reject", "ignoring", "unaware"} <= set(ann["signal"])


def test_manifest_round_trip(dataset: Dataset) -> None:
    again = read_dataset(Path(dataset.root) / "dataset.json")
    assert again.episodes == dataset.episodes
    for e in dataset.episodes:
        assert set(e.files) == {"keypoints", "annotations"}
        assert dataset.path(e, "keypoints").is_file()
        assert dataset.path(e, "annotations").is_file()
