"""A split of episodes as dense arrays in memory (the training and validation clips).

Every model trains on the same fields of :class:`gem4d_lite.world.episode.Episode`; reading
thousands of .npz files each epoch would dominate a CPU run, so :func:`load_clips` reads a
built split once, keeps only what training and grading need, and caches it as one
``clips.npz`` next to the split (rebuilt when the split's index changes).

Fields (N clips, F frames, H x W pixels, P tracks):
    rgb (N, F, H, W, 3) uint8; depth (N, F, H, W) float16 meters; moving (N, F, H, W) bool
    (pixels of the arm, the gripper and every object that moves during the clip, the motion
    mask the teacher learns); moved_objects (N, F, H, W) bool (the same, objects only, without the
    arm and the gripper: where the manipulated block is, for the world model's ``object_weight``);
    gripper (N, F, H, W) bool (the gripper's pixels, moving or not: the end effector AIDS follows);
    cam0_T_cam (N, F, 4, 4) float32 (camera pose of frame f in the camera frame of frame 0;
    identity at f = 0); K (3, 3); tracks (N, F, P, 2) float32 and
    visible (N, F, P) bool (exact tracks, for grading); track_moving (N, P) bool (the track's surface
    point travels more than 5 mm in the world during the clip: arm, gripper, moved objects);
    instructions, tasks (N,) str; seeds (N,).
"""

from __future__ import annotations

import hashlib
import json
from dataclasses import dataclass
from pathlib import Path
from typing import Iterator

import numpy as np
from tqdm.auto import tqdm

from gem4d_lite.geometry.se3 import invert_pose
from gem4d_lite.world.dataset import open_dataset
from gem4d_lite.world.episode import Episode

CACHE_VERSION = 6
MOVING_TOLERANCE_M = 1e-3  # an object "moves" when its origin travels more than 1 mm in the clip
MOVING_TRACK_M = 5e-3  # a track "moves" when its surface point travels more than 5 mm in the clip


@dataclass
class Clips:
    """Dense arrays of a split (shapes in the module docstring)."""

    rgb: np.ndarray
    depth: np.ndarray
    moving: np.ndarray
    moved_objects: np.ndarray
    gripper: np.ndarray
    cam0_T_cam: np.ndarray
    K: np.ndarray
    tracks: np.ndarray
    visible: np.ndarray
    track_moving: np.ndarray
    instructions: np.ndarray
    tasks: np.ndarray
    seeds: np.ndarray

    def __len__(self) -> int:
        return self.rgb.shape[0]

    def fingerprint(self) -> str:
        """sha256 (hex) of every array: what a training run depends on (its resume state records it)."""
        digest = hashlib.sha256()
        for name, value in sorted(vars(self).items()):
            value = np.ascontiguousarray(value)
            digest.update(f"{name}{value.dtype}{value.shape}".encode())
            digest.update(value.tobytes() if value.dtype.kind not in "OU" else json.dumps(value.tolist()).encode())
        return digest.hexdigest()

    def subset(self, index) -> Clips:
        """The clips at ``index`` (a slice, an int array or a boolean mask)."""
        return Clips(**{name: (value if name == "K" else value[index]) for name, value in vars(self).items()})


def moving_mask(episode: Episode, objects_only: bool = False) -> np.ndarray:
    """(F, H, W) bool: pixels showing the arm, the gripper or an object that moves in the clip.

    The arm and the gripper count as moving only when their joints / opening change (in a static
    twin, ``make_episode(..., freeze_scene=True)``, nothing but the camera moves and the mask is empty).
    ``objects_only``: leave the arm and the gripper out (the moved blocks alone).
    """
    moving_names = set()
    if not objects_only and (np.ptp(episode.joints, axis=0).max() > 1e-6 or np.ptp(episode.gripper) > 1e-6):
        moving_names |= {"arm", "gripper"}
    for name, poses in episode.object_poses.items():
        if np.linalg.norm(poses[:, :3, 3] - poses[:1, :3, 3], axis=-1).max() > MOVING_TOLERANCE_M:
            moving_names.add(name)
    ids = [i for i, name in enumerate(episode.instance_names) if name in moving_names]
    return np.isin(episode.instance, ids)


def clip_arrays(episode: Episode) -> dict[str, np.ndarray]:
    """The per-clip arrays of one episode (no batch axis)."""
    cam0_T_world = invert_pose(episode.world_T_cam[0])
    return {
        "rgb": episode.rgb,
        "depth": episode.depth.astype(np.float16),
        "moving": moving_mask(episode),
        "moved_objects": moving_mask(episode, objects_only=True),
        "gripper": episode.instance == list(episode.instance_names).index("gripper"),
        "cam0_T_cam": (cam0_T_world[None] @ episode.world_T_cam).astype(np.float32),
        "tracks": episode.tracks.astype(np.float32),
        "visible": episode.visible,
        "track_moving": np.linalg.norm(episode.track_points - episode.track_points[:1], axis=-1).max(0)
        > MOVING_TRACK_M,
        "instructions": np.array(episode.instruction),
        "tasks": np.array(episode.task),
        "seeds": np.array(episode.seed),
    }


def clips_from_episodes(episodes: list[Episode]) -> Clips:
    """Stack episodes (all of one world config) into :class:`Clips`."""
    if not episodes:
        raise ValueError("clips_from_episodes needs at least one episode")
    return stack_clips(iter(episodes), len(episodes))


def stack_clips(episodes: Iterator[Episode], count: int) -> Clips:
    """:class:`Clips` of the first ``count`` episodes of an iterator, read one at a time: each episode's arrays go
    into stacks allocated once, and the episode is dropped, so memory holds the clips (about 0.3 MB each at 64x64),
    not the episodes (several times that). What ``np.stack`` of every episode's `clip_arrays` gives."""
    if count < 1:
        raise ValueError(f"stack_clips needs at least one episode, got count={count}")
    stacks: dict[str, np.ndarray] = {}
    strings: dict[str, list] = {}  # str fields: stacked at the end, as wide as their longest entry
    for i in range(count):
        episode = next(episodes, None)
        if episode is None:
            raise ValueError(f"stack_clips was asked for {count} episodes and got {i}")
        arrays = clip_arrays(episode)
        if i == 0:
            K = episode.K.astype(np.float32)
            stacks = {k: np.empty((count, *a.shape), a.dtype) for k, a in arrays.items() if a.dtype.kind != "U"}
            strings = {k: [] for k, a in arrays.items() if a.dtype.kind == "U"}
        for name, value in arrays.items():
            if name in strings:
                strings[name].append(value)
            else:
                stacks[name][i] = value
    return Clips(K=K, **stacks, **{name: np.stack(values) for name, values in strings.items()})


def load_clips(cache_dir: str | Path, split: str, static: bool = False, count: int | None = None,
               progress: bool = True) -> Clips:
    """The first ``count`` clips (default all) of a built split, through a ``clips.npz`` cache."""
    dataset = open_dataset(cache_dir, split, static=static)
    files = dataset.files if count is None else dataset.files[:count]
    if count is not None and len(files) < count:
        raise ValueError(f"{dataset.root} holds {len(dataset.files)} episodes, {count} requested; build more first")
    key = hashlib.sha256(json.dumps([CACHE_VERSION, [f.name for f in files]]).encode()).hexdigest()[:16]
    cache = dataset.root / f"clips_{key}.npz"
    if cache.exists():
        data = np.load(cache, allow_pickle=False)
        return Clips(**{name: data[name] for name in data.files})
    reading = (dataset[i] for i in tqdm(range(len(files)), desc=f"reading {dataset.root.name}", disable=not progress))
    clips = stack_clips(reading, len(files))
    tmp = cache.with_name(cache.name + ".tmp.npz")
    np.savez(tmp, **vars(clips))
    tmp.replace(cache)
    return clips
