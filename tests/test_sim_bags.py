"""A small simulated dataset WITH bags, read back through the recordings reader;
determinism for a seed and resumability."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from readtheroom.formats import read_annotations, read_dataset, read_keypoints
from readtheroom.formats.manifest import Dataset
from readtheroom.recordings import open_recording
from readtheroom.records import KP
from readtheroom.sim import SimConfig, simulate
from readtheroom.sim.scenario import plan_dataset

SMALL = SimConfig(days=1, episodes=3, seed=3, max_duration_s=5.0, jobs=2)


@pytest.fixture(scope="module")
def small(tmp_path_factory: pytest.TempPathFactory) -> Dataset:
    out = tmp_path_factory.mktemp("simbags") / "cafe"
    return simulate(out, config=SMALL)


def test_bags_match_keypoints(small: Dataset) -> None:
    assert len(small.episodes) == 3
    checked = 0
    for e in small.episodes:
        bag = small.path(e, "bag")
        assert (bag / "metadata.yaml").is_file()
        kp = read_keypoints(small.path(e, "keypoints"))
        n_frames = round(e.duration_s * 15)
        with open_recording(bag) as rec:
            frames = list(rec.frames())
        assert len(frames) == n_frames
        t = np.array([f.t_s for f in frames])
        assert np.allclose(t, np.arange(n_frames) / 15.0, atol=1e-6)
        assert frames[0].rgb.shape == (360, 640, 3)
        assert any(f.twist is not None and f.twist.linear_x_mps > 0.05 for f in frames)
        assert sum(len(f.audio) for f in frames) >= int(e.duration_s / 0.1) - 2
        assert kp["frame"].max() < n_frames
        # depth at the torso, just below the shoulders, is the person's distance_m
        for row in kp[kp["frame"] % 3 == 0].itertuples():
            d = frames[row.frame].depth_m
            assert d is not None and d.shape == (180, 320)
            sx = (row.left_shoulder_x + row.right_shoulder_x) / 2
            sy = (row.left_shoulder_y + row.right_shoulder_y) / 2
            hx = (row.left_hip_x + row.right_hip_x) / 2
            hy = (row.left_hip_y + row.right_hip_y) / 2
            px, py = sx + 0.3 * (hx - sx), sy + 0.3 * (hy - sy)
            if not (np.isfinite(px) and np.isfinite(py)) or row.distance_m > 6:
                continue
            u, v = int(px / 2), int(py / 2)
            if not (2 <= u < 318 and 2 <= v < 178):
                continue
            patch = d[v - 1 : v + 2, u - 1 : u + 2]
            if abs(float(np.median(patch)) - row.distance_m) < 0.05 * row.distance_m:
                checked += 1
            else:  # another, nearer person or an arm may cover the point
                assert float(np.median(patch)) < row.distance_m
        assert checked > 0
    assert checked > 30


def test_rgb_shows_people(small: Dataset) -> None:
    e = small.episodes[0]
    kp = read_keypoints(small.path(e, "keypoints"))
    main = e.main_person
    assert main is not None
    row = kp[(kp["track_id"] == main.person_id) & (kp["frame"] == 0)].iloc[0]
    with open_recording(small.path(e, "bag")) as rec:
        frame = next(iter(rec.frames()))
    x1, y1, x2, y2 = (int(v) for v in (row.bbox_x1, row.bbox_y1, row.bbox_x2, row.bbox_y2))
    inside = frame.rgb[y1:y2, x1:x2].reshape(-1, 3).astype(float)
    # the person's box differs from the café background rows around it
    assert inside.std(axis=0).mean() > 10
    nose = (int(row.nose_x), int(row.nose_y))
    assert 0 <= nose[0] < 640 and 0 <= nose[1] < 360


def test_determinism(small: Dataset, tmp_path: Path) -> None:
    again = simulate(tmp_path / "again", config=SMALL)
    assert again.to_json()["episodes"] == small.to_json()["episodes"]
    for a, b in zip(small.episodes, again.episodes, strict=True):
        ka = read_keypoints(small.path(a, "keypoints"))
        kb = read_keypoints(again.path(b, "keypoints"))
        pd.testing.assert_frame_equal(ka, kb)
        aa = read_annotations(small.path(a, "annotations"))
        ab = read_annotations(again.path(b, "annotations"))
        pd.testing.assert_frame_equal(aa, ab)
        with open_recording(small.path(a, "bag")) as ra, open_recording(again.path(b, "bag")) as rb:
            fa, fb = next(iter(ra.frames())), next(iter(rb.frames()))
        assert np.array_equal(fa.rgb, fb.rgb)
    other = plan_dataset(SimConfig(days=1, episodes=3, seed=4, max_duration_s=5.0))
    assert [p.people for p in other] != [p.people for p in plan_dataset(SMALL)]


def _mtimes(root: Path) -> dict[str, int]:
    return {str(p.relative_to(root)): p.stat().st_mtime_ns for p in root.rglob("*") if p.is_file()}


def test_resume_rewrites_nothing(tmp_path: Path) -> None:
    cfg = SimConfig(days=1, episodes=3, seed=5, max_duration_s=3.0, keypoints_only=True, jobs=1)
    root = tmp_path / "cafe"
    simulate(root, config=cfg)
    before = _mtimes(root)
    simulate(root, config=cfg)
    assert _mtimes(root) == before
    # an incomplete episode (keypoints missing) is simulated again, the rest stay
    victim = read_dataset(root).episodes[1]
    (root / victim.files["keypoints"]).unlink()
    simulate(root, config=cfg)
    after = _mtimes(root)
    assert (root / victim.files["keypoints"]).is_file()
    changed = {k for k in after if after[k] != before.get(k)}
    assert changed and all(k.startswith(victim.episode_id) for k in changed)


def test_keypoints_only_then_bags(tmp_path: Path) -> None:
    cfg = SimConfig(days=1, episodes=1, seed=6, max_duration_s=2.5, keypoints_only=True, jobs=1)
    root = tmp_path / "cafe"
    ds = simulate(root, config=cfg)
    assert "bag" not in ds.episodes[0].files
    kp_only = read_keypoints(ds.path(ds.episodes[0], "keypoints"))
    full = simulate(
        root,
        config=SimConfig(days=1, episodes=1, seed=6, max_duration_s=2.5, storage="mcap", jobs=1),
    )
    e = full.episodes[0]
    assert "bag" in e.files and any(full.path(e, "bag").glob("*.mcap"))
    pd.testing.assert_frame_equal(kp_only, read_keypoints(full.path(e, "keypoints")))
    with open_recording(full.path(e, "bag")) as rec:
        assert sum(1 for _ in rec.frames()) == round(e.duration_s * 15)
    assert read_dataset(root).episodes[0].files["bag"] == f"{e.episode_id}/bag"
    assert KP["nose"] == 0


def test_cli(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    from readtheroom.cli.main import main

    out = tmp_path / "cli"
    args = ["simulate", "--out", str(out), "--days", "1", "--episodes", "2", "--keypoints-only"]
    assert main([*args, "--jobs", "1"]) == 0
    assert "2 episodes" in capsys.readouterr().out
    assert len(read_dataset(out).episodes) == 2
    assert main(["simulate", "--out", str(out), "--episodes", "0"]) == 2
    err = capsys.readouterr().err
    assert "--episodes" in err and len(err.strip().splitlines()) == 1
