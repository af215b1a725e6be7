"""A small run directory with known truth, built in tmp_path (used by the review, Stage II
and annotations tests). Real parts: H.264 clips written with PyAV, a real dataset.json and
annotations.csv in the documented schema."""

from __future__ import annotations

import json
from pathlib import Path

import av
import numpy as np
import pandas as pd

from readtheroom.formats.annotations import write_annotations
from readtheroom.formats.manifest import Dataset, EpisodeEntry, PersonEntry

_ENCODED: dict[tuple, bytes] = {}


def write_clip(path: Path, n_frames: int = 30, fps: int = 15, size=(320, 180)) -> None:
    """A real H.264 mp4 (encoded once per parameter set, then copied: keeps tests fast)."""
    path.parent.mkdir(parents=True, exist_ok=True)
    key = (n_frames, fps, size)
    if key not in _ENCODED:
        tmp = path.with_name(f".{path.name}.enc.mp4")
        _encode(tmp, n_frames, fps, size)
        _ENCODED[key] = tmp.read_bytes()
        tmp.unlink()
    path.write_bytes(_ENCODED[key])


def _encode(path: Path, n_frames: int, fps: int, size: tuple[int, int]) -> None:
    w, h = size
    with av.open(str(path), "w", options={"movflags": "+faststart"}) as out:
        stream = out.add_stream("libx264", rate=fps)
        stream.width, stream.height, stream.pix_fmt = w, h, "yuv420p"
        for i in range(n_frames):
            img = np.full((h, w, 3), (60, 70, 80), np.uint8)
            img[h * 2 // 3 :] = (120, 100, 80)  # a table
            x = 100 + 2 * i  # a person walking right, boxed in blue (a gaze event)
            img[50:150, x : x + 40] = (200, 170, 150)
            img[40:54, x + 12 : x + 28] = (230, 200, 180)
            img[36:156, x - 4 : x - 2] = img[36:156, x + 42 : x + 44] = (30, 90, 230)
            img[36:38, x - 4 : x + 44] = img[154:156, x - 4 : x + 44] = (30, 90, 230)
            frame = av.VideoFrame.from_ndarray(img, format="rgb24")
            for packet in stream.encode(frame):
                out.mux(packet)
        for packet in stream.encode():
            out.mux(packet)


def _interval_rows(ep, pid, annotator, labels):
    return [
        {
            "episode_id": ep,
            "person_id": pid,
            "annotator": annotator,
            "t_start_s": 2.0 * i,
            "t_end_s": 2.0 * i + 2.0,
            "preamble": pre,
            "cue": cue,
            "signal": sig,
            "decision": dec,
        }
        for i, (pre, cue, sig, dec) in enumerate(labels)
    ]


# Episode ep1, person 1 (interact): gaze shift in [2,4), wave in [4,6) -> request, approach.
EP1_P1 = [
    ("none", "none", "none", "probe"),
    ("gaze-shift", "none", "none", "probe"),
    ("none", "wave", "request", "approach"),
    ("none", "none", "none", "approach"),
    ("none", "none", "none", "approach"),
]
# Episode ep2, person 3 (donot): proxemic entry at 4 s, look-away in [6,8) -> reject, leave.
EP2_P3 = [
    ("none", "none", "none", "probe"),
    ("none", "none", "none", "probe"),
    ("proxemic-entry", "none", "none", "probe"),
    ("none", "look-away", "reject", "leave"),
    ("none", "none", "none", "leave"),
]


def _call(eid, strategy, intent, action, synthesis, deferred=False, analyses=None):
    k = analyses or [f"{synthesis} (sample {i})" for i in range(5)]
    return {
        "event_id": eid,
        "strategy": strategy,
        "clip": f"clips/{eid}.mp4",
        "analyses": k,
        "analysis_intents": [intent] * len(k),
        "synthesis": synthesis,
        "contradictions": "Sample 2 says the person glanced twice; the others once.",
        "intent": intent,
        "uncertainty": 0.6 if deferred else 0.1,
        "action": action,
        "justification": f"Because the person seems {intent.lower()}.",
        "deferred": deferred,
        "timings_s": {"analysis": 1.0, "action": 0.2},
        "calls": [{"purpose": "analysis", "latency_s": 1.0}],
        "p_interact": 0.8 if intent == "Interact" else 0.2,
    }


def _event(eid, tid, kind, t0, t1, ttrig, rec):
    return {
        "event_id": eid,
        "track_id": tid,
        "kind": kind,
        "t_start_s": t0,
        "t_end_s": t1,
        "t_trigger_s": ttrig,
        "score": 0.9 if kind == "gaze" else 1.0,
        "distance_m": 1.1,
        "recording": rec,
    }


def build_run(tmp: Path, strategy: str = "self-consistency", with_clips: bool = True) -> Path:
    """Dataset with 2 episodes and a run over it; returns RUN_DIR.

    Truth of the 4 calls (see the Stage II tests for the expected figures):
    - ep1/g1 gaze window [2,4) -> clip [0,6), clip end 6 -> decision approach.
      Says Interact + approach + "looks at the robot and waves": log right, action right,
      invented 0.
    - ep1/g2 gaze window [0,2) -> clip [-2,4), end 4 -> decision probe; later approach.
      Says Interact + approach + "waves and leans in": log right (no signal in window,
      latent interact), action ambiguous (early), invented: wave and posture change (2).
    - ep2/p1 proxemic at 4 -> clip [4,6), end 6 -> decision probe (no signal yet).
      Says Inconclusive + probe, deferred: log right, action right, deferred appropriate.
    - ep2/p2 proxemic at 6 -> clip [6,8), end 8 -> decision leave; reject in window.
      Says Interact + approach + "looks away": log wrong, action wrong, invented 0.
    Whole run: gaze log 2/2, action 1/2 (+1 ambiguous), invented 2; proxemic log 1/2,
    action 1/2, invented 0, deferred 1 (appropriate 1).
    """
    ds = tmp / "dataset"
    run = tmp / "run"
    eps = []
    for ep, pid, intent, labels in (("ep1", 1, "interact", EP1_P1), ("ep2", 3, "donot", EP2_P3)):
        rows = _interval_rows(ep, pid, "merged", labels)
        write_annotations(ds / ep / "annotations.csv", pd.DataFrame(rows))
        eps.append(
            EpisodeEntry(
                episode_id=ep,
                day=1,
                split="test",
                duration_s=10.0,
                files={"annotations": f"{ep}/annotations.csv"},
                people=(PersonEntry(pid, intent),),
            )
        )
    Dataset(root=ds, episodes=tuple(eps)).write()
    plan = {
        "ep1": [
            (
                _event("g1", 1, "gaze", 2.0, 4.0, 4.0, "ep1"),
                _call(
                    "g1",
                    strategy,
                    "Interact",
                    "approach",
                    "The person looks at the robot and waves.",
                ),
            ),
            (
                _event("g2", 1, "gaze", 0.0, 2.0, 2.0, "ep1"),
                _call("g2", strategy, "Interact", "approach", "The person waves and leans in."),
            ),
        ],
        "ep2": [
            (
                _event("p1", 3, "proxemic", 4.0, 4.0, 4.0, "ep2"),
                _call(
                    "p1",
                    strategy,
                    "Inconclusive",
                    "probe",
                    "The person sits still; no clear signal yet.",
                    True,
                ),
            ),
            (
                _event("p2", 3, "proxemic", 6.0, 6.0, 6.0, "ep2"),
                _call(
                    "p2", strategy, "Interact", "approach", "The person looks away from the robot."
                ),
            ),
        ],
    }
    for ep, pairs in plan.items():
        folder = run / ep
        folder.mkdir(parents=True)
        with (folder / "events.jsonl").open("w") as fh:
            for ev, _ in pairs:
                fh.write(json.dumps(ev) + "\n")
        with (folder / "calls.jsonl").open("w") as fh:
            for _, call in pairs:
                fh.write(json.dumps(call) + "\n")
        with (folder / "decisions.jsonl").open("w") as fh:
            for ev, call in pairs:
                row = {"t_s": ev["t_trigger_s"], "track_id": ev["track_id"]}
                row |= {"action": call["action"], "why": "vlm", "event_id": ev["event_id"]}
                fh.write(json.dumps(row) + "\n")
        if with_clips:
            for ev, _ in pairs:
                write_clip(folder / "clips" / f"{ev['event_id']}.mp4")
    (run / "run.json").write_text(json.dumps({"dataset": str(ds), "strategy": strategy}))
    (run / "summary.json").write_text(json.dumps({"events": 4}))
    return run


def test_fixture_clip_is_h264(tmp_path):
    write_clip(tmp_path / "c.mp4")
    with av.open(str(tmp_path / "c.mp4")) as f:
        s = f.streams.video[0]
        assert s.codec_context.name == "h264"
        assert sum(1 for _ in f.decode(s)) == 30
