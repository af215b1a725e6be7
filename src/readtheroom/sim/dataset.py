"""Writing episodes and the dataset: resumable, atomic, parallel.

Per episode, DIR/<episode_id>/ holds ``bag/`` (unless keypoints-only),
``annotations.csv`` and ``keypoints.parquet``. The keypoints file is written last and
carries the episode's digest (seed, version, plan) in its metadata: an episode whose
keypoints carry the expected digest, and whose other files exist, is complete and is
not simulated again. The bag is written into a temporary folder and renamed into place.
``dataset.json`` is written after every episode is complete.
"""

from __future__ import annotations

import functools
import hashlib
import json
import logging
import multiprocessing
import os
from collections.abc import Iterator
from concurrent.futures import ProcessPoolExecutor
from dataclasses import asdict
from pathlib import Path

import pyarrow.parquet as pq

from readtheroom.errors import ConfigError
from readtheroom.formats.annotations import write_annotations
from readtheroom.formats.keypoints import write_keypoints
from readtheroom.formats.manifest import MANIFEST, Dataset, EpisodeEntry, PersonEntry
from readtheroom.sim.episode import simulate_episode
from readtheroom.sim.scenario import (
    FPS,
    HEIGHT_PX,
    SIM_VERSION,
    WIDTH_PX,
    EpisodePlan,
    SimConfig,
    plan_dataset,
)

log = logging.getLogger(__name__)
KEYPOINTS = "keypoints.parquet"
ANNOTATIONS = "annotations.csv"
BAG = "bag"


@functools.cache
def code_digest() -> str:
    """Hash of the simulator's own source: a dataset written by other code is stale."""
    h = hashlib.sha256()
    for f in sorted(Path(__file__).parent.glob("*.py")):
        h.update(f.name.encode() + f.read_bytes())
    return h.hexdigest()[:16]


def digest(plan: EpisodePlan) -> str:
    """What the episode's keypoints and annotations depend on: its plan and the code."""
    raw = json.dumps(
        {"version": SIM_VERSION, "code": code_digest(), "plan": asdict(plan)},
        sort_keys=True,
        default=str,
    )
    return hashlib.sha256(raw.encode()).hexdigest()[:16]


def bag_digest(cfg: SimConfig) -> str | None:
    """The bag options (None: no bag was written)."""
    if cfg.keypoints_only:
        return None
    return f"{cfg.storage}:{cfg.depth_scale}:{cfg.depth_every}:{cfg.jpeg_quality}"


def _stored(path: Path) -> dict[str, object]:
    try:
        meta = pq.read_schema(path).metadata or {}
        raw = json.loads(meta[b"readtheroom"])
        return raw if isinstance(raw, dict) else {}
    except (OSError, KeyError, ValueError):
        return {}


def _read_json(path: Path) -> object:
    try:
        return json.loads(path.read_text())
    except (OSError, ValueError):
        return None


def is_complete(root: Path, plan: EpisodePlan, cfg: SimConfig) -> bool:
    ep = root / plan.episode_id
    if not (ep / ANNOTATIONS).is_file():
        return False
    stored = _stored(ep / KEYPOINTS)
    if stored.get("sim_digest") != digest(plan):
        return False
    if cfg.keypoints_only:
        return True  # a bag written before may stay; it is simply not listed
    return (ep / BAG / "metadata.yaml").is_file() and stored.get("bag_digest") == bag_digest(cfg)


def entry(plan: EpisodePlan, cfg: SimConfig) -> EpisodeEntry:
    files = {
        "keypoints": f"{plan.episode_id}/{KEYPOINTS}",
        "annotations": f"{plan.episode_id}/{ANNOTATIONS}",
    }
    if not cfg.keypoints_only:
        files = {"bag": f"{plan.episode_id}/{BAG}", **files}
    return EpisodeEntry(
        episode_id=plan.episode_id,
        day=plan.day,
        split=plan.split,
        duration_s=round(plan.duration_s, 3),
        files=files,
        people=tuple(
            PersonEntry(
                person_id=p.person_id,
                intent=p.intent,
                role=p.role,
                interactant=p.interactant,
                disposed=p.disposed,
            )
            for p in plan.people
        ),
        group=plan.group,
        disposal=plan.disposal,
        seated=plan.seated,
    )


def write_episode(root: Path, plan: EpisodePlan, cfg: SimConfig) -> EpisodeEntry:
    """Simulate one episode and write its files (bag first, keypoints last)."""
    ep_dir = root / plan.episode_id
    ep_dir.mkdir(parents=True, exist_ok=True)
    sim = simulate_episode(plan)
    if not cfg.keypoints_only:
        from readtheroom.sim.bag import write_bag

        # the writer assembles the bag in a hidden sibling and renames it into place
        write_bag(ep_dir / BAG, sim, cfg)
    write_annotations(ep_dir / ANNOTATIONS, sim.annotations)
    meta = {
        "fps": FPS,
        "width_px": WIDTH_PX,
        "height_px": HEIGHT_PX,
        "source": "simulator",
        "episode_id": plan.episode_id,
        "sim_version": SIM_VERSION,
        "sim_digest": digest(plan),
        "bag_digest": bag_digest(cfg),
    }
    write_keypoints(ep_dir / KEYPOINTS, sim.keypoints, meta)
    return entry(plan, cfg)


def _work(args: tuple[str, EpisodePlan, SimConfig]) -> str:
    root, plan, cfg = args
    write_episode(Path(root), plan, cfg)
    return plan.episode_id


def _run(root: Path, todo: list[EpisodePlan], cfg: SimConfig, progress: bool) -> Iterator[str]:
    from tqdm import tqdm

    with tqdm(total=len(todo), disable=not progress, unit="episode", desc="simulate") as bar:
        if cfg.jobs <= 1 or len(todo) <= 1:
            for plan in todo:
                yield _work((str(root), plan, cfg))
                bar.update(1)
            return
        # forkserver, not fork: a process that has loaded native threads (Ray's, for
        # one) can crash a forked child with SIGSEGV
        ctx = multiprocessing.get_context("forkserver")
        with ProcessPoolExecutor(max_workers=cfg.jobs, mp_context=ctx) as pool:
            args = [(str(root), plan, cfg) for plan in todo]
            for ep_id in pool.map(_work, args, chunksize=1):
                bar.update(1)
                yield ep_id


def simulate(
    out_dir: str | os.PathLike[str],
    *,
    days: int = 5,
    episodes: int = 106,
    seed: int = 0,
    storage: str = "sqlite3",
    keypoints_only: bool = False,
    jobs: int = 2,
    progress: bool = False,
    config: SimConfig | None = None,
    profile: str = "paper",
) -> Dataset:
    """Simulate a café deployment into ``out_dir`` and return its manifest.

    Deterministic for a seed; resumable (complete episodes are kept as they are).
    """
    cfg = config or SimConfig(
        days=days,
        episodes=episodes,
        seed=seed,
        storage=storage,
        keypoints_only=keypoints_only,
        jobs=jobs,
        profile=profile,
    )
    root = Path(out_dir)
    if root.exists() and not root.is_dir():
        raise ConfigError(f"{root}: --out must be a folder, not a file")
    root.mkdir(parents=True, exist_ok=True)
    plans = plan_dataset(cfg)
    todo = [p for p in plans if not is_complete(root, p, cfg)]
    log.info("simulate: %d of %d episodes to write into %s", len(todo), len(plans), root)
    for _ in _run(root, todo, cfg, progress):
        pass
    ds = Dataset(
        root=root,
        episodes=tuple(entry(p, cfg) for p in plans),
        fps=FPS,
        meta={
            "source": "simulator",
            "simulator": {
                "version": SIM_VERSION,
                "seed": cfg.seed,
                "days": cfg.days,
                "episodes": cfg.episodes,
                "storage": None if cfg.keypoints_only else cfg.storage,
                "keypoints_only": cfg.keypoints_only,
                "max_duration_s": cfg.max_duration_s,
                "profile": cfg.profile,
                "depth": None
                if cfg.keypoints_only
                else {
                    "width_px": WIDTH_PX // cfg.depth_scale,
                    "height_px": HEIGHT_PX // cfg.depth_scale,
                    "rate_hz": FPS / cfg.depth_every,
                },
            },
            "width_px": WIDTH_PX,
            "height_px": HEIGHT_PX,
        },
    )
    manifest = root / MANIFEST
    # a resumed run that changed nothing leaves every file untouched
    if _read_json(manifest) != json.loads(json.dumps(ds.to_json())):
        ds.write()
    return ds
