"""Head features of the paper's Stage I table and their windowed velocity statistics.

Per frame (:func:`head_features`): keypoints are re-centred at the shoulder midpoint and
scaled by the inverse torso length (shoulder midpoint to hip midpoint), then seven head
features are taken (:data:`HEAD_FEATURE_NAMES`). Windows use the window's median torso
length as the scale (per-frame torso lengths jitter with the hips and would add that
jitter to every velocity); :func:`head_pixel_features` gives the unscaled values.

====  =====================  =====================================================
 0-1  left ear to nose x, y  ``P_left_ear - P_nose``
 2-3  right ear to nose x, y ``P_right_ear - P_nose``
  4   eye separation         ``||P_left_eye - P_right_eye||``
  5   ear separation         ``||P_left_ear - P_right_ear||``
  6   ear symmetry           ``min(||le - nose||, ||re - nose||) / max(...)``
====  =====================  =====================================================

Per window (:func:`window_features`): a window is ``W`` samples of those seven features on
the detector's time grid (``W = window_s * fps``: 30 at 15 fps over 2 s, so 29
frame-to-frame velocities); the maximum, minimum and standard deviation of each feature's
velocity give the 21 values of :data:`FEATURE_NAMES` (all maxima, then minima, then
standard deviations). Velocities are per grid step (1/fps s) in torso lengths.

Missing keypoints, explicitly: a feature is NaN in a frame where one of its own
keypoints (or a shoulder or hip, for the scale) is missing: NaN, or confidence under
``min_conf``. Inside a window, each feature's gaps are filled by linear interpolation
between its nearest valid samples (held flat at the window's edges). A feature with
fewer than ``min_valid_frac`` valid samples has NaN statistics, which the gradient
boosting treats as missing (a profile view hides the far ear for a while); a window with
fewer than ``min_features`` usable features (3 of 7: eye separation and one ear) is
invalid, its 21 values all NaN,
and the gate never scores it. Filling uses only the window's own samples, so a streaming
gate and a batch pass see the same numbers.
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt

from readtheroom.errors import StageOneError
from readtheroom.records import KP

# Bump whenever the numbers a model was trained on would change (saved with the model).
FEATURE_VERSION = 2

HEAD_FEATURE_NAMES: tuple[str, ...] = (
    "left_ear_nose_x",
    "left_ear_nose_y",
    "right_ear_nose_x",
    "right_ear_nose_y",
    "eye_separation",
    "ear_separation",
    "ear_symmetry",
)
STATS: tuple[str, ...] = ("max", "min", "std")
PAPER_FEATURE_NAMES: tuple[str, ...] = tuple(
    f"{name}_vel_{stat}" for stat in STATS for name in HEAD_FEATURE_NAMES
)
# Direction of the head's motion, not only its speed (see view_features): does the
# window end on a frontal face, turned toward it from a less frontal one?
VIEW_FEATURE_NAMES: tuple[str, ...] = (
    "head_yaw_end_deg",
    "head_yaw_turn_deg",
    "head_yaw_fast_turn_deg",
    "pitch_excursion",
    "pitch_away_frac",
    "pitch_fast_return",
)
FEATURE_NAMES: tuple[str, ...] = PAPER_FEATURE_NAMES + VIEW_FEATURE_NAMES
N_HEAD = len(HEAD_FEATURE_NAMES)
N_PX = N_HEAD + 1  # head_pixel_features columns: the seven, then the torso length
N_PAPER = len(PAPER_FEATURE_NAMES)
N_FEATURES = len(FEATURE_NAMES)
# pitch_away_frac counts the samples whose pitch differs from the window's end by more
# than this (ear-to-nose height in torso lengths; mediapipe holds a still face within
# about +-0.005 frame to frame, a look down moves it by 0.04-0.07 on the real clips).
PITCH_AWAY = 0.02
# Ear half-separation over nose depth from the head's centre (7.5 cm / 10 cm, the
# simulator's head and an adult's): converts the nose's offset between the ears to yaw.
EAR_OVER_NOSE = 0.75
# The largest change of head yaw between two grid points that a head can make (60 deg in
# 1/15 s is 900 deg/s; human head saccades peak at a few hundred); larger is the pose
# estimator swapping left and right (view_features).
MAX_YAW_STEP_DEG = 60.0

# Torso length (shoulder to hip midpoint) over shoulder width: about 1.35 for adults
# (1.36 measured with mediapipe on the two-girls clip, where both are visible).
TORSO_PER_SHOULDER = 1.35
# Torso length over ear separation, for close-ups that show no shoulders: median 3.3
# over the real clips' faces (2.8-3.6 per clip; mediapipe, native size).
TORSO_PER_EAR = 3.3
N_POSE = N_PX + 1  # window columns with the head-pose stream: the eight, then off_axis_deg

F64 = npt.NDArray[np.float64]


def head_pixel_features(
    xy: npt.ArrayLike, conf: npt.ArrayLike | None = None, min_conf: float = 0.0
) -> F64:
    """The seven head features in pixels plus the torso length: ``(N, 17, 2)`` -> ``(N, 8)``.

    Columns 0-5 are pixel lengths, column 6 (ear symmetry) is a ratio, column 7 is the
    torso length in pixels (shoulder midpoint to hip midpoint; with one hip missing, to
    the other hip; with both missing, 1.35 shoulder widths). A feature is NaN where one
    of its own keypoints is missing.
    """
    pts = np.asarray(xy, dtype=np.float64)
    if pts.ndim != 3 or pts.shape[1:] != (17, 2):
        raise StageOneError(
            f"head_features: keypoints must have shape (N, 17, 2) in COCO-17 order, got {pts.shape}"
        )
    if conf is not None and min_conf > 0.0:
        c = np.asarray(conf, dtype=np.float64)
        pts = np.where((c < min_conf)[..., None], np.nan, pts)
    sm = 0.5 * (pts[:, KP["left_shoulder"]] + pts[:, KP["right_shoulder"]])
    lh, rh = pts[:, KP["left_hip"]], pts[:, KP["right_hip"]]
    # Seated people often lose one hip behind a table: fall back to the visible one.
    hm = np.where(np.isnan(lh), rh, np.where(np.isnan(rh), lh, 0.5 * (lh + rh)))
    d = sm - hm
    torso = np.hypot(d[:, 0], d[:, 1])
    # Close-ups (a person at the robot) lose both hips: stand in the shoulder width times
    # the adult torso-to-shoulder ratio, so those windows are still scored.
    d = pts[:, KP["left_shoulder"]] - pts[:, KP["right_shoulder"]]
    shoulders = np.hypot(d[:, 0], d[:, 1])
    torso = np.where(np.isnan(torso), TORSO_PER_SHOULDER * shoulders, torso)
    # A torso shorter than a pixel is a detector artefact, not a person.
    torso = np.where(torso > 1.0, torso, np.nan)
    nose = pts[:, KP["nose"]]
    le, re = pts[:, KP["left_ear"]], pts[:, KP["right_ear"]]
    ley, rey = pts[:, KP["left_eye"]], pts[:, KP["right_eye"]]
    l2n = le - nose
    r2n = re - nose
    ln = np.hypot(l2n[:, 0], l2n[:, 1])
    rn = np.hypot(r2n[:, 0], r2n[:, 1])
    eyes = ley - rey
    ears = le - re
    hi = np.maximum(ln, rn)
    with np.errstate(invalid="ignore", divide="ignore"):
        sym = np.where(hi > 0.0, np.minimum(ln, rn) / hi, np.nan)
    return np.column_stack(
        (
            l2n[:, 0],
            l2n[:, 1],
            r2n[:, 0],
            r2n[:, 1],
            np.hypot(eyes[:, 0], eyes[:, 1]),
            np.hypot(ears[:, 0], ears[:, 1]),
            sym,
            torso,
        )
    )


def head_features(
    xy: npt.ArrayLike, conf: npt.ArrayLike | None = None, min_conf: float = 0.0
) -> F64:
    """Seven normalised head features per frame: ``(N, 17, 2)`` pixels -> ``(N, 7)``.

    Keypoints re-centred at the shoulder midpoint and scaled by the inverse torso length
    of the same frame (the re-centring cancels in these differences). ``conf`` below
    ``min_conf`` marks a keypoint missing, like NaN. The windows scale by the window's
    median torso length instead (:func:`window_features`), which is less noisy.
    """
    px = head_pixel_features(xy, conf, min_conf)
    out = px[:, :N_HEAD].copy()
    out[:, :6] /= px[:, 7:8]
    out[np.isnan(px[:, 7])] = np.nan
    return out


def seq_sum(a: F64) -> F64:
    """Sum over axis 1 in sequence (``add.accumulate`` never reorders).

    ``sum`` picks pairwise or SIMD orders by array shape, so a window summed alone
    (streaming) and among thousands (batch) could differ in the last bit.
    """
    out: F64 = np.add.accumulate(a, axis=1)[:, -1]
    return out


def fill_gaps(windows: npt.ArrayLike) -> tuple[F64, npt.NDArray[np.bool_]]:
    """Linearly fill the NaN samples of each window and feature from its valid ones.

    ``(n, W, k)`` -> the filled copy and the ``(n, W, k)`` mask of valid samples.
    Leading/trailing gaps hold the nearest valid value; a feature without any valid
    sample in a window stays NaN.
    """
    w = np.asarray(windows, dtype=np.float64)
    valid = np.asarray(~np.isnan(w), dtype=np.bool_)
    if valid.all():
        return w.copy(), valid
    n, length, k = w.shape
    idx = np.arange(length)[None, :, None]
    prev = np.maximum.accumulate(np.where(valid, idx, -1), axis=1)
    nxt = np.minimum.accumulate(np.where(valid, idx, length)[:, ::-1], axis=1)[:, ::-1]
    lo = np.where(prev < 0, nxt, prev)
    hi = np.where(nxt >= length, prev, nxt)
    lo_c = np.clip(lo, 0, length - 1)
    hi_c = np.clip(hi, 0, length - 1)
    rows = np.arange(n)[:, None, None]
    cols = np.arange(k)[None, None, :]
    v_lo = w[rows, lo_c, cols]
    v_hi = w[rows, hi_c, cols]
    span = (hi - lo).astype(np.float64)
    frac = np.divide(idx - lo, span, out=np.zeros_like(span), where=span > 0)
    filled = v_lo + frac * (v_hi - v_lo)
    filled[valid] = w[valid]
    return filled, valid


def _nanmedian_rows(a: F64) -> F64:
    """``np.nanmedian(a, axis=1)`` for a 2-D array, the same numbers without numpy's
    masked-array path for short rows (about 1 ms a call, on the gate's per-frame path)."""
    s = np.sort(a, axis=1)  # NaNs sort last
    n = np.sum(~np.isnan(a), axis=1)
    out = np.full(a.shape[0], np.nan)
    ok = n > 0
    rows = np.nonzero(ok)[0]
    lo, hi = (n[ok] - 1) // 2, n[ok] // 2
    out[ok] = (s[rows, lo] + s[rows, hi]) / 2.0
    return out


def off_axis_deg(yaw_deg: npt.ArrayLike, pitch_deg: npt.ArrayLike) -> F64:
    """Angle between where a face points and the camera, from a head pose's yaw and
    pitch (perception.head_pose): ``acos(cos(yaw) cos(pitch))``; roll does not move it."""
    y, p = (
        np.radians(np.asarray(yaw_deg, np.float64)),
        np.radians(np.asarray(pitch_deg, np.float64)),
    )
    out: F64 = np.degrees(np.arccos(np.clip(np.cos(y) * np.cos(p), -1.0, 1.0)))
    return out


def window_features(
    windows: npt.ArrayLike, min_valid_frac: float = 0.5, min_features: int = 3
) -> F64:
    """Feature rows per window: ``(n, W, 7)`` head features -> ``(n, 27)``.

    With ``(n, W, 8)`` input (:func:`head_pixel_features`), the six length features are
    divided by the window's median torso length first; a window without any torso
    length is invalid. With ``(n, W, 9)`` input the last column is the head-pose
    stream's :func:`off_axis_deg` (NaN where absent): a window with at least
    ``min_valid_frac`` of it measures its turn (the three ``head_yaw_*`` features) on it
    instead of on the ears' yaw estimate, and if it has no torso length (a close-up
    without shoulders) it takes :data:`TORSO_PER_EAR` times its median ear separation.

    A feature with fewer than ``min_valid_frac`` valid samples in a window has NaN
    statistics (the classifier treats them as missing: a profile view hides one ear);
    a window with fewer than ``min_features`` usable features is invalid, all NaN.
    """
    # A contiguous copy: reductions over strided views round differently, and streaming
    # must reproduce batch numbers bit for bit.
    w = np.ascontiguousarray(windows, dtype=np.float64)
    if w.ndim != 3 or w.shape[2] not in (N_HEAD, N_PX, N_POSE) or w.shape[1] < 3:
        raise StageOneError(
            f"window_features: windows must have shape (n, W>=3, {N_HEAD}, {N_PX} or "
            f"{N_POSE}), got {w.shape}"
        )
    no_scale = np.zeros(w.shape[0], dtype=bool)
    pose: F64 | None = None
    if w.shape[2] == N_POSE:
        pose_ok = np.mean(~np.isnan(w[:, :, N_PX]), axis=1) >= min_valid_frac
        pose = fill_gaps(w[:, :, N_PX : N_PX + 1])[0][:, :, 0]
        pose[~pose_ok] = np.nan
        w = w[:, :, :N_PX]
    if w.shape[2] == N_PX:
        torso = w[:, :, N_HEAD]
        no_torso = np.asarray(np.isnan(torso).all(axis=1), dtype=bool)
        # all-NaN rows give NaN: see below
        scale = _nanmedian_rows(torso) if np.isnan(torso).any() else np.median(torso, axis=1)
        # Only where the head-pose stream measures the turn: the simulator's windows
        # without a torso (keypoint dropouts) stay unscored, as they were before it.
        close_up = no_torso & ~np.isnan(pose[:, 0]) if pose is not None else no_torso & False
        if close_up.any():
            ears = TORSO_PER_EAR * _nanmedian_rows(w[close_up, :, 5])
            scale[close_up] = np.where(ears > 1.0, ears, np.nan)
        no_scale = np.asarray(np.isnan(scale), dtype=bool)
        w = w[:, :, :N_HEAD].copy()
        w[:, :, :6] /= scale[:, None, None]
    filled, valid = fill_gaps(w)
    usable = valid.mean(axis=1) >= min_valid_frac  # (n, 7)
    vel = np.diff(filled, axis=1)
    mean = seq_sum(vel) / vel.shape[1]
    std = np.sqrt(seq_sum((vel - mean[:, None, :]) ** 2) / vel.shape[1])
    stats = np.concatenate((vel.max(axis=1), vel.min(axis=1), std), axis=1)
    stats[~np.tile(usable, (1, len(STATS)))] = np.nan
    out = np.concatenate((stats, view_features(filled, pose)), axis=1)
    # the view features need both ears and the nose (the ear-to-nose features), except
    # a turn measured on the head-pose stream
    ears = usable[:, :4].all(axis=1) & usable[:, 5]
    out[~ears, N_PAPER + 3 :] = np.nan
    turn_ok = ears if pose is None else ears | ~np.isnan(pose[:, 0])
    out[~turn_ok, N_PAPER : N_PAPER + 3] = np.nan
    out[(usable.sum(axis=1) < min_features) | no_scale] = np.nan
    return out


def head_yaw_deg(filled: F64) -> F64:
    """Head yaw estimate in degrees from the ear-to-nose vectors, ``(..., 7)`` -> ``(...)``.

    The nose's offset from the midpoint of the ears, along the ear line, in half ear
    separations, is ``s = (d / r) tan(yaw)`` for a head with the ears ``r`` to each side
    of its centre and the nose ``d`` in front (7.5 and 10 cm); so ``yaw = atan(r s / d)``.
    Measured along the ear line it ignores roll, and pitch moves the nose across that
    line, not along it. Signed: > 0 is the nose toward the left ear (as labelled).
    With ``l = le - nose`` and ``r = re - nose``:
    ``s = -(|l|^2 - |r|^2) / |l - r|^2``.

    Seen from behind, the left ear is on the image's left (facing the camera, on its
    right): pose estimators label back views that way (mediapipe does on the real
    clips, with full confidence), and the nose they place between the ears then reads
    as a frontal face. Such a head is turned more than 90 deg away: ``180 - |yaw|``.
    """
    lx, ly, rx, ry = (filled[..., i] for i in range(4))
    with np.errstate(invalid="ignore", divide="ignore"):
        s = -(lx * lx + ly * ly - rx * rx - ry * ry) / ((lx - rx) ** 2 + (ly - ry) ** 2)
    yaw = np.degrees(np.arctan(EAR_OVER_NOSE * s))
    out: F64 = np.where(lx - rx < 0.0, np.copysign(180.0, yaw) - yaw, yaw)
    return out


def view_features(filled: F64, pose_off_axis_deg: F64 | None = None) -> F64:
    """Six direction features of filled windows ``(n, W, 7)`` -> ``(n, 6)``.

    ``pose_off_axis_deg`` ``(n, W)``, filled, NaN rows where a window has no head-pose
    stream: where given, the turn is measured on it (the face's angle from the camera,
    which a look down or up moves as much as a turn sideways) instead of ``|yaw|``.

    Yaw is :func:`head_yaw_deg`; turning toward the camera brings its magnitude down.
    Pitch is the ear-to-nose height (mean of both ears) in torso lengths (the ear
    separation would shrink with yaw): its value for a frontal face differs from person
    to person (about -0.01 to -0.15 on the real clips), so only its change inside the
    window is used; and a look down and a look back up are the same change seen from
    either end, so pitch tells how much the head moved, not which way.

    - ``head_yaw_end_deg``: ``|yaw|`` over the window's last tenth (3 samples of 30);
    - ``head_yaw_turn_deg``: the largest ``|yaw|`` before that, minus it (> 0: the head
      turned toward the camera);
    - ``head_yaw_fast_turn_deg``: the largest fall of ``|yaw|`` over a sixth of the
      window (0.33 s): how fast it turned;
    - ``pitch_excursion``: the largest distance of the pitch from its end value;
    - ``pitch_away_frac``: the fraction of samples further than :data:`PITCH_AWAY` from
      it (a nod is short, a look down held for a second is not);
    - ``pitch_fast_return``: the largest approach of the pitch to its end value over a
      sixth of the window.
    """
    length = filled.shape[1]
    tail = max(2, length // 10)
    lag = max(1, length // 6)
    yaw = np.abs(head_yaw_deg(filled))
    if pose_off_axis_deg is not None:
        yaw = np.where(np.isnan(pose_off_axis_deg[:, :1]), yaw, pose_off_axis_deg)
    # a running median of 3 drops one-sample flips of the ears (the estimator's
    # "abrupt, spurious changes" under occlusion), which would read as 50-80 deg turns
    yaw[:, 1:-1] = np.median(np.stack((yaw[:, :-2], yaw[:, 1:-1], yaw[:, 2:])), axis=0)
    yaw_end = seq_sum(yaw[:, -tail:]) / tail
    # A head does not turn MAX_YAW_STEP_DEG in one grid step (900 deg/s at 15 fps): such
    # a step is the estimator relabelling the skeleton (mediapipe mirrors a back view
    # into a front view in one frame) and re-settling, like a new track (windows.settling),
    # so turns count from 0.6 s (3/10 of the window) after the last such step.
    step = np.abs(np.diff(yaw, axis=1)) > MAX_YAW_STEP_DEG
    after = np.max(np.where(step, np.arange(1, length) + (3 * length) // 10, 0), axis=1)
    kept = np.where(np.arange(length)[None, :] >= after[:, None], yaw, -np.inf)
    turn = kept[:, :-tail].max(axis=1) - yaw_end
    fast = (kept[:, :-lag] - yaw[:, lag:]).max(axis=1)
    # nothing left before the end: no turn to measure
    turn, fast = np.where(np.isinf(turn), 0.0, turn), np.where(np.isinf(fast), 0.0, fast)
    pitch = 0.5 * (filled[:, :, 1] + filled[:, :, 3])
    pitch_end = seq_sum(pitch[:, -tail:]) / tail
    dev = np.abs(pitch - pitch_end[:, None])
    excursion = dev.max(axis=1)
    away = seq_sum((dev > PITCH_AWAY).astype(np.float64)) / length
    back = (dev[:, :-lag] - dev[:, lag:]).max(axis=1)
    return np.column_stack((yaw_end, turn, fast, excursion, away, back))
