"""``readtheroom reason``: Stage II over a file of Stage I events."""

from __future__ import annotations

import argparse
import asyncio
from pathlib import Path
from typing import Any


def register(sub: Any) -> None:
    p = sub.add_parser(
        "reason",
        help="Stage II: cut clips for Stage I events and ask a VLM (or the heuristic) what to do",
        description="Writes OUT/clips/<event_id>.mp4 and OUT/calls.jsonl (one row per event).",
    )
    p.add_argument("events", help="Stage I events, JSON lines")
    p.add_argument("--recording", required=True, help="the recording the events come from")
    p.add_argument(
        "--keypoints", help="keypoints Parquet (default: beside the recording, else perception)"
    )
    p.add_argument("--vlm", default="heuristic", help="backend: heuristic, gemini, openai, replay")
    p.add_argument("--strategy", default="consistency", help="consistency, critique or single")
    p.add_argument("--out", required=True, help="output folder")
    p.add_argument("--prompts", default="paper", help="prompt set name (paper, explicit) or folder")
    p.add_argument(
        "--blur-bystanders", action="store_true", help="blur everyone's face but the focal person's"
    )
    p.add_argument("--model", help="model name for the backend")
    p.add_argument("--k", type=int, default=5, help="samples per event (default 5)")
    p.add_argument("--temperature", type=float, default=0.7)
    p.add_argument(
        "--eta", type=float, default=0.3, help="defer (Probe) when u_SC > eta (0.3: the 4+/5 rule)"
    )
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--cache", help="response cache (default OUT/cache.sqlite)")
    p.add_argument("--no-cache", action="store_true")
    add_vlm_arguments(p)
    p.set_defaults(func=run)


def add_vlm_arguments(p: argparse.ArgumentParser) -> None:
    """The remote backends' options (shared with ``run`` and ``ros2 run``)."""
    p.add_argument("--api-key-file", help="file holding the API key (else the environment)")
    p.add_argument("--base-url", help="server URL (else GOOGLE_GEMINI_BASE_URL / OPENAI_BASE_URL)")
    p.add_argument(
        "--video-mode", choices=("video", "frames"), help="openai: video_url or image frames"
    )
    p.add_argument("--n-mode", choices=("n", "concurrent"), help="openai: n=K or K requests")
    p.add_argument(
        "--sample-mode",
        choices=("concurrent", "candidates"),
        help="gemini: K requests or candidate_count",
    )
    p.add_argument("--thinking-budget", type=int, help="gemini thinking budget (tokens)")
    p.add_argument(
        "--structured",
        choices=("auto", "on", "off"),
        help="JSON-schema answers for analyses (auto: probe the server once, else text)",
    )
    p.add_argument("--timeout-s", type=float, help="per-request timeout")
    p.add_argument("--retries", type=int, help="retries after 429 / 5xx / timeout")


def backend_options(args: argparse.Namespace) -> dict[str, Any]:
    """The backend's options from the shared VLM flags (the replay backend's cache is
    wired by ``stage2.build_reasoner``)."""
    opts: dict[str, Any] = {}
    if args.vlm == "replay":
        if args.model:
            opts["model"] = args.model
        return opts
    if args.model:
        opts["model"] = args.model
    remote = args.vlm in ("gemini", "openai")
    for flag, key in (
        ("api_key_file", "api_key_file"),
        ("base_url", "base_url"),
        ("timeout_s", "timeout_s"),
        ("retries", "retries"),
        ("structured", "structured"),
    ):
        if remote and getattr(args, flag) is not None:
            opts[key] = getattr(args, flag)
    if args.vlm == "openai":
        for flag in ("video_mode", "n_mode"):
            if getattr(args, flag) is not None:
                opts[flag] = getattr(args, flag)
    if args.vlm == "gemini":
        if args.sample_mode is not None:
            opts["sample_mode"] = args.sample_mode
        if args.thinking_budget is not None:
            opts["thinking_budget"] = args.thinking_budget
    return opts


def run(args: argparse.Namespace) -> int:
    from readtheroom.errors import ConfigError
    from readtheroom.stage2 import ResponseCache, build_reasoner
    from readtheroom.stage2.batch import load_keypoints, read_events, reason_events

    out = Path(args.out)
    events = read_events(args.events)
    if args.no_cache and args.vlm == "replay":
        raise ConfigError("--vlm replay answers from the cache; drop --no-cache")
    cache = None if args.no_cache else ResponseCache(args.cache or out / "cache.sqlite")
    reasoner = build_reasoner(
        args.vlm,
        backend_options(args),
        cache,
        strategy=args.strategy,
        prompts=args.prompts,
        k=args.k,
        temperature=args.temperature,
        eta=args.eta,
        seed=args.seed,
    )

    async def go() -> Any:
        try:
            await reasoner.preflight()  # before perception: a wrong URL fails in seconds
            keypoints = load_keypoints(args.recording, args.keypoints)
            return await reason_events(
                events,
                args.recording,
                keypoints,
                reasoner,
                out,
                blur_bystanders=args.blur_bystanders,
            )
        finally:
            await reasoner.backend.aclose()

    summary = asyncio.run(go())
    actions = ", ".join(f"{k} {v}" for k, v in sorted(summary.actions.items())) or "none"
    print(
        f"reasoned {summary.done} event(s) ({actions}); skipped {summary.skipped} already done; "
        f"{len(summary.failed)} failed -> {out / 'calls.jsonl'}"
    )
    for event_id, why in summary.failed:
        print(f"  failed {event_id}: {why}")
    failed_vlm = summary.statuses.get("failed", 0)
    if summary.done and failed_vlm == summary.done:
        print(
            f"every one of the {summary.done} event(s) failed in the VLM backend or its "
            "replies were unreadable (status 'failed' in calls.jsonl); check the server"
        )
        return 1
    return 1 if summary.failed else 0
