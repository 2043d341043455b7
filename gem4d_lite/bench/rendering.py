"""Renderer speed against the floor any embree renderer pays: a bare cast of as many rays.

`render_fps` times `EpisodeRenderer.render` on one pick-up episode's 9 frames and, in the same
run, a bare embree cast of size * size rays per frame (random directions from the origin into
the 12-triangle room box: embreex's per-ray loop and nothing else). The two are measured in
alternating rounds and the medians are returned, so that load from other processes on the
machine hits both alike; their ratio is the renderer's speed figure (goal: >= 0.40 at 64x64).
`render_breakdown` splits one (warm) render into its stages (seconds per render); `first_render_seconds`
times the first render of a fresh renderer, which also builds its textures' lookup grids.

    python -m gem4d_lite.bench.rendering      # ratio, both absolute numbers, the breakdown
"""

from __future__ import annotations

import statistics
import time
from dataclasses import dataclass

import numpy as np

from gem4d_lite.world.arm import default_arm
from gem4d_lite.world.episode import WorldConfig, make_episode, run_expert
from gem4d_lite.world.parts import episode_parts
from gem4d_lite.world.raycast import build_scene
from gem4d_lite.world.renderer import EpisodeRenderer
from gem4d_lite.world.tasks import get_task
from gem4d_lite.world.textures import BlobTexture


@dataclass
class RenderSpeed:
    """Frames/s of the renderer and of the bare cast, one value per round, and the median ratio."""

    render_fps: list[float]
    bare_fps: list[float]

    @property
    def ratio(self) -> float:
        return statistics.median(r / b for r, b in zip(self.render_fps, self.bare_fps))


def bench_renderer(size: int = 64) -> tuple[EpisodeRenderer, np.ndarray]:
    """The renderer of pick_up_block seed 0's scene at size x size pixels and its cameras world_T_cam (F, 4, 4)."""
    config = WorldConfig()
    arm = default_arm()
    rng = np.random.default_rng([0, 0])
    layout, _, _, states = run_expert(get_task("pick_up_block"), rng, config, arm)
    joints = np.stack([s.joints for s in states])
    gripper = np.array([s.gripper for s in states])
    links = arm.link_poses(joints, gripper)
    parts, _ = episode_parts(layout, arm, rng)
    eye = np.repeat(np.eye(4)[None], config.num_frames, 0)
    poses = {"room": eye, "table": eye, **{o.name: np.stack([s.object_poses[o.name] for s in states])
                                           for o in layout.objects},
             **{f"link/{n}": links[n] for n in arm.link_meshes}}
    episode = make_episode("pick_up_block", 0)
    return EpisodeRenderer(parts, poses, episode.K, size, size), episode.world_T_cam


def _frames_per_second(fn, repeats: int, frames: int) -> float:
    start = time.perf_counter()
    for _ in range(repeats):
        fn()
    return repeats * frames / (time.perf_counter() - start)


def measure_render_speed(repeats: int = 20, size: int = 64, rounds: int = 3) -> RenderSpeed:
    """Alternate `rounds` rounds of `repeats` renders and `repeats` bare casts of as many rays."""
    renderer, world_T_cam = bench_renderer(size)
    frames = renderer.num_frames
    mesh = renderer.parts[0].mesh
    scene = build_scene(mesh.vertices, mesh.faces)
    origins = np.zeros((frames * size * size, 3), np.float32)
    directions = np.random.default_rng(0).normal(size=(frames * size * size, 3)).astype(np.float32)
    renderer.render(world_T_cam)  # warm: caches, allocator
    speed = RenderSpeed([], [])
    for _ in range(rounds):
        speed.render_fps.append(_frames_per_second(lambda: renderer.render(world_T_cam), repeats, frames))
        speed.bare_fps.append(_frames_per_second(lambda: scene.run(origins, directions, output=1), repeats, frames))
    return speed


def render_fps(repeats: int = 20, size: int = 64) -> tuple[float, float]:
    """(frames/s of EpisodeRenderer.render, frames/s of a bare embree cast of size*size rays per frame)
    on one pick-up episode's 9 frames: medians of 3 alternating rounds."""
    speed = measure_render_speed(repeats, size)
    return statistics.median(speed.render_fps), statistics.median(speed.bare_fps)


def first_render_seconds(size: int = 64, rounds: int = 3) -> float:
    """Median seconds of a fresh renderer's first render (fresh textures: their lookup grids are built during it),
    what an episode's generation pays once."""
    times = []
    for _ in range(rounds):
        renderer, world_T_cam = bench_renderer(size)
        start = time.perf_counter()
        renderer.render(world_T_cam)
        times.append(time.perf_counter() - start)
    return statistics.median(times)


class _Timed:
    """Stands in for an embree scene (or a blob texture's `weight`) and adds the seconds of its calls to a stage."""

    def __init__(self, target, method: str, seconds: dict[str, float], stage: str):
        self._call, self._seconds, self._stage = getattr(target, method), seconds, stage

    def __call__(self, *args, **kwargs):
        start = time.perf_counter()
        out = self._call(*args, **kwargs)
        self._seconds[self._stage] += time.perf_counter() - start
        return out

    def run(self, *args, **kwargs):
        return self(*args, **kwargs)


def render_breakdown(renderer: EpisodeRenderer, world_T_cam: np.ndarray, repeats: int = 10) -> dict[str, float]:
    """Seconds per render spent in: embree on the static parts, embree on the moving parts, the blob-texture
    lookups (`BlobTexture.weight`: nearest blob and its weight), and everything else (numpy: ray set-up, merging,
    shading, packing). The renderer is warm: its textures' lookup grids are built by the first render."""
    seconds = {"embree, static parts": 0.0, "embree, moving parts": 0.0, "texture lookups": 0.0}
    static = [s for s in (renderer._inner_scene, renderer._enclosure_scene) if s is not None]
    moving = [renderer.parts[i] for i in renderer.moving_parts]
    textures = [p.texture for p in renderer.parts if isinstance(p.texture, BlobTexture)]
    saved = [s.scene for s in static], [p._scene for p in moving]
    try:
        for s in static:
            s.scene = _Timed(s.scene, "run", seconds, "embree, static parts")
        for p in moving:
            p._scene = _Timed(p.embree_scene(), "run", seconds, "embree, moving parts")
        for t in textures:
            t.weight = _Timed(t, "weight", seconds, "texture lookups")
        start = time.perf_counter()
        for _ in range(repeats):
            renderer.render(world_T_cam)
        total = time.perf_counter() - start
    finally:
        for s, scene in zip(static, saved[0]):
            s.scene = scene
        for p, scene in zip(moving, saved[1]):
            p._scene = scene
        for t in textures:
            del t.weight
    per_render = {k: v / repeats for k, v in seconds.items()}
    per_render["other (numpy)"] = total / repeats - sum(per_render.values())
    return {"total": total / repeats, **per_render}


def main() -> None:
    speed = measure_render_speed()
    print("round  render frames/s  bare cast frames/s  ratio")
    for k, (r, b) in enumerate(zip(speed.render_fps, speed.bare_fps)):
        print(f"{k:5d}  {r:15.1f}  {b:18.1f}  {r / b:5.3f}")
    print(f"median ratio {speed.ratio:.3f} (goal >= 0.40)")
    print(f"first render of a fresh renderer (textures' grids built): {first_render_seconds() * 1e3:.1f} ms")
    renderer, world_T_cam = bench_renderer()
    renderer.render(world_T_cam)
    stages = render_breakdown(renderer, world_T_cam)
    total = stages.pop("total")
    print(f"one render of {renderer.num_frames} frames: {total * 1e3:.1f} ms")
    for name, value in stages.items():
        print(f"  {name:22s} {value * 1e3:6.2f} ms  {100 * value / total:5.1f} %")
    embree = stages["embree, static parts"] + stages["embree, moving parts"]
    floor = embree + stages["texture lookups"]
    print(f"ratio if only embree and the texture lookups took time: {speed.ratio * total / floor:.2f}; "
          f"if only embree: {speed.ratio * total / embree:.2f}")


if __name__ == "__main__":
    main()
