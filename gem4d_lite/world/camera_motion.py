"""Camera trajectories: a slow orbit around the table with a little hand-held jitter.

The relative motion between frames is what (R, T) in Eq. 1 describe, so it must not be
trivial: the azimuth sweeps 10 degrees over an episode (table points move ~3 px by the last of
9 frames at 64 x 64), the elevation drifts a little and eye and look-at point jitter by half a
millimeter. `static` keeps the first pose.

A world model sees only I_0 and the instruction, so every part of the camera path that I_0 does
not determine is a coin flip that even a perfect sampler gets wrong as often as not; a sampled
coin flip then tracks the table WORSE than "nothing moves" (two independent draws differ by more
than one draw differs from zero). Measured on this world: with a random sweep direction the first
world models plateaued at delta_avg 0.39 against a zero-motion floor of 0.456; with a fixed +6 deg
sweep but 3 mm of white per-frame jitter (~0.7 px, as large as the sweep itself over the first
frames) and a +-3 deg random elevation drift, a 5000-step model still sat at 0.449 against 0.460,
and its deterministic (zero-noise) sample at 0.50. So the sweep is the SAME for every episode
(+10 deg of azimuth, counter-clockwise seen from above), only the start pose is random, and the
unpredictable parts are kept below the tracking metric's finest threshold (0.25 px at 64 x 64).
`orbit_sweep_deg` = (low, high) with low < high, `random_sweep_sign=True`, a larger
`elevation_sweep_deg` and `jitter_m` bring the harder camera back.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from gem4d_lite.geometry.camera import look_at

LOOK_AT = np.array([0.0, 0.07, 0.03])


@dataclass(frozen=True)
class CameraMotion:
    mode: str = "orbit"  # "orbit" or "static"
    radius: tuple[float, float] = (0.60, 0.66)  # meters from the look-at point
    azimuth_deg: tuple[float, float] = (-12.0, 12.0)  # 0 = in front of the table (-y side)
    elevation_deg: tuple[float, float] = (48.0, 56.0)
    orbit_sweep_deg: tuple[float, float] = (10.0, 10.0)  # total azimuth change over the episode
    random_sweep_sign: bool = False  # True: the sweep goes either way (unpredictable from I_0)
    elevation_sweep_deg: float = 0.5  # the elevation drifts uniformly within +- this (degrees)
    jitter_m: float = 0.0005  # white per-frame noise of eye and look-at point (meters)

    def __post_init__(self):
        if self.mode not in ("orbit", "static"):
            raise ValueError(f"camera motion mode must be 'orbit' or 'static', got {self.mode!r}")


def camera_trajectory(rng: np.random.Generator, num_frames: int, motion: CameraMotion = CameraMotion()) -> np.ndarray:
    """world_T_cam (F, 4, 4) for one episode."""
    radius = rng.uniform(*motion.radius)
    azimuth = np.radians(rng.uniform(*motion.azimuth_deg))
    elevation = np.radians(rng.uniform(*motion.elevation_deg))
    sweep = np.radians(rng.uniform(*motion.orbit_sweep_deg))
    if motion.random_sweep_sign:
        sweep *= rng.choice([-1.0, 1.0])
    lift = np.radians(rng.uniform(-motion.elevation_sweep_deg, motion.elevation_sweep_deg))
    s = np.linspace(0.0, 1.0, num_frames)
    if motion.mode == "static":
        s = np.zeros(num_frames)
    az, el = azimuth + sweep * s, elevation + lift * s
    eyes = LOOK_AT + radius * np.stack([np.sin(az) * np.cos(el), -np.cos(az) * np.cos(el), np.sin(el)], -1)
    targets = np.repeat(LOOK_AT[None], num_frames, 0)
    if motion.mode == "orbit":
        eyes = eyes + rng.normal(0.0, motion.jitter_m, eyes.shape)
        targets = targets + rng.normal(0.0, motion.jitter_m, targets.shape)
    return np.stack([look_at(e, t) for e, t in zip(eyes, targets)])
