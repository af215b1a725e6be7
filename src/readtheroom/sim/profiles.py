"""Simulator profiles: how noisy the pose estimator is and how hard the negatives are.

``paper`` (the default) is the calibration the paper's Stage I figures were reproduced
with (docs/simulator.md, "Calibration for Stage I"). ``hard`` takes its estimator
parameters from mediapipe on the real clips (``bench/bench_pose_noise.py``, figures in
``bench/pose_noise_real.json`` and docs/stage1.md, "Simulator realism") and adds the
hard negatives real people produce (``sim/hard_negatives.py``).
"""

from __future__ import annotations

from dataclasses import dataclass

from readtheroom.errors import ConfigError


@dataclass(frozen=True, slots=True)
class Profile:
    """A simulator profile; the defaults are the ``paper`` calibration, so a profile
    names only how it differs from it."""

    name: str
    # --- the pose estimator (sim/noise.py); jitter in fractions of the apparent head
    # width (body: of the shoulder width)
    face_jitter: float = 0.0025
    ear_jitter: float = 0.0035
    body_jitter: float = 0.003
    hip_jitter_gain: float = 1.0  # the hips' jitter over the rest of the body's
    occluded_ear_gain: float = 1.5  # extra ear jitter, times the ear's self-occlusion (0-1)
    # True: confidence falls as a keypoint turns away and hidden ears drop out (the
    # paper's ViTPose); False: every keypoint reported with about 0.999 (mediapipe)
    confidence_tracks_occlusion: bool = True
    head_dropout: float = 0.003  # per-frame start of a head keypoint dropout
    jump_scale: float = 1.0  # times the paper's rate of spurious keypoint jumps
    mirror_per_s: float = 0.0  # whole-skeleton left/right swaps per second of back view
    birth_offset: float = 0.0  # head jump at a track's start, fraction of the shoulder width
    lost_per_s: float = 0.0  # the person lost for 0.2-0.8 s (occluded by a passer-by)
    hidden_hips: float = 0.0  # share of seated people whose hips are behind a table
    # --- behaviour (sim/behaviour.py)
    # how far the torso faces from the robot, times the paper's 20-97 deg beyond 20 deg
    # (the head turn of a gaze shift is about that far)
    facing_scale: float = 1.0
    # gaze-shift peak speed, log-uniform between exp() of these (deg/s): 60-220 deg/s
    gaze_speed_log_dps: tuple[float, float] = (4.09, 5.39)
    hard_negatives: bool = False  # sim/hard_negatives.py


PAPER = Profile(name="paper")

# Measured on the nine real clips (mediapipe 0.10.14; bench/pose_noise_real.json):
# - still frontal heads move 0.0037-0.0049 torso lengths per 15 fps step (median), ears
#   no more than eyes; the jitter values below reproduce that (tests/test_sim_realism.py);
#   no spurious jumps of a keypoint seen from the front (no yaw step over 60 deg);
# - head keypoints are missing in 0.07 % of frames, confidence 0.98-1.0 (5th-95th
#   percentile) for face, ears and shoulders whatever the view, backs included; hips
#   down to 0.14 (5th percentile: hidden hips);
# - 8.4 left/right swaps over 60 deg of yaw per 100 s of back view (2 in 23.8 s), none
#   on faces seen from the front; each is a mirror in and a mirror out, so 0.042 mirrors
#   per second;
# - a new track's skeleton settles over about 0.5 s, jumping a few percent of the torso;
# - turns toward the camera of 16-48 deg peak at 46-97 deg/s (yaw estimate over 0.2 s),
#   half the paper profile's 60-220 deg/s; the paper profile's gaze turns are 29-109 deg.
HARD = Profile(
    name="hard",
    face_jitter=0.0013,
    ear_jitter=0.0013,
    body_jitter=0.0025,
    hip_jitter_gain=2.5,
    occluded_ear_gain=1.0,
    confidence_tracks_occlusion=False,
    head_dropout=0.0003,
    jump_scale=0.0,
    mirror_per_s=0.015,
    birth_offset=0.03,
    # not measured (no clip has a passer-by in front of anyone: 0.12 % of real track
    # frames missing); a modelling choice for the "partial occlusion"
    lost_per_s=1.0 / 40.0,
    hidden_hips=0.3,
    facing_scale=0.15,  # 20-32 deg
    gaze_speed_log_dps=(3.56, 4.50),  # 35-90 deg/s
    hard_negatives=True,
)

PROFILES = {p.name: p for p in (PAPER, HARD)}


def profile(name: str) -> Profile:
    try:
        return PROFILES[name]
    except KeyError:
        raise ConfigError(
            f"unknown simulator profile {name!r}; choose one of {', '.join(PROFILES)}"
        ) from None
