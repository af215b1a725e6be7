"""``readtheroom reason``: Stage II over a file of Stage I events, of one recording (here)
or of several (a folder or a dataset: one task per recording, ``--executor``)."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

HELP = "Stage II: cut clips for Stage I events and ask a VLM (or the heuristic) what to do"

# Where the backends' options live on a parsed Namespace (see cli.flags.chosen_options).
VLM_OPTIONS = "_vlm_options"


def register(sub: Any) -> None:
    p = sub.add_parser(
        "reason",
        help=HELP,
        description="Writes OUT/clips/<event_id>.mp4 and OUT/calls.jsonl (one row per event).",
    )
    p.add_argument("events", help="Stage I events, JSON lines")
    p.add_argument(
        "--recording",
        required=True,
        help="the recording the events come from; a folder of recordings or a dataset for "
        "the events of several (grouped by their `recording`, OUT/<recording>/ each)",
    )
    p.add_argument(
        "--keypoints",
        help="keypoints Parquet (default: beside the recording, else perception); with "
        "several recordings a folder of <recording>.parquet (`keypoints FOLDER --out DIR`)",
    )
    p.add_argument("--out", required=True, help="output folder")
    p.add_argument(
        "--blur-bystanders", action="store_true", help="blur everyone's face but the focal person's"
    )
    p.add_argument(
        "--cache",
        help="response cache (default OUT/cache.sqlite; OUT/responses/, a folder, with "
        "--executor ray)",
    )
    add_cache_mode_arguments(p)
    add_vlm_arguments(p, old_model_flag="--model")
    from readtheroom.cli.executor import add_executor_arguments

    add_executor_arguments(p)
    p.set_defaults(func=run)


def add_cache_mode_arguments(p: argparse.ArgumentParser) -> None:
    """``--no-cache`` and ``--refresh-cache``: shared by every command that calls a VLM."""
    mode = p.add_mutually_exclusive_group()
    mode.add_argument(
        "--no-cache",
        dest="cache_mode",
        action="store_const",
        const="off",
        default="use",
        help="neither read nor write the response cache",
    )
    mode.add_argument(
        "--refresh-cache",
        dest="cache_mode",
        action="store_const",
        const="refresh",
        help="ask the VLM again for every reply and overwrite the cached answers",
    )


def add_vlm_arguments(p: argparse.ArgumentParser, *, old_model_flag: str | None = None) -> None:
    """``--vlm``, every backend's options (from the registry), the prompting strategy
    and the reasoner's sampling: shared by ``reason``, ``run`` and ``ros2 run``.
    ``old_model_flag`` keeps a command's old spelling of ``--vlm-model`` working."""
    from readtheroom.cli.flags import add_option_flags, add_plugin_choice
    from readtheroom.stage2 import STRATEGIES, VLM_BACKENDS
    from readtheroom.stage2.backends.base import DEFAULT_BACKEND

    add_plugin_choice(p, "--vlm", VLM_BACKENDS, default=DEFAULT_BACKEND, what="VLM backend")
    add_option_flags(
        p,
        VLM_BACKENDS,
        key=VLM_OPTIONS,
        rename={"model": "--vlm-model"},
        deprecated={"--vlm-model": old_model_flag} if old_model_flag else None,
    )
    add_plugin_choice(p, "--strategy", STRATEGIES, default="consistency", what="prompting strategy")
    p.add_argument("--prompts", default="paper", help="prompt set name (paper, explicit) or folder")
    p.add_argument("--k", type=int, default=5, help="samples per analysis (default 5, the paper's)")
    p.add_argument(
        "--temperature", type=float, default=0.7, help="sampling temperature (default 0.7)"
    )
    p.add_argument(
        "--eta",
        type=float,
        default=0.3,
        help="defer (Probe) when u_SC > eta (default 0.3: the paper's 4+/5 rule, so a "
        "3-vs-2 split defers)",
    )
    p.add_argument("--seed", type=int, default=0, help="sampling seed (default 0)")


def run(args: argparse.Namespace) -> int:
    from readtheroom.cli.executor import requests_per_min
    from readtheroom.cli.flags import chosen_options
    from readtheroom.errors import ConfigError
    from readtheroom.executors import local_budget
    from readtheroom.stage2 import VLM_BACKENDS
    from readtheroom.stage2.event_file import read_events
    from readtheroom.stage2.reason_many import recordings_under

    # the chosen backend's flags, checked before anything is read (the replay backend's
    # cache is wired by build_reasoner)
    options = chosen_options(args, VLM_BACKENDS, args.vlm, VLM_OPTIONS)
    events = read_events(args.events)
    if args.cache_mode != "use" and args.vlm == "replay":
        raise ConfigError("--vlm replay answers from the cache; drop --no-cache / --refresh-cache")
    many = recordings_under(Path(args.recording), Path(args.keypoints) if args.keypoints else None)
    if many is not None:
        return _reason_many(args, events, many, options)
    with local_budget(requests_per_min(args)):  # one recording runs here, any executor
        return _reason_one(args, events, options)


def _reason_many(
    args: argparse.Namespace, events: Any, recordings: Any, options: dict[str, Any]
) -> int:
    from readtheroom.cli.executor import executor_from_args, report_batch
    from readtheroom.stage2.reason_many import ReasonerSpec, reason_many

    out = Path(args.out)
    executor = executor_from_args(args)
    default_cache = out / ("responses" if executor.distributed else "cache.sqlite")
    spec = ReasonerSpec(
        args.vlm,
        options,
        reasoner_options(args),
        None if args.cache_mode == "off" else Path(args.cache or default_cache),
        reuse_cache=args.cache_mode == "use",
        blur_bystanders=args.blur_bystanders,
    )
    try:
        batch = reason_many(events, recordings, out, spec, executor=executor)
    finally:
        executor.close()
    report_batch("reason", batch, out)
    actions: dict[str, int] = {}
    for got in batch.results.values():
        for action, n in got["actions"].items():
            actions[action] = actions.get(action, 0) + n
    listed = ", ".join(f"{k} {v}" for k, v in sorted(actions.items())) or "none"
    print(f"actions over the recordings' events: {listed} -> {out}/<recording>/calls.jsonl")
    return 1 if batch.failures else 0


def reasoner_options(args: argparse.Namespace) -> dict[str, Any]:
    """The reasoner's flags by their option names (``reason`` and the ROS node's defaults)."""
    return {
        "strategy": args.strategy,
        "prompts": args.prompts,
        "k": args.k,
        "temperature": args.temperature,
        "eta": args.eta,
        "seed": args.seed,
    }


def _reason_one(args: argparse.Namespace, events: Any, options: dict[str, Any]) -> int:
    from readtheroom.stage2 import ResponseCache, build_reasoner
    from readtheroom.stage2.reason_many import reason_recording_events

    out = Path(args.out)
    cache = (
        None
        if args.cache_mode == "off"
        else ResponseCache(args.cache or out / "cache.sqlite", reuse=args.cache_mode == "use")
    )
    reasoner = build_reasoner(args.vlm, options, cache, **reasoner_options(args))
    summary = reason_recording_events(
        reasoner,
        cache,
        events,
        args.recording,
        args.keypoints,
        out,
        blur_bystanders=args.blur_bystanders,
    )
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
