"""The camera orbit: the same +10 degree sweep in every episode (predictable from I_0), random start pose."""

import numpy as np

from gem4d_lite.world.camera_motion import LOOK_AT, CameraMotion, camera_trajectory


def _azimuths(world_T_cam: np.ndarray) -> np.ndarray:
    eye = world_T_cam[:, :3, 3] - LOOK_AT
    return np.degrees(np.arctan2(eye[:, 0], -eye[:, 1]))


def test_every_episode_sweeps_the_same_way():
    sweeps, starts = [], []
    for seed in range(20):
        az = _azimuths(camera_trajectory(np.random.default_rng(seed), 9))
        sweeps.append(az[-1] - az[0])
        starts.append(az[0])
    assert np.allclose(sweeps, 10.0, atol=0.3)  # the 0.5 mm jitter of eye and look-at point: ~0.1 deg
    assert abs(np.mean(sweeps) - 10.0) < 0.1
    assert np.ptp(starts) > 10.0  # the start pose is still random


def test_random_sweep_sign_brings_back_both_directions():
    motion = CameraMotion(orbit_sweep_deg=(4.0, 10.0), random_sweep_sign=True)
    sweeps = []
    for seed in range(20):
        az = _azimuths(camera_trajectory(np.random.default_rng(seed), 9, motion))
        sweeps.append(az[-1] - az[0])
    assert min(sweeps) < -3.0 and max(sweeps) > 3.0
