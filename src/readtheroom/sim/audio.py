"""Café sound for the bag's audio topic: int16 mono 16 kHz, in 0.1 s chunks.

Pink background noise, a babble band (300-3000 Hz noise with a syllable-rate envelope),
occasional cup and cutlery clinks (decaying 2-5 kHz tones) and the robot's motor hum,
which rises with its speed.
"""

from __future__ import annotations

import numpy as np

from readtheroom.sim.timeline import Timeline

RATE_HZ = 16000
CHUNK_S = 0.1


def cafe_audio(tl: Timeline, duration_s: float, rng: np.random.Generator) -> np.ndarray:
    n = max(1, round(duration_s * RATE_HZ))
    f = np.fft.rfftfreq(n, 1.0 / RATE_HZ)
    spec = np.fft.rfft(rng.normal(size=n))
    pink = np.fft.irfft(spec / np.sqrt(np.maximum(f, 20.0)), n)
    band = np.fft.irfft(spec * ((f > 300) & (f < 3000)) * rng.normal(1, 0.1, len(f)), n)
    t = np.arange(n) / RATE_HZ
    env = 0.6 + 0.4 * np.sin(2 * np.pi * 4.0 * t + rng.uniform(0, 6)) * np.sin(
        2 * np.pi * 0.37 * t + rng.uniform(0, 6)
    )
    x = pink / (pink.std() + 1e-9) * 0.05 + band / (band.std() + 1e-9) * 0.04 * env
    for _ in range(rng.poisson(duration_s / 3.0)):
        t0 = rng.uniform(0, duration_s)
        i0 = int(t0 * RATE_HZ)
        m = min(n - i0, 3000)
        tt = np.arange(m) / RATE_HZ
        x[i0 : i0 + m] += 0.2 * np.sin(2 * np.pi * rng.uniform(2000, 5000) * tt) * np.exp(-tt * 40)
    speed = np.interp(t, tl.t_s, np.abs(tl.cmd_linear_mps) + 0.3 * np.abs(tl.cmd_angular_radps))
    x += 0.05 * speed * np.sin(2 * np.pi * 118.0 * t) + 0.02 * speed * np.sin(2 * np.pi * 236.0 * t)
    return np.asarray(np.clip(x * 32767 * 0.5, -32768, 32767).astype(np.int16))


def chunks(samples: np.ndarray) -> list[tuple[float, np.ndarray]]:
    step = int(CHUNK_S * RATE_HZ)
    return [(i / RATE_HZ, samples[i : i + step]) for i in range(0, len(samples), step)]
