"""The `gem4d-lite` command line.

    gem4d-lite world --task pick_up_block --seed 0 --out demo_out/
    gem4d-lite dataset --split train --count 512 --out cache/ --workers 2
    gem4d-lite expert-stats --seeds 200
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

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


def cmd_world(args) -> int:
    from gem4d_lite.viz.meshcat_scene import write_scene_html
    from gem4d_lite.viz.rerun_log import log_episode
    from gem4d_lite.world.episode import make_episode, save_episode

    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    start = time.perf_counter()
    episode = make_episode(args.task, args.seed, _world_config(args))
    made = time.perf_counter() - start
    paths = {
        "episode": save_episode(episode, out / "episode.npz"),
        "rerun": log_episode(episode, out / "episode.rrd"),
        "meshcat": write_scene_html(episode, out / "scene.html"),
    }
    print(f"{episode.task} (seed {episode.seed}): \"{episode.instruction}\"")
    print(f"  {episode.num_frames} frames of {episode.rgb.shape[2]}x{episode.rgb.shape[1]}, "
          f"{episode.tracks.shape[1]} tracks ({episode.visible.mean():.0%} visible), generated in {made:.2f} s")
    for kind, path in paths.items():
        print(f"  {kind:8s} {path}  ({path.stat().st_size / 1024:.0f} KiB)")
    print(f"open the recording with `rerun {paths['rerun']}`, the 3D scene with a browser: {paths['meshcat']}")
    return 0


def cmd_dataset(args) -> int:
    from gem4d_lite.world.dataset import build_dataset

    start = time.perf_counter()
    ds = build_dataset(args.split, args.count, args.out, _world_config(args), workers=args.workers)
    print(f"{len(ds)} {args.split} episodes in {ds.root} ({time.perf_counter() - start:.1f} s)")
    return 0


def cmd_expert_stats(args) -> int:
    from gem4d_lite.world.expert_stats import measure_expert

    rows = {}
    for task in args.tasks:
        stats = measure_expert(task, range(args.seeds), progress=True)
        rows[task] = {"counts": stats.counts, "execution_success_rate": stats.execution_success_rate,
                      "first_attempt_success_rate": stats.first_attempt_success_rate}
        print(f"{task:24s} execution success {stats.execution_success_rate:6.1%}  outcomes {stats.counts}")
    if args.json:
        Path(args.json).write_text(json.dumps(rows, indent=1))
    return 0


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="gem4d-lite", description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="command", required=True)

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
    return parser


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        return args.func(args)
    except (ValueError, FileNotFoundError) as err:
        print(f"gem4d-lite: error: {err}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
