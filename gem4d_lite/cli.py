"""The `gem4d-lite` command line.

    gem4d-lite world --task pick_up_block --seed 0 --out demo_out/
    gem4d-lite dataset --split train --count 512 --out cache/ --workers 2
    gem4d-lite expert-stats --seeds 200
    gem4d-lite aids --episode demo_out/episode.npz --out aids_out/
    gem4d-lite aids-eval --episodes 25 --fault-episodes 8 --out results/
    gem4d-lite train all                       # rebuild every shipped checkpoint
    gem4d-lite train world-model --variant dynamic --seed 0 --steps 3000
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


def _aids_config(args):
    from gem4d_lite.aids.config import AIDSConfig

    changes = {}
    if getattr(args, "no_gate", False):
        changes["gate"] = {"enabled": False}
    if getattr(args, "no_fallback", False):
        changes["pose"] = {"fallback": False}
    return AIDSConfig(camera_source=args.camera, depth_source=args.depth).with_(**changes)


def _depth_fn(args):
    """The shipped evaluation depth estimator as AIDS's depth, when --depth estimator."""
    if args.depth != "estimator":
        return None
    from gem4d_lite.train.loaders import depth_function

    return depth_function()


def cmd_aids(args) -> int:
    import numpy as np

    from gem4d_lite.aids.evaluate import run_on_episode
    from gem4d_lite.viz.aids_views import log_aids, write_aids_html
    from gem4d_lite.world.episode import load_episode

    episode = load_episode(args.episode)
    report = run_on_episode(episode, _aids_config(args), args.fault, args.strength, keep_result=True,
                            depth_fn=_depth_fn(args))
    result = report.result
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    arrays = {"trajectory": result.trajectory, "actions_joints": result.actions_joints,
              "actions_gripper": result.actions_gripper,
              "waypoints": result.waypoints.world_T_ee if result.waypoints is not None else None}
    np.savez(out / "trajectory.npz", **{k: v for k, v in arrays.items() if v is not None})
    summary = report.to_dict()
    summary.update({"stage": result.stage, "waypoint_labels": result.waypoints.labels if result.waypoints else [],
                    "kappa": result.kappa.tolist(), "config": _aids_config(args).to_dict()})
    (out / "report.json").write_text(json.dumps(summary, indent=1))
    written = [out / "trajectory.npz", out / "report.json"]
    written.append(log_aids(episode, result, out / "aids.rrd", report=report))
    written.append(write_aids_html(episode, result, out / "aids.html"))
    verdict = "SUCCESS" if report.success else "FAILURE"
    print(f"{episode.task}: \"{episode.instruction}\" -> {verdict} (AIDS {result.status}"
          f"{': ' + result.reason if result.reason else ''})")
    print(f"  median EE error {np.nanmedian(report.translation_error) * 1000:.1f} mm / "
          f"{np.degrees(np.nanmedian(report.rotation_error)):.1f} deg over {len(report.translation_error)} frames, "
          f"{report.seconds:.2f} s")
    for event in result.events:
        print("  event:", event)
    for path in written:
        print(f"  wrote {path}")
    return 0 if result.ok else 1


def cmd_aids_eval(args) -> int:
    from gem4d_lite.aids.evaluate import (evaluate, fault_table, fault_table_markdown, task_table_markdown)
    from gem4d_lite.aids.faults import FAULTS
    from gem4d_lite.world.dataset import SEED_START
    from gem4d_lite.world.episode import make_episode

    start = time.perf_counter()
    config = _aids_config(args)
    episodes = [make_episode(t, SEED_START["test"] + 1000 + i) for t in TASKS for i in range(args.episodes)]
    table, reports = evaluate(episodes, config, progress=True, depth_fn=_depth_fn(args))
    fault_eps = [ep for t in TASKS for ep in [e for e in episodes if e.task == t][: args.fault_episodes]]
    faults = fault_table(fault_eps, list(FAULTS), config, progress=True, depth_fn=_depth_fn(args))
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    seconds = time.perf_counter() - start
    text = (f"# AIDS on true world videos\n\nHeld-out test episodes (seeds {SEED_START['test'] + 1000}...), "
            f"{args.episodes} per task; command: `gem4d-lite aids-eval --episodes {args.episodes} "
            f"--fault-episodes {args.fault_episodes}` ({seconds:.0f} s).\n\n"
            + task_table_markdown(table)
            + f"\n\n## Fault injection ({args.fault_episodes} episodes per task; success, median EE translation error)\n\n"
            + fault_table_markdown(faults) + "\n")
    (out / "aids_table.md").write_text(text)
    (out / "aids_table.json").write_text(json.dumps({"true_video": table, "faults": faults,
                                                     "episodes": [r.to_dict() for r in reports]}, indent=1))
    print(text)
    return 0


def cmd_train(args) -> int:
    from gem4d_lite.train import recipes

    common = {"quick": args.quick, "progress": not args.no_progress, "device": args.device}
    defaults = {"vae": 2000, "teacher": 1500, "depth": 600, "world-model": recipes.WORLD_STEPS,
                "all": recipes.WORLD_STEPS}
    steps = args.steps or (recipes.QUICK_STEPS if args.quick and args.model != "all" else defaults[args.model])
    start = time.perf_counter()
    if args.model == "all":
        recipes.rebuild_all(args.cache, args.out, world_steps=steps, only=args.only, **common)
        return 0
    recipes.ensure_data(args.cache, quick=args.quick)
    if args.model == "vae":
        path = recipes.train_vae(args.cache, args.out, steps=steps, **common)
    elif args.model == "teacher":
        path = recipes.train_teacher(args.cache, args.out, args.flavor, steps=steps, **common)
    elif args.model == "depth":
        path = recipes.train_depth_estimator(args.cache, args.out, steps=steps, **common)
    else:
        snapshots = {} if args.snapshot_every is None else {"snapshot_every": args.snapshot_every}
        overrides = {k: v for k, v in (("alpha", args.alpha), ("mask_ratio", args.mask_ratio),
                                        ("mid_block", args.mid_block)) if v is not None}
        path = recipes.train_world_model(args.cache, args.out, args.variant, args.seed, steps=steps,
                                         name=args.name, **snapshots, **overrides, **common)
    print(f"wrote {path} in {time.perf_counter() - start:.0f} s")
    return 0


def cmd_eval(args) -> int:
    from gem4d_lite.eval.protocol import ProtocolConfig
    from gem4d_lite.eval.tables import QUICK, run_table

    if args.table == 2:
        return _eval_table2(args)
    if args.quick:
        config = QUICK
    else:
        config = ProtocolConfig(episodes=args.episodes, k=args.k, steps=args.steps,
                                reference_clips=args.reference_clips)
    variants = tuple(v for v in args.variants.split(",") if v) if args.variants else None
    command = _command_line(args)
    probe_clips = args.probe_clips if args.probe_clips is not None else (16 if args.quick else 64)
    result = run_table(args.table, args.cache, args.out, config, variants, checkpoints=args.checkpoints,
                       progress=not args.no_progress, command=command, max_seeds=_max_seeds(args),
                       probe_clip_count=probe_clips)
    print(result["markdown"])
    print(f"wrote {Path(args.out) / f'table{args.table}.md'} and .json in {result['seconds']:.0f} s")
    return 0


def _command_line(args) -> str:
    """The command as typed, quoted so that it can be pasted back into a shell (for the results files)."""
    import shlex

    return shlex.join(["gem4d-lite", *args.argv])


def cmd_investigate(args) -> int:
    from gem4d_lite.eval.investigation import STUDIES, investigate
    from gem4d_lite.eval.protocol import ProtocolConfig

    if args.list:
        for title, settings in STUDIES.items():
            print(f"{title}: {settings}")
        return 0
    config = ProtocolConfig(episodes=args.episodes, k=args.k, steps=args.steps, reference_clips=args.reference_clips)
    titles = [t.strip() for t in args.only.split(";")] if args.only else None
    result = investigate(args.cache, args.out, titles, config, checkpoints=args.checkpoints,
                         progress=not args.no_progress, command=_command_line(args))
    print(result["markdown"])
    print(f"wrote {Path(args.out) / 'investigation.md'} and .json in {result['seconds']:.0f} s")
    return 0


def _max_seeds(args) -> int | None:
    """How many training seeds of each variant to grade: --max-seeds, 1 with --quick, else all."""
    return args.max_seeds if args.max_seeds is not None else (1 if args.quick else None)


def _eval_table2(args) -> int:
    from gem4d_lite.eval.task_success import TABLE2_VARIANTS, SuccessConfig, run_table2

    if args.quick:
        config = SuccessConfig(episodes_per_task=2, k=1, steps=10)
    else:
        config = SuccessConfig(episodes_per_task=max(1, args.episodes // 4), k=args.k, steps=args.steps)
    variants = tuple(v for v in args.variants.split(",") if v) if args.variants else TABLE2_VARIANTS
    result = run_table2(args.out, config, variants, checkpoints=args.checkpoints, progress=not args.no_progress,
                        command=_command_line(args), max_seeds=_max_seeds(args))
    print(result["markdown"])
    print(f"wrote {Path(args.out) / 'table2.md'} and .json in {result['seconds']:.0f} s")
    return 0


def cmd_demo(args) -> int:
    from dataclasses import replace

    import numpy as np
    from types import SimpleNamespace

    from tqdm.auto import tqdm

    from gem4d_lite.eval.closed_loop import closed_loop
    from gem4d_lite.train.loaders import depth_function, load_vae, load_world_model, world_model_stem
    from gem4d_lite.viz.aids_views import log_aids, write_aids_html
    from gem4d_lite.world.dataset import SEED_START
    from gem4d_lite.world.episode import make_episode

    start = time.perf_counter()
    bar = tqdm(total=4, desc="demo", disable=args.no_progress)
    bar.set_postfix_str("held-out episode")
    episode = make_episode(args.task, SEED_START["test"] + DEMO_SEED_OFFSET + args.seed)
    bar.update()
    bar.set_postfix_str(f"world model {args.variant}")
    video, config, _ = load_world_model(world_model_stem(args.variant, args.model_seed))
    vae, depth_fn = load_vae(), depth_function()
    bar.update()
    bar.set_postfix_str("rollout, AIDS, replay")
    run = closed_loop(episode, video, vae, config.tokenizer(), depth_fn, noise_seed=args.noise_seed)
    bar.update()
    bar.set_postfix_str("recordings")
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    result = run.report.result
    summary = {**run.summary(), "variant": args.variant, "model_seed": args.model_seed, "noise_seed": args.noise_seed}
    (out / "report.json").write_text(json.dumps(summary, indent=1))
    seen = SimpleNamespace(rgb=run.generated, depth=run.depth)
    arrays = {"true_rgb": episode.rgb, "generated_rgb": run.generated, "estimated_depth": run.depth,
              "expert_world_T_ee": episode.world_T_ee}
    if result.trajectory is not None:
        arrays["aids_world_T_ee"] = result.trajectory
    np.savez_compressed(out / "rollout.npz", **arrays)
    written = [out / "report.json", out / "rollout.npz",
               log_aids(seen, result, out / "recording.rrd", report=run.report, episode=episode,
                        recording_name="gem4d_lite_demo"),
               write_aids_html(replace(episode, rgb=run.generated, depth=run.depth), result, out / "scene.html")]
    bar.update()
    bar.close()
    verdict = "SUCCESS" if run.report.success else "FAILURE"
    print(f"{episode.task} (test seed {episode.seed}): \"{episode.instruction}\"")
    print(f"  world model {args.variant} (seed {args.model_seed}): rollout PSNR {run.rollout['psnr_db']:.2f} dB, "
          f"tracking delta_avg {run.rollout['tracking_delta_avg']:.3f}")
    print(f"  AIDS on the rollout (estimated depth and camera): {run.report.status}"
          f"{': ' + run.report.reason if run.report.reason else ''}; median EE error against the expert "
          f"{summary['median_ee_translation_error_m'] * 1000:.1f} mm")
    print(f"  replayed in the simulator: {verdict}")
    for path in written:
        print(f"  wrote {path}")
    print(f"  {time.perf_counter() - start:.1f} s; open the recording with `rerun {out / 'recording.rrd'}` and the "
          f"scene in a browser")
    return 0


def cmd_bench(args) -> int:
    from gem4d_lite.bench.suite import as_json, format_table, run_bench

    rows = run_bench(skip_tests=args.skip_tests, progress=not args.no_progress)
    print(format_table(rows))
    if args.out:
        Path(args.out).parent.mkdir(parents=True, exist_ok=True)
        Path(args.out).write_text(json.dumps(as_json(rows), indent=1))
        print(f"wrote {args.out}")
    return 0


DEMO_SEED_OFFSET = 900_000  # demo episodes: test-split seeds far from those the tables grade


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

    def aids_options(p):
        p.add_argument("--camera", choices=("estimated", "true"), default="estimated",
                       help="camera motion from the video (default) or the episode's true poses")
        p.add_argument("--depth", choices=("true", "estimator"), default="true",
                       help="the episode's depth (default) or the shipped evaluation depth estimator's")
        p.add_argument("--no-gate", action="store_true", help="ablation: no dual-criterion gate")
        p.add_argument("--no-fallback", action="store_true", help="ablation: no geometry-kinematics fallback")

    p = sub.add_parser("aids", help="extract actions from an episode's video with AIDS and replay them")
    p.add_argument("--episode", required=True, help="an episode.npz written by `gem4d-lite world`")
    p.add_argument("--out", default="aids_out")
    p.add_argument("--fault", default="none", help="inject an artifact first: blur, noise, drop, duplicate, "
                                                    "collapse, occlusion")
    p.add_argument("--strength", type=float, default=1.0)
    aids_options(p)
    p.set_defaults(func=cmd_aids)

    p = sub.add_parser("aids-eval", help="AIDS success and pose error on held-out episodes + the fault table")
    p.add_argument("--episodes", type=int, default=25, help="episodes per task")
    p.add_argument("--fault-episodes", type=int, default=8, help="episodes per task in the fault table")
    p.add_argument("--out", default="results")
    aids_options(p)
    p.set_defaults(func=cmd_aids_eval)

    p = sub.add_parser("demo", help="a held-out instruction -> world-model rollout -> AIDS -> replay, with recordings")
    p.add_argument("--task", choices=TASKS, default="reach_target")
    p.add_argument("--seed", type=int, default=0, help="which held-out episode of the task")
    p.add_argument("--variant", default="dynamic", help="world model: none, dep, static, dynamic, repa")
    p.add_argument("--model-seed", type=int, default=0, help="training seed of the world model")
    p.add_argument("--noise-seed", type=int, default=0, help="seed of the rollout noise")
    p.add_argument("--out", default="demo_out")
    p.add_argument("--no-progress", action="store_true")
    p.set_defaults(func=cmd_demo)

    p = sub.add_parser("bench", help="speed of every part, printed as ratios measured side by side in one run")
    p.add_argument("--skip-tests", action="store_true", help="leave out the test suite and notebooks (~5 min)")
    p.add_argument("--out", help="also write the table as JSON here")
    p.add_argument("--no-progress", action="store_true")
    p.set_defaults(func=cmd_bench)

    p = sub.add_parser("eval", help="mini Table 1 / Table 3: grade shipped world models on held-out test episodes")
    p.add_argument("--table", type=int, choices=(1, 2, 3), default=1,
                   help="1: none, repa, dynamic (+ none at equal compute); 2: task success of AIDS on true videos "
                        "and rollouts; 3: none, dep, static, dynamic")
    p.add_argument("--variants", help="comma-separated variants instead of the table's")
    p.add_argument("--episodes", type=int, default=32, help="held-out test episodes (table 2: split over the tasks)")
    p.add_argument("--k", type=int, default=4, help="generations per episode and model")
    p.add_argument("--steps", type=int, default=20, help="sampler steps (Heun)")
    p.add_argument("--reference-clips", type=int, default=128, help="real test clips FVD-lite compares against")
    p.add_argument("--checkpoints", help="where the world models and graders are (default: tiny_data/checkpoints)")
    p.add_argument("--max-seeds", type=int, help="grade only the first N training seeds of each variant")
    p.add_argument("--probe-clips", type=int, help="validation clips for the m_t probes (default 64, quick 16; 0: none)")
    p.add_argument("--cache", default="cache", help="where the test episodes are built")
    p.add_argument("--out", default="results")
    p.add_argument("--quick", action="store_true", help="8 episodes, k = 1, 10 steps, one seed per variant")
    p.add_argument("--no-progress", action="store_true")
    p.set_defaults(func=cmd_eval)

    from gem4d_lite.eval.investigation import DEFAULT as STUDY_DEFAULT

    p = sub.add_parser("investigate", help="one-factor studies of the recipe (alpha, m_t block, mask ratio, teacher "
                                           "layer, data size, time distribution, width), trained and graded on "
                                           "validation beside the shipped seeds")
    p.add_argument("--only", help="';'-separated study titles (see --list)")
    p.add_argument("--list", action="store_true", help="print the studies and exit")
    p.add_argument("--episodes", type=int, default=STUDY_DEFAULT.episodes, help="graded validation episodes")
    p.add_argument("--k", type=int, default=STUDY_DEFAULT.k, help="generations per episode and model")
    p.add_argument("--steps", type=int, default=STUDY_DEFAULT.steps, help="sampler steps (Heun)")
    p.add_argument("--reference-clips", type=int, default=STUDY_DEFAULT.reference_clips,
                   help="validation clips (after the graded ones) FVD-lite compares against")
    p.add_argument("--checkpoints", help="shipped checkpoints (default: tiny_data/checkpoints)")
    p.add_argument("--cache", default="cache", help="dataset cache; the studies are trained into cache/studies")
    p.add_argument("--out", default="results")
    p.add_argument("--no-progress", action="store_true")
    p.set_defaults(func=cmd_investigate)

    from gem4d_lite.train.world_model_job import VARIANTS

    p = sub.add_parser("train", help="train a model (or `all`: rebuild every shipped checkpoint)")
    p.add_argument("model", choices=("vae", "teacher", "depth", "world-model", "all"))
    p.add_argument("--cache", default="cache", help="dataset cache (built when missing)")
    p.add_argument("--out", default=str(Path("tiny_data") / "checkpoints"), help="where checkpoints are written")
    p.add_argument("--steps", type=int, help="optimizer steps (default: the shipped recipe's)")
    p.add_argument("--flavor", choices=("dynamic", "static"), default="dynamic", help="teacher: which one")
    p.add_argument("--variant", choices=VARIANTS, default="none", help="world-model: which variant")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--alpha", type=float, help="world-model: weight of L_geo")
    p.add_argument("--mask-ratio", type=float, help="world-model: fraction of masked geometry tokens")
    p.add_argument("--mid-block", type=int, help="world-model: the block whose output is m_t")
    p.add_argument("--snapshot-every", type=int, default=None,
                   help="world-model: steps between intermediate checkpoints, kept in the cache for learning "
                        "curves (default: the recipe's 500; 0: none). Every trainer also keeps a resume state "
                        "there, so a killed run continues where it stopped when started again")
    p.add_argument("--name", help="world-model: checkpoint name (default world_<variant>_s<seed>)")
    p.add_argument("--only", nargs="+", help="all: rebuild only these checkpoints")
    p.add_argument("--quick", action="store_true", help="a few clips and 3 steps per model (a smoke run)")
    p.add_argument("--device", default="cpu", help="torch device to train on, e.g. cuda")
    p.add_argument("--no-progress", action="store_true")
    p.set_defaults(func=cmd_train)
    return parser


def main(argv: list[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    args = build_parser().parse_args(argv)
    args.argv = argv
    try:
        return args.func(args)
    except (ValueError, FileNotFoundError) as err:
        print(f"gem4d-lite: error: {err}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
