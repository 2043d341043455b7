"""Which block (or target) does a rollout's gripper go for? The instructed one, another one, or none.

A rollout can fall short of the instructed motion in two ways that call for different levers: its
gripper heads for the right object but stops early, or it heads for another object of the same kind (a
block of another color: the instruction was not grounded). `went_for` tells them apart without a
tracker. It follows the gripper by color (`eval.part_motion.follow_part`, the largest magenta component)
and finds the object of the instructed one's kind (a block for the tasks that move one, a target for a
reach) whose frame-0 centroid the gripper comes nearest to in the true approach frame or the frame
before it. The approach frame is the true frame in which the real gripper is nearest where the
instructed object stood in frame 0 (the grasp of a lift, the first push of a slide, the last frame of a
reach); the frame before allows a rollout to arrive a frame early. Other frames do not count: on its
way down, and after the grasp, the gripper passes over other objects in the image. Objects stand still
until the gripper reaches them, so their frame-0 centroids, from the episode's instance masks, are where
a rollout's gripper must go. Nearer than ``APPROACH_PX`` to none of them: "none".
Pixels (u, v) = (column, row).
"""

from __future__ import annotations

import numpy as np

from gem4d_lite.eval.part_motion import follow_part, true_centroids
from gem4d_lite.world.episode import Episode

APPROACH_FRAMES = 2  # the true approach frame and the one before it
APPROACH_PX = 8.0  # the gripper's centroid within this of an object's: it went there (~5 px on true grasps)
INSTRUCTED, OTHER, NONE = "instructed", "other object", "none"  # how `choice_of` sorts a rollout
CHOICES = (INSTRUCTED, OTHER, NONE)


def instructed_object(episode: Episode) -> str:
    """The object the gripper must go to first: the block the task moves, else the target it reaches."""
    return episode.task_objects.get("block") or episode.task_objects["target"]


def candidates(episode: Episode) -> list[str]:
    """The scene objects of the instructed object's kind (``red_block`` -> every ``*_block``), it included."""
    kind = instructed_object(episode).rsplit("_", 1)[-1]
    return [name for name in episode.instance_names if name.endswith(f"_{kind}")]


def approach_frame(episode: Episode) -> int:
    """The true frame in which the real gripper is nearest the instructed object's frame-0 centroid (the last
    frame of a reach): the grasp of a lift, the first push of a slide."""
    if "block" not in episode.task_objects:
        return len(episode.instance) - 1
    gripper = true_centroids(episode.instance, episode.instance_names.index("gripper"))
    block = true_centroids(episode.instance[:1], episode.instance_names.index(instructed_object(episode)))
    distance = np.linalg.norm(gripper - block, axis=-1)
    return int(np.nanargmin(distance)) if np.isfinite(distance).any() else len(episode.instance) - 1


def went_for(frames: np.ndarray, episode: Episode, approach_px: float = APPROACH_PX) -> str:
    """The name of the `candidates` object whose frame-0 centroid the gripper in ``frames`` (F, H, W, 3)
    uint8 comes nearest to in the ``APPROACH_FRAMES`` frames that end at `approach_frame`, or ``NONE`` when
    it comes within ``approach_px`` of none there."""
    names = candidates(episode)
    starts = np.array([true_centroids(episode.instance[:1], episode.instance_names.index(n))[0] for n in names])
    gripper_start = true_centroids(episode.instance[:1], episode.instance_names.index("gripper"))[0]
    frame = approach_frame(episode)
    window = slice(max(1, frame - APPROACH_FRAMES + 1), frame + 1)
    gripper = follow_part(frames, "gripper", gripper_start, max_jump_px=None)[window]
    distance = np.linalg.norm(gripper[:, None] - starts[None], axis=-1)  # (frames, candidates); NaN: not seen
    if not np.isfinite(distance).any() or np.nanmin(distance) > approach_px:
        return NONE
    _, nearest = np.unravel_index(np.nanargmin(distance), distance.shape)
    return names[nearest]


def choice_of(frames: np.ndarray, episode: Episode) -> str:
    """One of ``CHOICES``: did the gripper in ``frames`` (F, H, W, 3) go for the instructed object?"""
    target = went_for(frames, episode)
    return target if target == NONE else INSTRUCTED if target == instructed_object(episode) else OTHER
