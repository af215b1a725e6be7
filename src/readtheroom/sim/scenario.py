"""The café deployment plan: days, episodes, who is in them and what they intend.

Everything random here is drawn from one seeded generator, so a seed gives the same
plan; each episode also gets its own child seed for the per-frame simulation, so
episodes can be simulated in any order, in parallel, or resumed one at a time.

The default shape follows the paper's dataset (section "Dataset"): 106 approach
episodes over 5 days (76 train on days 2-4, 30 test on days 1 and 5), durations 2-31 s
with a mean of about 13 s, 43 single people and 63 small groups of 2-3, 42 episodes
ending with a disposal.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from scipy.special import betaincinv

from readtheroom.errors import ConfigError
from readtheroom.sim.profiles import PROFILES, profile

SIM_VERSION = "1"
FPS = 15.0
WIDTH_PX = 640
HEIGHT_PX = 360
# Paper figures the default shape is scaled from.
PAPER_EPISODES = 106
PAPER_TEST = 30
PAPER_SINGLE = 43
PAPER_DISPOSAL = 42
DURATION_MIN_S = 2.0
DURATION_MAX_S = 31.0
# Gaze-shift preamble distance: roughly normal around 1.2 m (paper appendix); the realized
# distances come out a little higher (mean ~1.3 m): companions who notice because a friend
# looked, and walkers, add some farther ones.
GAZE_DISTANCE_MEAN_M = 1.2
GAZE_DISTANCE_SD_M = 0.42
GAZE_DISTANCE_OUTLIER_M = 4.0
# Share of seated people facing within 20 deg of the robot's path. 0.25 (small, slow
# gaze turns) took Stage I's test F1 to 0.55 with the detector firing on slow nods of
# real footage: such turns are not separable from nods in the paper's 21 features.
NEAR_FACING = 0.0


@dataclass(frozen=True, slots=True)
class SimConfig:
    """Options of one simulated dataset (see ``readtheroom.sim.simulate``)."""

    days: int = 5
    episodes: int = PAPER_EPISODES
    seed: int = 0
    storage: str = "sqlite3"
    keypoints_only: bool = False
    jobs: int = 2
    # Depth is written at a lower resolution and rate than RGB to keep the dataset
    # small: 320x180 float32 every 3rd RGB frame (5 Hz); see docs/simulator.md.
    depth_scale: int = 2
    depth_every: int = 3
    jpeg_quality: int = 85
    # Cap on episode length (None: the paper's 2-31 s); short runs for tests and demos.
    max_duration_s: float | None = None
    # "paper" (calibrated for the paper's Stage I figures) or "hard" (the pose noise
    # measured on real footage, the hard negatives real people produce): sim/profiles.py
    profile: str = "paper"

    def __post_init__(self) -> None:
        if self.days < 1:
            raise ConfigError(f"--days must be at least 1, got {self.days}")
        if self.episodes < 1:
            raise ConfigError(f"--episodes must be at least 1, got {self.episodes}")
        if self.storage not in ("sqlite3", "mcap"):
            raise ConfigError(f"--storage must be sqlite3 or mcap, got {self.storage!r}")
        if self.jobs < 1:
            raise ConfigError(f"--jobs must be at least 1, got {self.jobs}")
        if self.profile not in PROFILES:
            raise ConfigError(
                f"--profile must be one of {', '.join(PROFILES)}, got {self.profile!r}"
            )


@dataclass(frozen=True, slots=True)
class Look:
    """Clothes and skin colours (RGB) and body height of one person."""

    height_m: float
    skin_rgb: tuple[int, int, int]
    hair_rgb: tuple[int, int, int]
    shirt_rgb: tuple[int, int, int]
    trousers_rgb: tuple[int, int, int]


@dataclass(frozen=True, slots=True)
class PersonPlan:
    person_id: int
    role: str  # main | companion | bystander
    intent: str  # interact | donot | unaware
    interactant: bool
    disposed: bool
    seated: bool
    walking: bool
    position_m: tuple[float, float]  # world x, y at t = 0 (robot starts at the origin)
    velocity_mps: tuple[float, float]
    body_yaw_rad: float  # world direction the torso faces
    activity: str  # laptop | phone | talk | idle | walk
    cue: str  # planned cue (annotation vocabulary), "none" for bystanders
    gaze_distance_m: float  # robot distance that triggers the gaze shift (NaN: none)
    look: Look


@dataclass(frozen=True, slots=True)
class EpisodePlan:
    episode_id: str
    index: int
    day: int
    split: str
    duration_s: float
    group: bool
    disposal: bool
    seated: bool
    robot_speed_mps: float
    stop_distance_m: float
    people: tuple[PersonPlan, ...]
    seed: int
    decision_frac: float  # where in the episode the main person's cue falls (0-1)
    meta: dict[str, float] = field(default_factory=dict)
    profile: str = "paper"  # see PROFILES

    @property
    def n_frames(self) -> int:
        return max(1, round(self.duration_s * FPS))

    @property
    def main(self) -> PersonPlan:
        return next(p for p in self.people if p.role == "main")


def split_days(days: int) -> tuple[set[int], set[int]]:
    """(train days, test days): the paper tests on the first and last day."""
    test = {1, days} if days >= 3 else {1}
    train = set(range(1, days + 1)) - test
    return train, test


def _counts_per_day(n: int, days: list[int]) -> dict[int, int]:
    base, extra = divmod(n, len(days)) if days else (0, 0)
    return {d: base + (1 if i < extra else 0) for i, d in enumerate(days)}


def _assign_days(cfg: SimConfig) -> list[tuple[int, str]]:
    train_days, test_days = split_days(cfg.days)
    if train_days:
        n_test = min(cfg.episodes, max(1, round(cfg.episodes * PAPER_TEST / PAPER_EPISODES)))
    else:
        n_test = cfg.episodes
    n_train = cfg.episodes - n_test
    per_day = _counts_per_day(n_test, sorted(test_days))
    per_day.update(_counts_per_day(n_train, sorted(train_days)))
    out: list[tuple[int, str]] = []
    for day in range(1, cfg.days + 1):
        split = "test" if day in test_days else "train"
        out.extend((day, split) for _ in range(per_day.get(day, 0)))
    return out


def _durations(rng: np.random.Generator, n: int) -> np.ndarray:
    # Stratified quantiles of 2 + 29 * Beta(2, 3.13): mean ~13.3 s, within 2-31 s, and the
    # shape does not wobble with the seed (only the order does).
    q = (np.arange(n) + rng.uniform(0.05, 0.95, n)) / n
    span = DURATION_MAX_S - DURATION_MIN_S
    d = DURATION_MIN_S + span * betaincinv(2.0, 3.13, q)
    return np.asarray(rng.permutation(np.round(d, 2)))


def _colour(rng: np.random.Generator, lo: int = 30, hi: int = 230) -> tuple[int, int, int]:
    c = rng.integers(lo, hi, 3)
    return int(c[0]), int(c[1]), int(c[2])


_SKIN = ((233, 196, 170), (210, 160, 120), (170, 120, 85), (120, 80, 55), (90, 60, 40))
_HAIR = ((30, 25, 20), (70, 45, 30), (120, 90, 50), (200, 170, 110), (140, 140, 140))


def _look(rng: np.random.Generator) -> Look:
    return Look(
        height_m=float(np.clip(rng.normal(1.70, 0.09), 1.5, 1.95)),
        skin_rgb=_SKIN[int(rng.integers(len(_SKIN)))],
        hair_rgb=_HAIR[int(rng.integers(len(_HAIR)))],
        shirt_rgb=_colour(rng),
        trousers_rgb=_colour(rng, 20, 140),
    )


def gaze_distance(rng: np.random.Generator) -> float:
    return float(np.clip(rng.normal(GAZE_DISTANCE_MEAN_M, GAZE_DISTANCE_SD_M), 0.75, 2.9))


_INTERACT_CUES = ("wave", "posture-change")
_DONOT_CUES = ("look-away", "continue-activity", "posture-change")


def _cue_for(rng: np.random.Generator, intent: str, seated: bool) -> str:
    if intent == "unaware":
        return "continue-activity"
    if intent == "interact":
        return str(rng.choice(_INTERACT_CUES, p=(0.55, 0.45)))
    return str(rng.choice(_DONOT_CUES, p=(0.45, 0.35, 0.20)))


def _people(
    rng: np.random.Generator,
    group: bool,
    disposal: bool,
    seated: bool,
    outlier: bool,
    facing_scale: float = 1.0,
) -> tuple[tuple[PersonPlan, ...], float]:
    if disposal:
        main_intent = "interact"
    else:
        main_intent = str(rng.choice(("interact", "donot", "unaware"), p=(0.08, 0.62, 0.30)))
    # The main person stands somewhere ahead; the actual distance is fixed by the
    # behaviour module from the timeline, here only the bearing and facing.
    bearing = math.pi / 2 + float(rng.uniform(-0.25, 0.25))
    # Torso facing relative to the direction toward the robot: rarely straight at it,
    # so gaze shifts involve a yaw turn (plus a pitch-up when working on a laptop).
    # A share NEAR_FACING could sit nearly facing the robot's path (gaze shift = a small
    # turn); off, see the constant. The draw stays so a seed keeps its dataset.
    near = rng.random() < NEAR_FACING
    rel = float(
        rng.choice((-1.0, 1.0)) * (rng.uniform(0.1, 0.35) if near else rng.uniform(0.35, 1.7))
    )
    if abs(rel) > 0.35:
        rel = math.copysign(0.35 + facing_scale * (abs(rel) - 0.35), rel)
    toward_robot = bearing + math.pi
    walking = not seated
    speed = float(rng.uniform(0.2, 0.45)) if walking else 0.0
    # Walkers come diagonally toward the robot's side (on their way to the counter or
    # the door), so the robot closes in on them while they pass.
    walk_dir = toward_robot + float(rng.choice((-1.0, 1.0))) * float(rng.uniform(0.6, 1.1))
    vel = (speed * math.cos(walk_dir), speed * math.sin(walk_dir))
    activity = str(rng.choice(("laptop", "phone", "idle"), p=(0.5, 0.3, 0.2))) if seated else "walk"
    n = 1 + (int(rng.choice((1, 2), p=(0.7, 0.3))) if group else 0)
    people: list[PersonPlan] = []
    lateral = (math.cos(bearing + math.pi / 2), math.sin(bearing + math.pi / 2))
    side = float(rng.choice((-1.0, 1.0)))
    for k in range(n):
        if k == 0:
            intent, role = main_intent, "main"
            off = (0.0, 0.0)
        else:
            role = "companion"
            same = rng.random() < 0.7
            intent = main_intent if same else str(rng.choice(("interact", "donot", "unaware")))
            if main_intent == "interact" and disposal and rng.random() < 0.8:
                intent = "interact"
            s = side * (1 if k == 1 else -1) * float(rng.uniform(0.55, 0.9))
            depth = float(rng.uniform(-0.35, 0.45))
            off = (
                s * lateral[0] + depth * math.cos(bearing),
                s * lateral[1] + depth * math.sin(bearing),
            )
        disposed = intent == "interact" and disposal and (k == 0 or rng.random() < 0.6)
        g = float("nan")
        if intent != "unaware":
            g = GAZE_DISTANCE_OUTLIER_M if (outlier and k == 0) else gaze_distance(rng)
        face = (walk_dir if walking else toward_robot + rel) + (
            float(rng.uniform(-0.4, 0.4)) if k and not walking else 0.0
        )
        act = activity if k == 0 or not seated else str(rng.choice(("talk", "laptop", "phone")))
        if group and seated and k == 0 and rng.random() < 0.5:
            act = "talk"
        people.append(
            PersonPlan(
                person_id=k + 1,
                role=role,
                intent=intent,
                interactant=True,
                disposed=bool(disposed),
                seated=seated,
                walking=walking,
                position_m=off,  # relative to the main person; placed by behaviour
                velocity_mps=vel,
                body_yaw_rad=face,
                activity=act,
                cue=_cue_for(rng, intent, seated),
                gaze_distance_m=g,
                look=_look(rng),
            )
        )
    return tuple(people), bearing


def _bystanders(rng: np.random.Generator, first_id: int) -> tuple[PersonPlan, ...]:
    out: list[PersonPlan] = []
    n = int(rng.choice((0, 1, 2), p=(0.55, 0.3, 0.15)))
    for k in range(n):
        walking = rng.random() < 0.45
        dist = float(rng.uniform(3.0, 8.0)) if rng.random() < 0.75 else float(rng.uniform(2, 3))
        ang = math.pi / 2 + float(rng.uniform(-0.6, 0.6))
        pos = (dist * math.cos(ang), dist * math.sin(ang))
        if walking:
            speed = float(rng.uniform(0.8, 1.3)) * float(rng.choice((-1.0, 1.0)))
            vel = (speed, float(rng.uniform(-0.15, 0.15)))
            face = math.atan2(vel[1], vel[0])
        else:
            vel = (0.0, 0.0)
            face = float(rng.uniform(-math.pi, math.pi))
        out.append(
            PersonPlan(
                person_id=first_id + k,
                role="bystander",
                intent="unaware",
                interactant=False,
                disposed=False,
                seated=not walking and rng.random() < 0.6,
                walking=walking,
                position_m=pos,
                velocity_mps=vel,
                body_yaw_rad=face,
                activity="walk" if walking else str(rng.choice(("idle", "phone", "talk"))),
                cue="none",
                gaze_distance_m=float("nan"),
                look=_look(rng),
            )
        )
    return tuple(out)


def plan_dataset(cfg: SimConfig) -> list[EpisodePlan]:
    """The whole deployment, deterministic for ``cfg.seed``."""
    rng = np.random.default_rng([cfg.seed, 20240601])
    n = cfg.episodes
    slots = _assign_days(cfg)
    durations = _durations(rng, n)
    n_single = round(n * PAPER_SINGLE / PAPER_EPISODES)
    single = np.zeros(n, bool)
    single[rng.choice(n, n_single, replace=False)] = True
    n_disp = round(n * PAPER_DISPOSAL / PAPER_EPISODES)
    # Disposals take time (notice, approach, reach): longer episodes are likelier.
    w = np.where(durations >= 6.0, durations - 3.0, 0.0)
    disposal = np.zeros(n, bool)
    disposal[rng.choice(n, n_disp, replace=False, p=w / w.sum())] = True
    seated = rng.random(n) < 0.65
    # One episode holds the paper's outlier: a gaze shift at about 4 m (long, aware).
    eligible = np.flatnonzero(durations > 14.0)
    outlier_ix = int(rng.choice(eligible)) if n >= 50 and len(eligible) else -1
    child = np.random.SeedSequence([cfg.seed, 7]).spawn(n)
    plans: list[EpisodePlan] = []
    counter: dict[int, int] = {}
    for i in range(n):
        day, split = slots[i]
        counter[day] = counter.get(day, 0) + 1
        erng = np.random.default_rng(child[i])
        people, bearing = _people(
            erng,
            not single[i],
            bool(disposal[i]),
            bool(seated[i]),
            i == outlier_ix,
            profile(cfg.profile).facing_scale,
        )
        people = people + _bystanders(erng, len(people) + 1)
        dur = float(durations[i])
        if cfg.max_duration_s is not None:
            dur = max(DURATION_MIN_S, min(dur, cfg.max_duration_s))
        frac = float(erng.uniform(0.35, 0.6) if disposal[i] else erng.uniform(0.5, 0.85))
        plans.append(
            EpisodePlan(
                episode_id=f"d{day}_e{counter[day]:03d}",
                index=i,
                day=day,
                split=split,
                duration_s=dur,
                group=not bool(single[i]),
                disposal=bool(disposal[i]),
                seated=bool(seated[i]),
                robot_speed_mps=float(erng.uniform(0.2, 0.4)),
                stop_distance_m=float(erng.uniform(0.6, 1.0)),
                people=people,
                seed=int(child[i].generate_state(1)[0]),
                decision_frac=frac,
                meta={"bearing_rad": bearing},
                profile=cfg.profile,
            )
        )
    return plans
