"""Renderer speed against the floor any embree renderer pays: a bare cast of the same rays."""

from __future__ import annotations

import time

import numpy as np

from gem4d_lite.world.arm import default_arm
from gem4d_lite.world.episode import WorldConfig, make_episode, run_expert
from gem4d_lite.world.parts import episode_parts
from gem4d_lite.world.renderer import EpisodeRenderer, _build_scene
from gem4d_lite.world.tasks import get_task


def render_fps(repeats: int = 20, size: int = 64) -> tuple[float, float]:
    """(frames/s of EpisodeRenderer.render, frames/s of a bare embree cast of size*size rays per frame)
    on one pick-up episode's 9 frames."""
    config = WorldConfig()
    arm = default_arm()
    rng = np.random.default_rng([0, 0])
    layout, _, _, states = run_expert(get_task("pick_up_block"), rng, config, arm)
    joints = np.stack([s.joints for s in states])
    gripper = np.array([s.gripper for s in states])
    links = arm.link_poses(joints, gripper)
    parts, _ = episode_parts(layout, arm, rng)
    frames = config.num_frames
    eye = np.repeat(np.eye(4)[None], frames, 0)
    poses = {"room": eye, "table": eye, **{o.name: np.stack([s.object_poses[o.name] for s in states])
                                           for o in layout.objects},
             **{f"link/{n}": links[n] for n in arm.link_meshes}}
    episode = make_episode("pick_up_block", 0)
    renderer = EpisodeRenderer(parts, poses, episode.K, size, size)
    start = time.perf_counter()
    for _ in range(repeats):
        renderer.render(episode.world_T_cam)
    fps = repeats * frames / (time.perf_counter() - start)
    mesh = parts[0].mesh
    scene = _build_scene(mesh.vertices, mesh.faces)
    origins = np.zeros((frames * size * size, 3), np.float32)
    directions = np.random.default_rng(0).normal(size=(frames * size * size, 3)).astype(np.float32)
    start = time.perf_counter()
    for _ in range(repeats):
        scene.run(origins, directions, output=1)
    bare = repeats * frames / (time.perf_counter() - start)
    return fps, bare
