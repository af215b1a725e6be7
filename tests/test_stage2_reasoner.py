"""The heuristic backend, the strategies end to end, prompts, results and the CLI."""

from __future__ import annotations

import json
from pathlib import Path

import av
import numpy as np
import pandas as pd
import pytest

from readtheroom.cli.main import main
from readtheroom.errors import ConfigError
from readtheroom.formats.keypoints import write_keypoints
from readtheroom.records import Action, Clip, Intent, TriggerKind
from readtheroom.stage2 import (
    STRATEGIES,
    ClipContext,
    Reasoner,
    ResponseCache,
    create_backend,
    load_prompt_set,
    result_from_dict,
    result_to_dict,
)
from readtheroom.stage2.parsing import parse_evidence
from readtheroom.stage2.testing.tracks import synthetic_event, synthetic_frames, synthetic_track
from videos import encode_clip

FPS = 15.0


def fake_clip(event_id: str = "ev1", kind: TriggerKind = TriggerKind.GAZE) -> Clip:
    # The heuristic reads the keypoints, not the pixels: no file needed.
    no_file = "0" * 64  # media_sha256 and frames_sha256 of a clip that is not there
    return Clip(event_id, "/nonexistent.mp4", kind, 0.0, 6.0, FPS, no_file, no_file)


def ctx(behaviour: str, **kw: object) -> ClipContext:
    event = synthetic_event()
    return ClipContext(event, synthetic_track(behaviour, **kw), FPS, (), 0.0, 6.0)  # type: ignore[arg-type]


def test_prompt_sets(tmp_path: Path) -> None:
    paper = load_prompt_set("paper")
    gaze = paper.analysis(TriggerKind.GAZE)
    assert "blue bounding box" in gaze and "Evidence: [mm:ss]" in gaze and "$" not in gaze
    assert "orange bounding box" in paper.analysis(TriggerKind.PROXEMIC)
    crit = paper.critique(
        TriggerKind.PROXEMIC, ["a", "b", "c"], "contradictions: []", duration_s=2.0, fps=15.0
    )
    assert "Video duration: 2.0 seconds. The video is 15 fps." in crit
    assert "[Analysis 3/3]:c" in crit and "orange" in crit and "$" not in crit
    assert "Decision:" in paper.action("Overall intention: Interact")
    assert "Overall intention" in load_prompt_set("explicit").analysis(TriggerKind.GAZE)
    (tmp_path / "action.txt").write_text("MY ACTION PROMPT $log_text")
    mine = load_prompt_set(tmp_path)
    assert (
        mine.action("LOG").startswith("MY ACTION PROMPT LOG")
        and mine.analysis(TriggerKind.GAZE) == gaze
    )
    with pytest.raises(ConfigError, match="neither a built-in set"):
        load_prompt_set("nope")


async def test_heuristic_is_deterministic_and_varies_across_samples() -> None:
    backend = create_backend("heuristic")
    c = ctx("glance")
    a = await Reasoner(backend, k=5, seed=3).reason(fake_clip(), c)
    b = await Reasoner(backend, k=5, seed=3).reason(fake_clip(), c)
    other = await Reasoner(backend, k=5, seed=4).reason(fake_clip(), c)
    assert a.analyses == b.analyses and a.action is b.action
    assert a.analyses != other.analyses
    assert len(set(a.analyses)) > 1  # samples differ, like a VLM at temperature 0.7
    for text in a.analyses:
        assert text.startswith("Answer: ") and "Overall intention:" in text
        assert all(0 <= e.t_s <= 6 for e in parse_evidence(text))


@pytest.mark.parametrize(
    ("behaviour", "action", "intent"),
    [("wave", Action.APPROACH, Intent.INTERACT), ("away", Action.LEAVE, Intent.NO_INTENT)],
)
@pytest.mark.parametrize("strategy", ["consistency", "critique", "single"])
async def test_strategies_end_to_end(
    strategy: str, behaviour: str, action: Action, intent: Intent
) -> None:
    kw = {"distance_m": (1.5, 3.0)} if behaviour == "away" else {}
    result = await Reasoner(create_backend("heuristic"), strategy=strategy).reason(
        fake_clip(), ctx(behaviour, **kw)
    )
    assert result.strategy == strategy
    assert result.action is action and result.intent is intent and not result.deferred
    assert len(result.analyses) == (1 if strategy == "single" else 5)
    purposes = [c.purpose for c in result.calls]
    expected = {
        "consistency": {"analysis", "synthesis", "action"},
        "critique": {"analysis", "contradictions", "critique", "action"},
        "single": {"analysis", "action"},
    }
    assert set(purposes) == expected[strategy]
    assert result.justification and result.timings_s["total"] >= result.timings_s["analyses"]
    assert result.p_interact is not None and (result.p_interact > 0.5) == (
        intent is Intent.INTERACT
    )


async def test_consistency_defers_when_u_sc_exceeds_eta() -> None:
    # borderline cues and a wide spread: the samples disagree
    backend = create_backend("heuristic", noise=3.0)
    c = ctx("glance")
    loose = await Reasoner(backend, k=5, eta=1.0, seed=1).reason(fake_clip(), c)
    strict = await Reasoner(backend, k=5, eta=0.0, seed=1).reason(fake_clip(), c)
    assert loose.uncertainty == strict.uncertainty > 0.0
    assert strict.deferred and strict.action is Action.PROBE and "u_SC" in strict.justification
    assert "action" not in [x.purpose for x in strict.calls]
    assert not loose.deferred and "action" in [x.purpose for x in loose.calls]


async def test_critique_defers_on_unresolved_or_inconclusive() -> None:
    # no cues at all: the verifier cannot settle anything
    empty = ClipContext(synthetic_event(), synthetic_track("facing").iloc[:0], FPS, (), 0.0, 6.0)
    result = await Reasoner(create_backend("heuristic"), strategy="critique").reason(
        fake_clip(), empty
    )
    assert result.deferred and result.action is Action.PROBE
    assert result.intent is Intent.INCONCLUSIVE and result.uncertainty == 1.0
    assert "Inconclusive" in result.justification


async def test_result_round_trip_and_heuristic_cache(tmp_path: Path) -> None:
    cache = ResponseCache(tmp_path / "c.sqlite")
    r = await Reasoner(create_backend("heuristic"), strategy="critique", cache=cache).reason(
        fake_clip(), ctx("wave")
    )
    d = json.loads(json.dumps(result_to_dict(r)))
    assert result_from_dict(d) == r
    again = await Reasoner(create_backend("heuristic"), strategy="critique", cache=cache).reason(
        fake_clip(), ctx("wave")
    )
    assert all(c.cached for c in again.calls) and again.action is r.action
    assert STRATEGIES.names() == ["consistency", "critique", "single"]


async def test_replay_answers_a_clip_of_the_same_pictures_in_other_bytes(tmp_path: Path) -> None:
    # The cache keys a clip by what it shows: a clip whose file differs (here its
    # container metadata; in the flaky reason test, x264's choices) hits the answers.
    event = synthetic_event()
    frames = synthetic_frames(30, size=(240, 320))
    first = encode_clip(tmp_path / "a.mp4", frames, event, fps=FPS)
    again = encode_clip(tmp_path / "b.mp4", frames, event, fps=FPS, metadata={"comment": "x"})
    assert first.media_sha256 != again.media_sha256
    cache = ResponseCache(tmp_path / "c.sqlite")
    asked = await Reasoner(create_backend("heuristic"), cache=cache).reason(first, ctx("wave"))
    replay = create_backend("replay", cache=cache)
    replayed = await Reasoner(replay).reason(again, ctx("wave"))
    assert replayed.calls and all(c.cached for c in replayed.calls)
    assert [c.text for c in replayed.calls] == [c.text for c in asked.calls]
    assert replayed.action is asked.action is Action.APPROACH


def write_video(path: Path, n: int, size: tuple[int, int] = (240, 320)) -> None:
    with av.open(str(path), "w") as out:
        s = out.add_stream("libx264", rate=15)
        s.width, s.height, s.pix_fmt = size[1], size[0], "yuv420p"
        for i in range(n):
            img = np.full((*size, 3), 100 + i % 50, np.uint8)
            out.mux(s.encode(av.VideoFrame.from_ndarray(img, format="rgb24")))
        out.mux(s.encode(None))


def test_cli_reason_writes_clips_and_calls_and_resumes(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    video = tmp_path / "rec.mp4"
    write_video(video, 120)
    kp = pd.concat(
        [
            synthetic_track("wave", n_frames=120, x_px=120.0),
            # turned away and walking off: a plain no (turned away alone, standing
            # still, is not enough for the heuristic to leave: it probes)
            synthetic_track("away", n_frames=120, track_id=2, x_px=220.0, distance_m=(1.2, 3.6)),
        ]
    )
    write_keypoints(tmp_path / "kp.parquet", kp, {"fps": FPS})
    events = [
        synthetic_event(TriggerKind.GAZE, event_id="g1", track_id=1, t_start_s=2.0, t_end_s=4.0),
        synthetic_event(
            TriggerKind.PROXEMIC, event_id="p2", track_id=2, t_start_s=3.0, t_end_s=5.0
        ),
        synthetic_event(
            TriggerKind.GAZE, event_id="late", track_id=1, t_start_s=60.0, t_end_s=62.0
        ),
    ]
    (tmp_path / "events.jsonl").write_text("".join(json.dumps(e.to_dict()) + "\n" for e in events))
    out = tmp_path / "out"
    args = [
        "reason",
        str(tmp_path / "events.jsonl"),
        "--recording",
        str(video),
        "--keypoints",
        str(tmp_path / "kp.parquet"),
        "--vlm",
        "heuristic",
        "--strategy",
        "consistency",
        "--out",
        str(out),
        "--blur-bystanders",
    ]
    assert main(args) == 1  # the event past the recording's end is reported, the others done
    printed = capsys.readouterr().out
    assert "reasoned 2 event(s)" in printed and "failed late" in printed
    rows = [json.loads(line) for line in (out / "calls.jsonl").read_text().splitlines()]
    assert [r["event"]["event_id"] for r in rows] == ["g1", "p2"]
    assert rows[0]["action"] == "approach" and rows[1]["action"] == "leave"
    assert len(rows[0]["analyses"]) == 5 and rows[0]["timings_s"]["total"] > 0
    assert (out / "clips" / "g1.mp4").is_file() and rows[0]["clip"].endswith("g1.mp4")
    with av.open(rows[0]["clip"]) as f:
        assert f.streams.video[0].frames == 90 or f.duration  # 6 s at 15 fps
    assert main([*args[:-1]]) == 1
    assert "skipped 2 already done" in capsys.readouterr().out
    # replay from the cache reproduces the rows without the backend
    replay = [
        *args[:8],
        "--vlm",
        "replay",
        *args[10:12],
        "--out",
        str(tmp_path / "out2"),
        "--cache",
        str(out / "cache.sqlite"),
        "--blur-bystanders",
    ]
    assert main(replay) == 1
    rows2 = [
        json.loads(line) for line in (tmp_path / "out2" / "calls.jsonl").read_text().splitlines()
    ]
    assert [r["action"] for r in rows2] == [r["action"] for r in rows]


def test_cli_bad_input_is_one_line(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    (tmp_path / "e.jsonl").write_text('{"event_id": 1}\n')
    code = main(
        [
            "reason",
            str(tmp_path / "e.jsonl"),
            "--recording",
            str(tmp_path / "x.mp4"),
            "--keypoints",
            str(tmp_path / "k.parquet"),
            "--out",
            str(tmp_path / "o"),
        ]
    )
    err = capsys.readouterr().err
    assert code == 2 and "e.jsonl:1" in err and len(err.strip().splitlines()) == 1


def test_clip_context_window_and_for_event() -> None:
    event = synthetic_event(TriggerKind.GAZE, t_start_s=5.0, t_end_s=7.0)
    assert (ClipContext(event).t_start_s, ClipContext(event).t_end_s) == (3.0, 9.0)
    kp = pd.concat(
        [synthetic_track("facing", n_frames=200), synthetic_track("away", n_frames=200, track_id=2)]
    )
    c = ClipContext.for_event(event, kp, FPS)
    assert set(c.focal_track["track_id"]) == {1}
    assert c.focal_track["t_s"].min() >= 3.0 and c.focal_track["t_s"].max() < 9.0
    assert len(c.focal_track) == 90
