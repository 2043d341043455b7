"""`gem4d-lite world`, `dataset` and `expert-stats`: episodes of the toy world."""

from __future__ import annotations

import argparse
import time

from gem4d_lite.cli.checks import (LARGE_OUTPUT_BYTES, MAX_SEED, CLIError, check_int, check_out_dir, check_out_file,
                                   check_sizes, world_output_bytes)
from gem4d_lite.cli.output import OutputDir, size_text, write_json
from gem4d_lite.world.tasks import TASKS


def _world_config(args):
    from gem4d_lite.world.camera_motion import CameraMotion
    from gem4d_lite.world.episode import WorldConfig

    return WorldConfig(width=args.width, height=args.height, num_frames=args.frames, num_tracks=args.tracks,
                       camera=CameraMotion(mode="static" if args.static_camera else "orbit"))


def _add_world_options(p: argparse.ArgumentParser) -> None:
    p.add_argument("--width", type=int, default=64)
    p.add_argument("--height", type=int, default=64)
    p.add_argument("--frames", type=int, default=9)
    p.add_argument("--tracks", type=int, default=256)
    p.add_argument("--static-camera", action="store_true", help="keep the camera still")
    add_allow_large(p)


def add_allow_large(p: argparse.ArgumentParser) -> None:
    p.add_argument("--allow-large", action="store_true",
                   help=f"write outputs expected over {LARGE_OUTPUT_BYTES // 1_000_000} MB (refused without it)")


def check_world_options(args) -> None:
    """The world config options: resolution in [16, 1024], frames in [2, 256], tracks in [1, 65536]."""
    for arg, value in (("--width", args.width), ("--height", args.height)):
        if not 16 <= value <= 1024:
            raise CLIError(f"argument {arg}: bad resolution: must be an integer in [16, 1024], got {value}")
    check_int("--frames", args.frames, 2, 256)
    check_int("--tracks", args.tracks, 1, 65536)


def check_world(args) -> None:
    """`world`: seed, world options, --out, and the expected size of the outputs."""
    check_int("--seed", args.seed, 0, MAX_SEED)
    check_world_options(args)
    check_out_dir(args.out)
    check_sizes(world_output_bytes(args.width, args.height, args.frames, args.tracks), args.allow_large)


def cmd_world(args) -> int:
    check_world(args)
    from gem4d_lite.viz.meshcat_scene import write_scene_html
    from gem4d_lite.viz.rerun_log import log_episode
    from gem4d_lite.world.episode import make_episode, save_episode

    start = time.perf_counter()
    episode = make_episode(args.task, args.seed, _world_config(args))
    made = time.perf_counter() - start
    with OutputDir(args.out) as outputs:
        save_episode(episode, outputs.stage("episode.npz"))
        log_episode(episode, outputs.stage("episode.rrd"))
        write_scene_html(episode, outputs.stage("scene.html"))
    paths = dict(zip(("episode", "rerun", "meshcat"), outputs.final()))
    print(f"{episode.task} (seed {episode.seed}): \"{episode.instruction}\"")
    print(f"  {episode.num_frames} frames of {episode.rgb.shape[2]}x{episode.rgb.shape[1]}, "
          f"{episode.tracks.shape[1]} tracks ({episode.visible.mean():.0%} visible), generated in {made:.2f} s")
    for kind, path in paths.items():
        print(f"  {kind:8s} {path}  ({size_text(path)})")
    print(f"open the recording with `rerun {paths['rerun']}`, the 3D scene with a browser: {paths['meshcat']}")
    return 0


def cmd_dataset(args) -> int:
    from gem4d_lite.world.dataset import SPLIT_SIZE

    check_int("--count", args.count, 1, SPLIT_SIZE)
    check_int("--workers", args.workers, 1, 256)
    check_world_options(args)
    check_out_dir(args.out)
    check_sizes({"each episode .npz": world_output_bytes(args.width, args.height, args.frames, args.tracks)[
        "episode.npz"]}, args.allow_large)
    from gem4d_lite.world.dataset import build_dataset

    start = time.perf_counter()
    ds = build_dataset(args.split, args.count, args.out, _world_config(args), workers=args.workers)
    print(f"{len(ds)} {args.split} episodes in {ds.root} ({time.perf_counter() - start:.1f} s)")
    return 0


def cmd_expert_stats(args) -> int:
    from gem4d_lite.world.dataset import SPLIT_SIZE

    check_int("--seeds", args.seeds, 1, SPLIT_SIZE)
    if args.json:
        check_out_file(args.json, "--json")
    from gem4d_lite.world.expert_stats import measure_expert

    rows = {}
    for task in args.tasks:
        stats = measure_expert(task, range(args.seeds), progress=True)
        rows[task] = {"counts": stats.counts, "execution_success_rate": stats.execution_success_rate,
                      "first_attempt_success_rate": stats.first_attempt_success_rate}
        print(f"{task:24s} execution success {stats.execution_success_rate:6.1%}  outcomes {stats.counts}")
    if args.json:
        write_json(args.json, rows)
    return 0


def add_parsers(sub) -> None:
    """The `world`, `dataset` and `expert-stats` commands."""
    p = sub.add_parser("world", help="generate one episode; write episode.npz, episode.rrd and scene.html")
    p.add_argument("--task", choices=TASKS, default="pick_up_block")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--out", default="demo_out")
    _add_world_options(p)
    p.set_defaults(func=cmd_world)

    p = sub.add_parser("dataset", help="build (or reuse) a cached split of episodes")
    p.add_argument("--split", choices=("train", "val", "test"), default="train")
    p.add_argument("--count", type=int, default=512)
    p.add_argument("--out", default="cache")
    p.add_argument("--workers", type=int, default=1)
    _add_world_options(p)
    p.set_defaults(func=cmd_dataset)

    p = sub.add_parser("expert-stats", help="success rate of the scripted expert per task")
    p.add_argument("--seeds", type=int, default=200)
    p.add_argument("--tasks", nargs="+", choices=TASKS, default=list(TASKS))
    p.add_argument("--json", help="also write the numbers to this JSON file")
    p.set_defaults(func=cmd_expert_stats)
