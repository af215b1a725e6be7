"""The streaming engine and `readtheroom run` on simulated bags."""

from __future__ import annotations

import asyncio
import dataclasses
import json
import threading
from pathlib import Path

import numpy as np
import pytest

from batch_reference import run_batch
from readtheroom.atomic import read_jsonl
from readtheroom.cli.main import main
from readtheroom.engine import Engine, EngineConfig, FrameRing
from readtheroom.engine.run import run_many, run_recording
from readtheroom.formats import read_dataset, read_keypoints
from readtheroom.records import Action, Frame, Intent, ReasoningResult


def _episodes(root: Path):
    ds = read_dataset(root)
    return ds, [e for e in ds.episodes if "bag" in e.files]


def _config(model: Path, ds, ep) -> EngineConfig:
    return EngineConfig(
        model_path=model,
        keypoints_path=ds.path(ep, "keypoints"),
        vlm="heuristic",
        strategy="consistency",
        recording=ep.episode_id,
    )


def test_streaming_engine_equals_batch(sim_bags, sim_model, tmp_path):
    ds, episodes = _episodes(sim_bags)
    streamed, batched = set(), set()
    for ep in episodes:
        cfg = _config(sim_model, ds, ep)
        run_recording(ds.path(ep, "bag"), cfg, tmp_path / "stream" / ep.episode_id)
        rows = read_jsonl(tmp_path / "stream" / ep.episode_id / "decisions.jsonl")
        streamed |= {
            (r["event_id"], r["track_id"], r["action"], round(r["t_s"], 3))
            for r in rows
            if r["event_id"]
        }
        kp = read_keypoints(ds.path(ep, "keypoints"))
        for o in run_batch(ds.path(ep, "bag"), kp, cfg, tmp_path / "batch" / ep.episode_id):
            d = o.decision
            batched.add((d.event_id, d.track_id, d.action.value, round(d.t_s, 3)))
    assert streamed, "the simulated episodes should trigger at least one Stage II decision"
    assert streamed == batched


class _BlockedReasoner:
    """A VLM that does not answer until the test says so."""

    def __init__(self) -> None:
        self.release = threading.Event()
        self.asked = threading.Event()

    async def reason(self, clip, ctx) -> ReasoningResult:
        self.asked.set()
        await asyncio.to_thread(self.release.wait, 60)
        return ReasoningResult(
            event_id=ctx.event.event_id,
            strategy="blocked",
            analyses=(),
            analysis_intents=(),
            synthesis="",
            contradictions="",
            intent=Intent.INTERACT,
            uncertainty=0.0,
            action=Action.APPROACH,
            justification="released",
            deferred=False,
        )


def test_slow_vlm_does_not_hold_the_frame_loop(sim_bags, sim_model):
    from readtheroom.recordings import open_recording

    ds, episodes = _episodes(sim_bags)
    reasoner = _BlockedReasoner()
    for ep in episodes:
        cfg = _config(sim_model, ds, ep)
        with open_recording(ds.path(ep, "bag")) as rec:
            engine = Engine(cfg, rec.fps, reasoner=reasoner)
            n = 0
            for frame in rec.frames():
                ready = engine.process_frame(frame)
                # while the VLM is blocked, only the default Probe decisions come out
                assert all(d.event_id is None and d.action is Action.PROBE for d in ready)
                n += 1
            in_flight = engine.busy
            assert n == rec.frame_count or rec.frame_count is None
        if in_flight:
            # every frame went through while the VLM had not answered (it is blocked)
            engine._launch_due(float("inf"))  # clips still waiting for padding past the end
            assert reasoner.asked.wait(30), "Stage II was never asked"
            assert not any(d.event_id for d in engine.decisions)
            reasoner.release.set()
            late = engine.close(timeout_s=30)
            assert late and all(d.action is Action.APPROACH and "released" in d.why for d in late)
            return
        engine.close()
    pytest.fail("no episode triggered Stage II")


def test_live_history_stays_bounded(sim_bags, sim_model):
    """A live node keeps the last ``history`` events, outcomes, decisions and frame times;
    a recording's run keeps them all (its report needs them)."""
    from readtheroom.recordings import open_recording

    ds, episodes = _episodes(sim_bags)
    ep = episodes[0]
    engines = {}
    for keep in (None, 2):
        cfg = dataclasses.replace(_config(sim_model, ds, ep), history=keep)
        with open_recording(ds.path(ep, "bag")) as rec:
            engine = Engine(cfg, rec.fps)
            for frame in rec.frames():
                engine.process_frame(frame)
            engine.close(timeout_s=60)
        engines[keep] = engine
    full, kept = engines[None], engines[2]
    assert len(full.frame_times_s) > 2 and len(kept.frame_times_s) == 2

    def what(decisions):  # latency differs run to run
        return [(d.t_s, d.track_id, d.action, d.event_id) for d in decisions]

    assert len(full.decisions) > 2 and what(kept.decisions) == what(full.decisions)[-2:]


def test_ring_stays_bounded():
    ring = FrameRing(horizon_s=2.0, fps=15.0)
    rgb = np.zeros((4, 4, 3), np.uint8)
    for i in range(1000):
        ring.push(Frame(index=i, t_s=i / 15.0, rgb=rgb))
    assert len(ring) <= 2 * 15 + 2
    window = ring.window(999 / 15.0 - 1.0, 999 / 15.0)
    assert [f.index for f in window] == list(range(984, 999))  # [start, end)


def test_the_ring_keeps_frames_as_i420_at_half_the_bytes():
    from readtheroom.engine.ring import PackedFrame, pack, unpack

    rng = np.random.default_rng(0)
    # smooth colour (what a camera sees), so 4:2:0 loses next to nothing
    y, x = np.mgrid[0:540, 0:960]
    rgb = np.stack([x * 255 // 959, y * 255 // 539, (x + y) * 255 // 1498], axis=-1)
    rgb = (rgb + rng.integers(-3, 4, rgb.shape)).clip(0, 255).astype(np.uint8)
    depth = np.ones((540, 960), np.float32)
    packed = pack(Frame(index=7, t_s=0.5, rgb=rgb, depth_m=depth))
    assert isinstance(packed, PackedFrame) and packed.depth_m is None
    assert packed.i420.nbytes * 2 == rgb.nbytes
    assert (packed.width_px, packed.height_px, packed.index, packed.t_s) == (960, 540, 7, 0.5)
    back = unpack(packed)
    assert back.rgb.shape == rgb.shape and back.rgb.dtype == np.uint8
    err = np.abs(back.rgb.astype(int) - rgb.astype(int))
    assert err.mean() < 2.5 and np.percentile(err, 99) <= 8, (err.mean(), np.percentile(err, 99))
    # I420 needs even sides: an odd-sized frame stays RGB (without its depth)
    odd = pack(Frame(index=0, t_s=0.0, rgb=rgb[:539], depth_m=depth[:539]))
    assert not isinstance(odd, PackedFrame) and odd.depth_m is None
    assert unpack(odd).rgb is odd.rgb


def test_batch_reports_a_bad_recording_and_goes_on(sim_bags, sim_model, tmp_path):
    ds, episodes = _episodes(sim_bags)
    ep = episodes[0]
    bogus = tmp_path / "broken_bag"
    bogus.mkdir()
    (bogus / "metadata.yaml").write_text("not: a bag\n")
    errors = []
    items = [
        ("broken", bogus, _config(sim_model, ds, ep)),
        (ep.episode_id, ds.path(ep, "bag"), _config(sim_model, ds, ep)),
    ]
    batch = run_many(items, tmp_path / "run", on_error=lambda n, m: errors.append(n))
    assert errors == ["broken"] and list(batch.failures) == ["broken"]
    assert (tmp_path / "run" / ep.episode_id / "summary.json").is_file()
    # resumable: the finished recording is not run again
    again = run_many(items[1:], tmp_path / "run")
    assert again.skipped == [ep.episode_id]


def test_cli_run_writes_the_run_directory(sim_bags, sim_model, tmp_path, capsys):
    ds, episodes = _episodes(sim_bags)
    ep = episodes[0]
    out = tmp_path / "run"
    code = main(
        [
            "run",
            str(ds.path(ep, "bag")),
            "--detector",
            str(sim_model),
            "--keypoints",
            str(ds.path(ep, "keypoints")),
            "--out",
            str(out),
            "--no-progress",
        ]
    )
    assert code == 0
    for name in ("events.jsonl", "calls.jsonl", "decisions.jsonl", "summary.json", "report.html"):
        assert (out / name).is_file(), name
    summary = json.loads((out / "summary.json").read_text())
    assert summary["frames"] > 0 and set(summary["calls"]) == {
        "gaze",
        "proxemic",
        "total",
        "gated_out",
    }
    decisions = read_jsonl(out / "decisions.jsonl")
    assert decisions and all(d["action"] in {"approach", "leave", "probe"} for d in decisions)
    assert "api_key" not in (out / "calls.jsonl").read_text().lower()


def test_cli_run_without_a_detector_uses_the_geometric_one(sim_bags, tmp_path, capsys):
    """The default of `run` (docs/stage1.md, "Default"): training-free, no model file."""
    ds, episodes = _episodes(sim_bags)
    ep = episodes[0]
    out = tmp_path / "run"
    argv = ["run", str(ds.path(ep, "bag")), "--keypoints", str(ds.path(ep, "keypoints"))]
    assert main([*argv, "--out", str(out), "--no-progress"]) == 0
    assert capsys.readouterr().out.startswith("detector: geometric (training-free)")
    assert json.loads((out / "summary.json").read_text())["frames"] > 0


def test_cli_run_bad_path_is_one_line(tmp_path, sim_model, capsys):
    code = main(
        [
            "run",
            str(tmp_path / "nothing"),
            "--detector",
            str(sim_model),
            "--out",
            str(tmp_path / "o"),
        ]
    )
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(err) == 1 and "nothing" in err[0]


@pytest.mark.parametrize(
    ("policy", "gate"), [("threshold", "preamble"), ("pomdp", "voi"), ("prompt", "both")]
)
def test_cost_aware_policies_and_gates_run_in_the_engine(
    sim_bags, sim_model, tmp_path, policy, gate
):
    import dataclasses

    ds, episodes = _episodes(sim_bags)
    ep = episodes[0]
    cfg = dataclasses.replace(_config(sim_model, ds, ep), policy=policy, gate=gate)
    result = run_recording(ds.path(ep, "bag"), cfg, tmp_path / "run")
    rows = read_jsonl(tmp_path / "run" / "decisions.jsonl")
    staged = [r for r in rows if r["event_id"]]
    assert result.calls["total"] == len(staged)
    assert all(r["action"] in {"approach", "leave", "probe"} for r in rows)
    if gate == "voi":  # the value-of-information gate may call without a preamble
        assert all(
            "-tick-" in r["event_id"] or "gaze" in r["event_id"] or "proxemic" in r["event_id"]
            for r in staged
        )
    if policy != "prompt":  # the cost-aware policies explain themselves by belief, not the prompt
        assert not any(r["why"].startswith("action prompt") for r in staged)


@pytest.mark.parametrize("vlm", ["gemini", "openai"])
def test_run_with_a_real_sdk_over_loopback_http(sim_bags, sim_model, tmp_path, monkeypatch, vlm):
    """`run --vlm gemini|openai`: the official SDK, real HTTP to the package's fake server
    on 127.0.0.1; the answers drive the decisions and the key never reaches an output."""
    from readtheroom.stage2.testing.loopback import FakeVLMServer

    ds, episodes = _episodes(sim_bags)
    ep = episodes[0]
    secret = "sk-test-DO-NOT-LEAK-1234"
    monkeypatch.setenv("GEMINI_API_KEY" if vlm == "gemini" else "OPENAI_API_KEY", secret)
    out = tmp_path / "run"
    with FakeVLMServer() as server:
        url = server.url if vlm == "gemini" else server.openai_base_url
        argv = ["run", str(ds.path(ep, "bag")), "--detector", str(sim_model)]
        argv += ["--keypoints", str(ds.path(ep, "keypoints")), "--vlm", vlm, "--base-url", url]
        argv += ["--out", str(out), "--no-progress"]
        assert main(argv) == 0
        requests = server.count()
    calls = read_jsonl(out / "calls.jsonl")
    assert calls and requests >= 5 * len(calls)  # K=5 analyses per event, then synthesis
    # the fake server's canned analyses say Interact, unanimously
    assert all(c["intent"] == "Interact" and c["action"] == "approach" for c in calls)
    for path in out.rglob("*"):
        if path.is_file():
            assert secret.encode() not in path.read_bytes(), path


def _kind_model(tmp_path):  # type: ignore[no-untyped-def]
    """A decision model as `eval policies` writes one (per-kind sensors, preamble rates),
    and its decision_model.json."""
    from readtheroom.decisions import DecisionModel, SensorModel, TransitionModel

    model = DecisionModel(
        prior_interact=0.35,
        bridge_prior=0.45,
        sensor=SensorModel.symmetric(0.6),
        transitions=TransitionModel(),
        kind_sensors={
            "tick": SensorModel.symmetric(0.5),
            "gaze": SensorModel.symmetric(0.75),
            "proxemic": SensorModel.symmetric(0.6),
            "followup": SensorModel.symmetric(0.8),
            "preamble": SensorModel.symmetric(0.7),
        },
        preamble_rate=(0.28, 0.26),
        p_depart=0.2,
    )
    path = tmp_path / "decision_model.json"
    path.write_text(json.dumps(model.to_dict()))
    return model, path


def test_engine_with_a_fitted_decision_model(sim_bags, sim_model, tmp_path):
    """A decision_model.json as `eval policies` writes it (per-kind sensors, preamble rates):
    the regime-aware POMDP and the follow-up gate run in the engine."""
    import dataclasses

    model, path = _kind_model(tmp_path)
    ds, episodes = _episodes(sim_bags)
    plain = 0
    for ep in episodes:
        cfg = dataclasses.replace(
            _config(sim_model, ds, ep), policy="pomdp", gate="both", decision_model_path=path
        )
        out = tmp_path / ep.episode_id
        result = run_recording(ds.path(ep, "bag"), cfg, out)
        rows = read_jsonl(out / "decisions.jsonl")
        staged = [r for r in rows if r["event_id"]]
        assert result.calls["total"] == len(staged)
        # The cold regime or the follow-up one: every staged decision says which it used.
        assert all("cold" in r["why"] or "after a preamble" in r["why"] for r in staged)
        # A plain clip is only ever asked for in a preamble's follow-up window, after the
        # step that held the preamble.
        events = read_jsonl(out / "events.jsonl")
        triggers: dict[int, list[float]] = {}
        for e in events:
            if "-tick-" not in e["event_id"]:
                triggers.setdefault(e["track_id"], []).append(e["t_trigger_s"])
        for e in events:
            if "-tick-" in e["event_id"]:
                plain += 1
                before = [t for t in triggers.get(e["track_id"], []) if t <= e["t_start_s"]]
                assert before and e["t_end_s"] - max(before) <= model.followup_s
    assert plain > 0  # the six episodes ask for some


def test_streaming_engine_follows_the_policy_replay(sim_bags, sim_model, tmp_path):
    """`eval policies` drives the engine's own decision layer with per-person streams; the
    engine, run offline, makes the same calls and decisions for every person."""
    import dataclasses

    from readtheroom.decisions import Costs
    from readtheroom.evaluation.policies import Fitted, run_person
    from readtheroom.evaluation.streams import build_streams
    from readtheroom.stage1 import GateConfig, GazeShiftDetector
    from readtheroom.stage2 import Reasoner, create_backend

    model, path = _kind_model(tmp_path)
    ds, episodes = _episodes(sim_bags)
    reasoner = Reasoner(create_backend("heuristic"), strategy="consistency", seed=0)
    detector = GazeShiftDetector.load(sim_model)
    streams, _ = build_streams(ds, episodes, detector, reasoner, GateConfig(fps=ds.fps))
    agree, total = 0, 0
    for ep in episodes:
        cfg = dataclasses.replace(
            _config(sim_model, ds, ep), policy="threshold", gate="voi",
            decision_model_path=path,
        )  # fmt: skip
        run_recording(ds.path(ep, "bag"), cfg, tmp_path / ep.episode_id)
        rows = read_jsonl(tmp_path / ep.episode_id / "decisions.jsonl")
        for s in (s for s in streams if s.episode_id == ep.episode_id):
            mine = sorted((r for r in rows if r["track_id"] == s.person_id), key=lambda r: r["t_s"])
            first = next((r for r in mine if r["action"] != "probe"), None)
            calls = sum(
                1 for r in mine if r["event_id"] and (first is None or r["t_s"] <= first["t_s"])
            )
            engine = (first["action"] if first else "leave", calls)
            o = run_person(s, "threshold", "voi", Fitted(model), Costs())
            agree += engine == (o.action.value, o.vlm_calls)
            total += 1
    # The replay and the engine run the same DecisionLayer in the same order: no tolerance.
    assert total >= 10 and agree == total
