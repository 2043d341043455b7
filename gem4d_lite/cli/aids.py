"""`gem4d-lite aids`, `aids-eval`, `aids-attribution` and `aids-depth`: AIDS on an episode, on held-out episodes,
per stage, on estimated depth."""

from __future__ import annotations

import argparse
import time
from pathlib import Path

from gem4d_lite.cli.checks import (CLIError, aids_output_bytes, check_float, check_in_dir, check_in_file, check_int,
                                   check_out_dir, check_out_file, check_sizes)
from gem4d_lite.checkpoints.provenance import stamp
from gem4d_lite.cli.output import OutputDir, command_line, json_text, write_json
from gem4d_lite.cli.world import add_allow_large
from gem4d_lite.world.tasks import TASKS

AIDS_EVAL_SEED_OFFSET = 1000  # aids-eval grades test seeds from SEED_START["test"] + 1000
MAX_FAULT_STRENGTH = 10.0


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
    from gem4d_lite.checkpoints.loaders import depth_function

    return depth_function()


def load_episode_arg(path: str | Path, arg: str = "--episode"):
    """The episode in `path`, or CLIError naming the file and what is wrong with it (damaged, malformed)."""
    from gem4d_lite.aids.pipeline import camera_problem
    from gem4d_lite.world.episode import load_episode

    check_in_file(path, arg)
    try:
        episode = load_episode(path)
    except (OSError, ValueError) as err:
        raise CLIError(f"argument {arg}: {err}") from err
    problem = camera_problem(episode.K, episode.world_T_cam[0])
    if problem:
        raise CLIError(f"argument {arg}: {path}: {problem}")
    return episode


def check_aids(args):
    """`aids`: fault, strength, --episode (read and checked), --out and the expected output sizes; the episode."""
    from gem4d_lite.aids.faults import FAULTS

    if args.fault not in FAULTS:
        raise CLIError(f"argument --fault: unknown fault {args.fault!r}; choose one of {', '.join(FAULTS)}")
    check_float("--strength", args.strength, 0.0, MAX_FAULT_STRENGTH)
    check_in_file(args.episode, "--episode")
    check_out_dir(args.out)
    episode = load_episode_arg(args.episode)
    F, H, W = episode.rgb.shape[:3]
    check_sizes(aids_output_bytes(W, H, F), args.allow_large)
    return episode


def cmd_aids(args) -> int:
    episode = check_aids(args)
    import numpy as np

    from gem4d_lite.eval.aids_evaluate import run_on_episode
    from gem4d_lite.eval.aids_readout import faulty_clip
    from gem4d_lite.viz.aids_meshcat import write_aids_html
    from gem4d_lite.viz.aids_rerun import log_aids

    report = run_on_episode(episode, _aids_config(args), args.fault, args.strength, keep_result=True,
                            depth_fn=_depth_fn(args))
    result = report.result
    arrays = {"trajectory": result.trajectory, "actions_joints": result.actions_joints,
              "actions_gripper": result.actions_gripper,
              "waypoints": result.waypoints.world_T_ee if result.waypoints is not None else None}
    summary = report.to_dict()
    summary.update({"stage": result.stage, "waypoint_labels": result.waypoints.labels if result.waypoints else [],
                    "kappa": result.kappa.tolist(), "config": _aids_config(args).to_dict()})
    seen = faulty_clip(episode, args.fault, args.strength) if args.fault != "none" else episode
    with OutputDir(args.out) as outputs:
        np.savez(outputs.stage("trajectory.npz"), **{k: v for k, v in arrays.items() if v is not None})
        outputs.stage("report.json").write_text(json_text(summary))
        log_aids(seen, result, outputs.stage("aids.rrd"), report=report,
                 episode=episode if seen is not episode else None)
        write_aids_html(episode, result, outputs.stage("aids.html"))
    verdict = "SUCCESS" if report.success else "FAILURE"
    print(f"{episode.task}: \"{episode.instruction}\" -> {verdict} (AIDS {result.status}"
          f"{': ' + result.reason if result.reason else ''})")
    if np.isfinite(report.translation_error).any():
        print(f"  median EE error {np.nanmedian(report.translation_error) * 1000:.1f} mm / "
              f"{np.degrees(np.nanmedian(report.rotation_error)):.1f} deg over {len(report.translation_error)} "
              f"frames, {report.seconds:.2f} s")
    else:
        print(f"  no EE pose recovered to compare with the truth, {report.seconds:.2f} s")
    for event in result.events:
        print("  event:", event)
    for path in outputs.final():
        print(f"  wrote {path}")
    return 0 if result.ok else 1


def cmd_aids_attribution(args) -> int:
    from gem4d_lite.world.dataset import SPLIT_SIZE

    check_int("--episodes", args.episodes, 1, SPLIT_SIZE)
    check_int("--rollout-episodes", args.rollout_episodes, 0, SPLIT_SIZE)
    check_float("--guidance", args.guidance, 0.0)
    check_in_dir(args.checkpoints, "--checkpoints")
    check_out_dir(args.out)
    from gem4d_lite.checkpoints.loaders import checkpoint_dir, depth_function
    from gem4d_lite.models.world_model import SHIPPED_GUIDANCE
    from gem4d_lite.eval.aids_attribution import (attribution_episodes, markdown, rollout_attribution, rollout_markdown,
                                                  run_attribution)

    start = time.perf_counter()
    depth_fn = depth_function()
    result = run_attribution(attribution_episodes(args.split, args.episodes), depth_fn)
    rollouts = None
    if args.rollout_episodes:
        guidance = SHIPPED_GUIDANCE if args.guidance is None else args.guidance
        rollouts = rollout_attribution(attribution_episodes(args.split, args.rollout_episodes),
                                       Path(args.checkpoints or checkpoint_dir()) / args.model, depth_fn,
                                       guidance=guidance)
    seconds = time.perf_counter() - start
    command = f"gem4d-lite aids-attribution --split {args.split} --episodes {args.episodes}"
    if rollouts is not None:
        command += f" --rollout-episodes {args.rollout_episodes} --model {args.model}"
        command += f" --guidance {args.guidance}" if args.guidance is not None else ""
        command += f" --checkpoints {args.checkpoints}" if args.checkpoints is not None else ""
    text = markdown(result, args.split, args.episodes, command, seconds)
    if rollouts is not None:
        text += rollout_markdown(rollouts, args.rollout_episodes)
        result["rollouts"] = rollouts
    with OutputDir(args.out) as outputs:
        outputs.stage("aids_attribution.md").write_text(text)
        outputs.stage("aids_attribution.json").write_text(json_text(stamp({
            "split": args.split, "per_task": args.episodes, "command": command, "seconds": round(seconds, 1),
            **result})))
    print(text)
    return 0


def cmd_aids_eval(args) -> int:
    from gem4d_lite.world.dataset import SEED_START, SPLIT_SIZE

    check_int("--episodes", args.episodes, 1, SPLIT_SIZE - AIDS_EVAL_SEED_OFFSET)
    check_int("--fault-episodes", args.fault_episodes, 0, args.episodes)
    check_out_dir(args.out)
    from gem4d_lite.eval.aids_evaluate import evaluate, fault_table, fault_table_markdown, task_table_markdown
    from gem4d_lite.aids.faults import FAULTS
    from gem4d_lite.world.episode import make_episode

    start = time.perf_counter()
    config = _aids_config(args)
    first = SEED_START["test"] + AIDS_EVAL_SEED_OFFSET
    episodes = [make_episode(t, first + i) for t in TASKS for i in range(args.episodes)]
    table, reports = evaluate(episodes, config, progress=True, depth_fn=_depth_fn(args))
    fault_eps = [ep for t in TASKS for ep in [e for e in episodes if e.task == t][: args.fault_episodes]]
    faults = fault_table(fault_eps, list(FAULTS), config, progress=True, depth_fn=_depth_fn(args))
    seconds = time.perf_counter() - start
    command = command_line(args)
    text = (f"# AIDS on true world videos\n\nHeld-out test episodes (seeds {first}...), "
            f"{args.episodes} per task; command: `{command}` ({seconds:.0f} s).\n\n"
            + task_table_markdown(table)
            + f"\n\n## Fault injection ({args.fault_episodes} episodes per task; success, median EE translation error)\n\n"
            + fault_table_markdown(faults) + "\n")
    with OutputDir(args.out) as outputs:
        outputs.stage("aids_table.md").write_text(text)
        outputs.stage("aids_table.json").write_text(json_text(stamp({
            "command": command, "true_video": table, "faults": faults, "episodes": [r.to_dict() for r in reports]})))
    print(text)
    return 0


def cmd_aids_depth(args) -> int:
    check_int("--per-task", args.per_task, 1)
    for stem in args.estimators or []:
        check_in_file(Path(stem).with_suffix(".json"), "--estimators")
    if args.out:
        check_out_file(args.out, "--out")
    from gem4d_lite.checkpoints.loaders import checkpoint_dir
    from gem4d_lite.eval.aids_depth import BEFORE_ISSUE_23, diagnose, diagnosis_episodes, summary_lines
    from gem4d_lite.eval.closed_loop import CLOSED_LOOP_AIDS

    episodes = diagnosis_episodes(args.split, args.per_task)
    results = []
    for stem in args.estimators or [str(checkpoint_dir() / "depth_estimator")]:
        result = diagnose(Path(stem), episodes, config=BEFORE_ISSUE_23 if args.no_shapes else CLOSED_LOOP_AIDS)
        results.append(result)
        print("\n".join(summary_lines(result, stem)))
    if args.out:
        write_json(args.out, results)
        print("wrote", args.out)
    return 0


def _aids_options(p: argparse.ArgumentParser) -> None:
    """--camera, --depth and the ablations of `aids` and `aids-eval`."""
    p.add_argument("--camera", choices=("estimated", "true"), default="estimated",
                   help="camera motion from the video (default) or the episode's true poses")
    p.add_argument("--depth", choices=("true", "estimator"), default="true",
                   help="the episode's depth (default) or the shipped evaluation depth estimator's")
    p.add_argument("--no-gate", action="store_true", help="ablation: no dual-criterion gate")
    p.add_argument("--no-fallback", action="store_true", help="ablation: no geometry-kinematics fallback")


def add_parsers(sub) -> None:
    """The `aids`, `aids-eval`, `aids-attribution` and `aids-depth` commands."""
    p = sub.add_parser("aids", help="extract actions from an episode's video with AIDS and replay them")
    p.add_argument("--episode", required=True, help="an episode.npz written by `gem4d-lite world`")
    p.add_argument("--out", default="aids_out")
    p.add_argument("--fault", default="none", help="inject an artifact first: blur, noise, drop, duplicate, "
                                                    "collapse, occlusion")
    p.add_argument("--strength", type=float, default=1.0, help=f"fault severity in [0, {MAX_FAULT_STRENGTH:g}]")
    add_allow_large(p)
    _aids_options(p)
    p.set_defaults(func=cmd_aids)

    p = sub.add_parser("aids-eval", help="AIDS success and pose error on held-out episodes + the fault table")
    p.add_argument("--episodes", type=int, default=25, help="episodes per task")
    p.add_argument("--fault-episodes", type=int, default=8, help="episodes per task in the fault table")
    p.add_argument("--out", default="results")
    _aids_options(p)
    p.set_defaults(func=cmd_aids_eval)

    p = sub.add_parser("aids-attribution", help="AIDS success per task when one stage's input is swapped for the "
                                                "truth (estimated depth and camera otherwise), + EE pose stats")
    p.add_argument("--split", choices=("val", "test"), default="val")
    p.add_argument("--episodes", type=int, default=8, help="episodes per task")
    p.add_argument("--rollout-episodes", type=int, default=0,
                   help="also the swaps on one world-model rollout of this many episodes per task")
    p.add_argument("--model", default="world_dynamic_s0", help="the world-model checkpoint of the rollouts")
    p.add_argument("--checkpoints", help="the folder of --model (default: tiny_data/checkpoints)")
    p.add_argument("--guidance", type=float, help="classifier-free guidance scale w of the rollouts (default: the "
                                                  "shipped models' scale)")
    p.add_argument("--out", default="results")
    p.set_defaults(func=cmd_aids_attribution)

    p = sub.add_parser("aids-depth", help="where AIDS fails on estimated instead of true depth: per depth estimator, "
                                          "successes, depth error and the failures by stage, on validation episodes")
    p.add_argument("--per-task", type=int, default=6, help="episodes per task")
    p.add_argument("--estimators", nargs="+", help="depth-estimator checkpoint stems (default: the shipped one)")
    p.add_argument("--out", help="also write the outcomes as JSON here")
    p.add_argument("--no-shapes", action="store_true", help="the method without the known-shape fits (no known-shape fits, "
                                                            "insertions or start anchoring)")
    p.add_argument("--split", choices=("val", "test"), default="val",
                   help="test: mini Table 2's test episodes (run once, at the end; never tune on them)")
    p.set_defaults(func=cmd_aids_depth)
