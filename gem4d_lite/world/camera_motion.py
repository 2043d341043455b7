"""Camera trajectories: a slow orbit around the table with a little hand-held jitter.

The relative motion between frames is what (R, T) in Eq. 1 describe, so it must not be
trivial: the azimuth drifts by several degrees over an episode, the elevation a little,
and eye and look-at point jitter by millimeters. `static` keeps the first pose.

The orbit's sweep is the SAME for every episode (+6 degrees of azimuth, counter-clockwise seen
from above), and only the start pose and the jitter are random. A world model sees only I_0 and
the instruction: with a random sweep direction the future camera path would be a coin flip that
no model can predict, and even a perfect sampler would track the table worse than "nothing
moves" (measured: the first world models plateaued below that floor). A fixed sweep keeps
(R, T) non-trivial and makes the camera path a function of the start pose, which I_0 shows.
`orbit_sweep_deg` = (low, high) with low < high and `random_sweep_sign=True` bring back the
random orbit.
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
    orbit_sweep_deg: tuple[float, float] = (6.0, 6.0)  # total azimuth change over the episode
    random_sweep_sign: bool = False  # True: the sweep goes either way (unpredictable from I_0)
    elevation_sweep_deg: float = 3.0
    jitter_m: float = 0.003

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
