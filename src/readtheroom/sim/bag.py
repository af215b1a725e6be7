"""Write one simulated episode as a ROS 2 bag with the recordings writer.

Topics are the ZED-2i's and the robot's: JPEG RGB at 15 fps (frame ``i`` at
``t_s = i / 15``), 32FC1 depth at a reduced size and rate (``SimConfig.depth_scale``,
``depth_every``), /cmd_vel Twist at every frame, and café audio in 0.1 s chunks.
Messages are stored zstd-compressed: flat-shaded depth compresses about tenfold.
"""

from __future__ import annotations

import shutil
from pathlib import Path

from readtheroom.records import Twist
from readtheroom.sim.audio import cafe_audio, chunks
from readtheroom.sim.episode import SimulatedEpisode, rngs
from readtheroom.sim.render import Renderer
from readtheroom.sim.scenario import FPS, SimConfig


def write_bag(path: Path, sim: SimulatedEpisode, cfg: SimConfig) -> None:
    from readtheroom.recordings import BagWriter

    if path.exists():
        shutil.rmtree(path)
    for stale in path.parent.glob(f".{path.name}.*.tmp"):  # left by a killed run
        shutil.rmtree(stale, ignore_errors=True)
    r_render, r_audio = rngs(sim.plan.seed + 1, 2)
    renderer = Renderer(sim, r_render, cfg.depth_scale)
    audio = chunks(cafe_audio(sim.timeline, sim.plan.duration_s, r_audio))
    tl = sim.timeline
    a = 0
    with BagWriter(
        path,
        storage="mcap" if cfg.storage == "mcap" else "sqlite3",
        rgb_encoding="jpeg",
        depth_encoding="32FC1",
        jpeg_quality=cfg.jpeg_quality,
        compression="zstd",
    ) as w:
        for i in range(sim.plan.n_frames):
            t_s = i / FPS
            depth = renderer.depth(i) if i % cfg.depth_every == 0 else None
            w.write_frame(t_s, renderer.rgb(i), depth_m=depth)
            w.write_twist(
                t_s,
                Twist(
                    linear_x_mps=float(tl.cmd_linear_mps[i]),
                    angular_z_radps=float(tl.cmd_angular_radps[i]),
                ),
            )
            while a < len(audio) and audio[a][0] < t_s + 1.0 / FPS:
                w.write_audio(audio[a][0], audio[a][1])
                a += 1
