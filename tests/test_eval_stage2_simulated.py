"""Stage II metrics on a simulated run: the simulator's bag and annotations, the
heuristic backend's real calls and H.264 clips, scored against the known truth."""

import json

import av
import pytest

from readtheroom.cli.main import main
from readtheroom.evaluation.rundir import load_run
from readtheroom.formats.annotations import read_annotations

pytestmark = pytest.mark.slow


def test_stage2_metrics_on_simulated_run(tmp_path, capsys):
    ds, run = tmp_path / "ds", tmp_path / "run"
    assert (
        main(["simulate", "--out", str(ds), "--days", "1", "--episodes", "3", "--seed", "5"]) == 0
    )
    # the first episode with an annotated preamble (not every probe meets one)
    for entry in json.loads((ds / "dataset.json").read_text())["episodes"]:
        ep = entry["episode_id"]
        ann = read_annotations(ds / ep / "annotations.csv")
        merged = ann[ann["annotator"] == "merged"]
        if (merged["preamble"] != "none").any():
            break
    # Stage I stand-in with known timing: one event per annotated preamble interval
    events = []
    for _, r in merged[merged["preamble"] != "none"].iterrows():
        kind = "gaze" if r["preamble"] == "gaze-shift" else "proxemic"
        t0 = float(r["t_start_s"])
        events.append(
            {
                "event_id": f"{kind}_{int(r['person_id'])}_{int(t0)}",
                "track_id": int(r["person_id"]),
                "kind": kind,
                "t_start_s": t0,
                "t_end_s": t0 + 2,
                "t_trigger_s": t0 + 2 if kind == "gaze" else t0,
                "score": 1.0,
                "distance_m": None,
                "recording": ep,
            }
        )
    assert events, "the simulated episode has no annotated preamble"
    (run / ep).mkdir(parents=True)
    (run / ep / "events.jsonl").write_text("".join(json.dumps(e) + "\n" for e in events))
    (run / "run.json").write_text(json.dumps({"dataset": str(ds)}))
    args = ["reason", str(run / ep / "events.jsonl"), "--recording", str(ds / ep / "bag")]
    args += ["--keypoints", str(ds / ep / "keypoints.parquet"), "--vlm", "heuristic"]
    assert main([*args, "--strategy", "consistency", "--out", str(run / ep)]) == 0
    capsys.readouterr()

    assert main(["eval", "stage2", str(run)]) == 0
    assert "consistency" in capsys.readouterr().out
    metrics = json.loads((run / "metrics_stage2.json").read_text())
    scored = metrics["events"]
    assert len(scored) == len(events) and {e["source"] for e in scored} == {"auto"}
    total = next(g for g in metrics["groups"] if g["kind"] == "all")
    assert total["calls"] == len(events)
    assert total["action_right"] == sum(e["action_verdict"] == "right" for e in scored)

    # the reference decision, looked up independently: the merged decision of the last
    # interval the clip reaches into
    items = {it.key: it for it in load_run(run).items}
    for e in scored:
        it = items[e["key"]]
        _, t1 = it.clip_window_s()
        rows = merged[(merged["person_id"] == it.event["track_id"]) & (merged["t_start_s"] < t1)]
        assert e["truth_action"] == rows.sort_values("t_start_s")["decision"].iloc[-1]
        assert (e["action_verdict"] == "right") == (e["action"] == e["truth_action"])
        with av.open(str(run / it.clip)) as f:
            assert f.streams.video[0].codec_context.name == "h264"
    page = (run / "report.html").read_text()
    assert page.count("data:video/mp4;base64,") == len(events)
