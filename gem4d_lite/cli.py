"""The `gem4d-lite` command line.

    gem4d-lite world --task pick_up_block --seed 0 --out demo_out/
    gem4d-lite dataset --split train --count 512 --out cache/ --workers 2
    gem4d-lite expert-stats --seeds 200
    gem4d-lite aids --episode demo_out/episode.npz --out aids_out/
    gem4d-lite aids-eval --episodes 25 --fault-episodes 8 --out results/
    gem4d-lite aids-attribution --split val --episodes 8 --out results/
    gem4d-lite train all                       # rebuild every shipped checkpoint
    gem4d-lite train world-model --variant dynamic --seed 0 --steps 3000

Every command checks its arguments and its output folder before it does any work; a bad
argument or input (see docs/bad_inputs.md) is one line `gem4d-lite: error: ...` on stderr and
exit status 2, never a traceback (GEM4D_LITE_TRACEBACK=1 shows it). Outputs are written under
temporary names and moved into place together at the end, and an --out folder the command
created is removed again when it fails, so nothing half-written is left behind. JSON outputs
never hold NaN or Infinity: such a value is written as null with a "<key>_null_reason" beside it.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import shutil
import sys
import time
import zipfile
import zlib
from pathlib import Path

from gem4d_lite.world.tasks import TASKS

LARGE_OUTPUT_BYTES = 50_000_000  # an output expected above this needs --allow-large
DEMO_SEED_OFFSET = 900_000  # demo episodes: test-split seeds far from those the tables grade
AIDS_EVAL_SEED_OFFSET = 1000  # aids-eval grades test seeds from SEED_START["test"] + 1000
MAX_SEED = 2**63 - 1


class CLIError(Exception):
    """A bad argument or input: `main` prints it as one line `gem4d-lite: error: ...` and exits 2."""


# ------------------------------------------------------------------------------ checks


def check_int(arg: str, value: int | None, low: int, high: int | None = None) -> None:
    """CLIError unless `value` (when given) is an integer in [low, high]."""
    if value is None:
        return
    if high is not None and not low <= value <= high:
        raise CLIError(f"argument {arg}: must be an integer in [{low}, {high}], got {value}")
    if value < low:
        raise CLIError(f"argument {arg}: must be an integer >= {low}, got {value}")


def check_float(arg: str, value: float | None, low: float | None = None, high: float | None = None) -> None:
    """CLIError unless `value` (when given) is finite and in [low, high]."""
    if value is None:
        return
    if not math.isfinite(value):
        raise CLIError(f"argument {arg}: must be a finite number, got {value}")
    if (low is not None and value < low) or (high is not None and value > high):
        bounds = f"[{low}, {high}]" if low is not None and high is not None else (
            f">= {low}" if low is not None else f"<= {high}")
        raise CLIError(f"argument {arg}: must lie in {bounds}, got {value}")


def _first_existing(path: Path) -> Path:
    while not os.path.lexists(path) and path != path.parent:
        path = path.parent
    return path


def check_out_dir(path: str | Path, arg: str = "--out") -> Path:
    """The output folder `path`, checked without creating it: a writable folder, or creatable in one."""
    path = Path(path)
    if os.path.lexists(path) and not path.is_dir():
        raise CLIError(f"argument {arg}: {path} exists and is not a directory")
    existing = _first_existing(path)
    if not existing.is_dir():
        raise CLIError(f"argument {arg}: cannot create {path}: {existing} is not a directory")
    if not os.access(existing, os.W_OK | os.X_OK):
        raise CLIError(f"argument {arg}: {existing} is not writable")
    return path


def check_out_file(path: str | Path, arg: str) -> Path:
    """The output file `path`, checked without creating it: not a folder, in a writable (or creatable) folder."""
    path = Path(path)
    if path.is_dir():
        raise CLIError(f"argument {arg}: {path} is a directory, expected a file name")
    check_out_dir(path.parent, arg)
    return path


def check_in_file(path: str | Path, arg: str) -> Path:
    """The input file `path`: it exists, is a file and is readable."""
    path = Path(path)
    if not path.exists():
        raise CLIError(f"argument {arg}: {path} does not exist")
    if not path.is_file():
        raise CLIError(f"argument {arg}: {path} is not a file")
    if not os.access(path, os.R_OK):
        raise CLIError(f"argument {arg}: {path} is not readable")
    return path


def check_in_dir(path: str | Path | None, arg: str) -> None:
    """CLIError unless `path` (when given) is an existing folder."""
    if path is not None and not Path(path).is_dir():
        raise CLIError(f"argument {arg}: {path} is not a directory")


def check_sizes(expected: dict[str, int], allow_large: bool) -> None:
    """CLIError (or, with --allow-large, a warning on stderr) for outputs expected over LARGE_OUTPUT_BYTES."""
    large = {name: size for name, size in expected.items() if size > LARGE_OUTPUT_BYTES}
    if not large:
        return
    sizes = ", ".join(f"{name} about {size / 1e6:.0f} MB" for name, size in large.items())
    if not allow_large:
        raise CLIError(f"outputs over {LARGE_OUTPUT_BYTES / 1e6:.0f} MB expected ({sizes}); "
                       f"pass --allow-large to write them, or lower --width/--height/--frames/--tracks")
    print(f"gem4d-lite: warning: writing large outputs ({sizes})", file=sys.stderr)


def world_output_bytes(width: int, height: int, frames: int, tracks: int) -> dict[str, int]:
    """Upper estimates (bytes) of the files `world` writes, fitted on measured ones.

    scene.html and episode.rrd hold every frame's point cloud and images, so they grow with
    width * height * frames; episode.rrd also holds the track trails (tracks * frames^2).
    """
    pixels = width * height * frames
    return {"episode.npz": 3 * pixels + 10 * tracks * frames + 15_000,
            "episode.rrd": 16 * pixels + 8 * tracks * frames + 3 * tracks * frames * (frames + 1) + 300_000,
            "scene.html": 32 * pixels + 35 * tracks * frames + 8_000 * frames + 1_000_000}


def aids_output_bytes(width: int, height: int, frames: int) -> dict[str, int]:
    """Upper estimates (bytes) of aids.rrd (every frame) and aids.html (the frame-0 point cloud)."""
    return {"aids.rrd": 4 * width * height * frames + 300_000, "aids.html": 32 * width * height + 1_000_000}


# ------------------------------------------------------------------------------ outputs


class OutputDir:
    """An output folder whose files are staged under temporary names and moved into place together.

        with OutputDir(out) as outputs:
            save(..., outputs.stage("report.json"))

    On success every staged file is moved (os.replace) to its name. On failure (any exception,
    Ctrl-C included) the staged files are deleted and the folder is removed again when this
    block created it, so a failed command leaves nothing behind.
    """

    def __init__(self, path: str | Path):
        self.path = Path(path)
        self.staged: list[tuple[Path, Path]] = []
        self.created: Path | None = None

    def __enter__(self) -> "OutputDir":
        top = self.path
        while not os.path.lexists(top.parent) and top.parent != top:
            top = top.parent
        self.created = None if os.path.lexists(self.path) else top
        self.path.mkdir(parents=True, exist_ok=True)
        return self

    def stage(self, name: str) -> Path:
        """A temporary path in the folder for the file `name` (same suffix; moved to `name` on success)."""
        final = self.path / name
        tmp = self.path / f".{final.stem}.partial-{os.getpid()}{final.suffix}"
        self.staged.append((tmp, final))
        return tmp

    def final(self) -> list[Path]:
        """The names the staged files get."""
        return [final for _, final in self.staged]

    def __exit__(self, exc_type, exc, tb) -> bool:
        if exc_type is None:
            try:
                for tmp, final in self.staged:
                    os.replace(tmp, final)
                return False
            except BaseException:
                self._clean_up()
                raise
        self._clean_up()
        return False

    def _clean_up(self) -> None:
        for tmp, _ in self.staged:
            tmp.unlink(missing_ok=True)
        if self.created is not None:
            shutil.rmtree(self.created, ignore_errors=True)


def _json_safe(value, reasons: dict[str, str], key: str = ""):
    """(value with NaN / inf replaced by None and numpy types made plain, why it was replaced or "")."""
    if hasattr(value, "tolist") and not isinstance(value, (str, bytes)):
        value = value.tolist()  # numpy arrays and scalars
    if isinstance(value, float) and not math.isfinite(value):
        return None, reasons.get(key, "was NaN" if math.isnan(value) else f"was {value}")
    if isinstance(value, dict):
        out = {}
        for k, v in value.items():
            clean, why = _json_safe(v, reasons, str(k))
            out[k] = clean
            if why and f"{k}_null_reason" not in value:
                out[f"{k}_null_reason"] = why
        return out, ""
    if isinstance(value, (list, tuple)):
        items = [_json_safe(v, reasons, key) for v in value]
        bad = [i for i, (v, why) in enumerate(items) if why and v is None]
        why = reasons.get(key, f"entries {bad} were NaN or infinite") if bad else ""
        return [v for v, _ in items], why
    return value, ""


def json_text(obj, reasons: dict[str, str] | None = None) -> str:
    """Strict JSON of `obj`: every NaN / inf becomes null with a "<key>_null_reason" beside it.

    `reasons` maps a key to the reason to write when its value is not finite (default: "was NaN").
    """
    clean, _ = _json_safe(obj, reasons or {})
    return json.dumps(clean, indent=1, allow_nan=False)


def write_json(path: str | Path, obj, reasons: dict[str, str] | None = None) -> Path:
    """Write `json_text(obj, reasons)` to `path`, under a temporary name first (nothing torn is left behind)."""
    path = Path(path)
    text = json_text(obj, reasons)
    with OutputDir(path.parent) as outputs:
        outputs.stage(path.name).write_text(text)
    return path


def _size(path: Path) -> str:
    return f"{path.stat().st_size / 1024:.0f} KiB"


# ------------------------------------------------------------------------------ commands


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
    _add_allow_large(p)


def _add_allow_large(p: argparse.ArgumentParser) -> None:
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
        print(f"  {kind:8s} {path}  ({_size(path)})")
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


MAX_FAULT_STRENGTH = 10.0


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

    from gem4d_lite.aids.evaluate import run_on_episode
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
    check_out_dir(args.out)
    from gem4d_lite.checkpoints.loaders import depth_function
    from gem4d_lite.eval.aids_attribution import (attribution_episodes, markdown, rollout_attribution, rollout_markdown,
                                                  run_attribution)

    start = time.perf_counter()
    depth_fn = depth_function()
    result = run_attribution(attribution_episodes(args.split, args.episodes), depth_fn)
    rollouts = None
    if args.rollout_episodes:
        from gem4d_lite.checkpoints.loaders import checkpoint_dir

        rollouts = rollout_attribution(attribution_episodes(args.split, args.rollout_episodes),
                                       checkpoint_dir() / args.model, depth_fn)
    seconds = time.perf_counter() - start
    command = (f"gem4d-lite aids-attribution --split {args.split} --episodes {args.episodes}"
               + (f" --rollout-episodes {args.rollout_episodes} --model {args.model}" if rollouts else ""))
    text = markdown(result, args.split, args.episodes, command, seconds)
    if rollouts:
        text += rollout_markdown(rollouts, args.rollout_episodes)
        result["rollouts"] = rollouts
    with OutputDir(args.out) as outputs:
        outputs.stage("aids_attribution.md").write_text(text)
        outputs.stage("aids_attribution.json").write_text(json_text({"split": args.split, "per_task": args.episodes,
                                                                     "command": command, "seconds": round(seconds, 1),
                                                                     **result}))
    print(text)
    return 0


def cmd_aids_eval(args) -> int:
    from gem4d_lite.world.dataset import SEED_START, SPLIT_SIZE

    check_int("--episodes", args.episodes, 1, SPLIT_SIZE - AIDS_EVAL_SEED_OFFSET)
    check_int("--fault-episodes", args.fault_episodes, 0, args.episodes)
    check_out_dir(args.out)
    from gem4d_lite.aids.evaluate import evaluate, fault_table, fault_table_markdown, task_table_markdown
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
    text = (f"# AIDS on true world videos\n\nHeld-out test episodes (seeds {first}...), "
            f"{args.episodes} per task; command: `gem4d-lite aids-eval --episodes {args.episodes} "
            f"--fault-episodes {args.fault_episodes}` ({seconds:.0f} s).\n\n"
            + task_table_markdown(table)
            + f"\n\n## Fault injection ({args.fault_episodes} episodes per task; success, median EE translation error)\n\n"
            + fault_table_markdown(faults) + "\n")
    with OutputDir(args.out) as outputs:
        outputs.stage("aids_table.md").write_text(text)
        outputs.stage("aids_table.json").write_text(json_text({"true_video": table, "faults": faults,
                                                               "episodes": [r.to_dict() for r in reports]}))
    print(text)
    return 0


def check_train(args) -> None:
    """`train`: numbers in range, --cache and --out usable."""
    check_int("--steps", args.steps, 1)
    check_int("--seed", args.seed, 0, MAX_SEED)
    check_float("--alpha", args.alpha, 0.0)
    check_float("--mask-ratio", args.mask_ratio, 0.0, 1.0)
    check_int("--mid-block", args.mid_block, 0)
    check_int("--snapshot-every", args.snapshot_every, 0)
    check_out_dir(args.cache, "--cache")
    check_out_dir(args.out)


def cmd_train(args) -> int:
    check_train(args)
    from gem4d_lite.studies import recipes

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


def check_grading(args) -> None:
    """`eval` / `investigate`: counts >= 1, --checkpoints an existing folder, --cache and --out usable."""
    for arg in ("episodes", "k", "steps", "reference_clips"):
        check_int(f"--{arg.replace('_', '-')}", getattr(args, arg), 1)
    check_int("--max-seeds", getattr(args, "max_seeds", None), 1)
    check_int("--probe-clips", getattr(args, "probe_clips", None), 0)
    check_in_dir(args.checkpoints, "--checkpoints")
    check_out_dir(args.cache, "--cache")
    check_out_dir(args.out)


def cmd_eval(args) -> int:
    check_grading(args)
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
    from gem4d_lite.eval.protocol import ProtocolConfig
    from gem4d_lite.studies.investigation import STUDIES, investigate

    if args.list:
        for title, settings in STUDIES.items():
            print(f"{title}: {settings}")
        return 0
    check_grading(args)
    config = ProtocolConfig(episodes=args.episodes, k=args.k, steps=args.steps, reference_clips=args.reference_clips)
    titles = [t.strip() for t in args.only.split(";")] if args.only else None
    result = investigate(args.cache, args.out, titles, config, checkpoints=args.checkpoints,
                         progress=not args.no_progress, command=_command_line(args))
    print(result["markdown"])
    print(f"wrote {Path(args.out) / 'investigation.md'} and .json in {result['seconds']:.0f} s")
    return 0


def cmd_levers(args) -> int:
    from gem4d_lite.studies.levers import LEVERS, run_levers

    if args.list:
        for title, settings in LEVERS.items():
            print(f"{title}: {settings}")
        return 0
    for arg in ("episodes", "budget_steps"):
        check_int(f"--{arg.replace('_', '-')}", getattr(args, arg), 1)
    check_in_dir(args.checkpoints, "--checkpoints")
    check_out_dir(args.cache, "--cache")
    check_out_dir(args.out)
    titles = [t.strip() for t in args.only.split(";")] if args.only else None
    result = run_levers(args.cache, args.out, titles, episodes=args.episodes, budget_steps=args.budget_steps,
                        checkpoints=args.checkpoints, quick=args.quick, progress=not args.no_progress,
                        command=_command_line(args))
    print(result["markdown"])
    print(f"wrote {Path(args.out) / 'levers.md'} and .json in {result['seconds']:.0f} s")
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


def shipped_world_models(root: Path | None = None) -> dict[str, list[int]]:
    """variant -> training seeds of the world-model checkpoints in `root` (default tiny_data/checkpoints)."""
    import re

    from gem4d_lite.paths import tiny_data_dir

    root = root or tiny_data_dir() / "checkpoints"
    found: dict[str, list[int]] = {}
    for path in sorted(root.glob("world_*_s*.json")):
        match = re.fullmatch(r"world_(.+)_s(\d+)\.json", path.name)
        if match:
            found.setdefault(match.group(1), []).append(int(match.group(2)))
    return {v: sorted(seeds) for v, seeds in sorted(found.items())}


def check_demo(args) -> None:
    """`demo`: a held-out test seed, a shipped world model, seeds >= 0 and --out usable (nothing loaded yet)."""
    from gem4d_lite.world.dataset import SEED_START, SPLIT_SIZE

    last = SPLIT_SIZE - DEMO_SEED_OFFSET - 1
    first_seed = SEED_START["test"] + DEMO_SEED_OFFSET
    if not 0 <= args.seed <= last:
        raise CLIError(f"argument --seed: must be in [0, {last}] (the demo's held-out episodes are test seeds "
                       f"{first_seed}..{first_seed + last}), got {args.seed}")
    check_int("--model-seed", args.model_seed, 0)
    check_int("--noise-seed", args.noise_seed, 0, 2**32 - 1)
    models = shipped_world_models()
    if args.model_seed not in models.get(args.variant, []):
        shipped = "; ".join(f"{v} seeds {', '.join(map(str, s))}" for v, s in models.items())
        raise CLIError(f"argument --variant/--model-seed: no shipped world model world_{args.variant}_s"
                       f"{args.model_seed} (shipped: {shipped})")
    check_out_dir(args.out)


def cmd_demo(args) -> int:
    check_demo(args)
    from dataclasses import replace

    import numpy as np
    from types import SimpleNamespace

    from tqdm.auto import tqdm

    from gem4d_lite.checkpoints.loaders import depth_function, load_vae, load_world_model, world_model_stem
    from gem4d_lite.eval.closed_loop import closed_loop
    from gem4d_lite.viz.aids_meshcat import write_aids_html
    from gem4d_lite.viz.aids_rerun import log_aids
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
    result = run.report.result
    summary = {**run.summary(), "variant": args.variant, "model_seed": args.model_seed, "noise_seed": args.noise_seed}
    reasons = {"median_ee_translation_error_m": "AIDS recovered no EE pose to compare with the expert's",
               "median_ee_rotation_error_deg": "AIDS recovered no EE pose to compare with the expert's"}
    seen = SimpleNamespace(rgb=run.generated, depth=run.depth)
    arrays = {"true_rgb": episode.rgb, "generated_rgb": run.generated, "estimated_depth": run.depth,
              "expert_world_T_ee": episode.world_T_ee}
    if result.trajectory is not None:
        arrays["aids_world_T_ee"] = result.trajectory
    with OutputDir(args.out) as outputs:
        outputs.stage("report.json").write_text(json_text(summary, reasons))
        np.savez_compressed(outputs.stage("rollout.npz"), **arrays)
        log_aids(seen, result, outputs.stage("recording.rrd"), report=run.report, episode=episode,
                 recording_name="gem4d_lite_demo")
        write_aids_html(replace(episode, rgb=run.generated, depth=run.depth), result, outputs.stage("scene.html"))
    bar.update()
    bar.close()
    verdict = "SUCCESS" if run.report.success else "FAILURE"
    error = summary["median_ee_translation_error_m"]
    error_text = f"{error * 1000:.1f} mm" if math.isfinite(error) else "n/a (no EE pose recovered)"
    print(f"{episode.task} (test seed {episode.seed}): \"{episode.instruction}\"")
    print(f"  world model {args.variant} (seed {args.model_seed}): rollout PSNR {run.rollout['psnr_db']:.2f} dB, "
          f"tracking delta_avg {run.rollout['tracking_delta_avg']:.3f}")
    print(f"  AIDS on the rollout (estimated depth and camera): {run.report.status}"
          f"{': ' + run.report.reason if run.report.reason else ''}; median EE error against the expert "
          f"{error_text}")
    print(f"  replayed in the simulator: {verdict}{table2_context(args.variant, args.model_seed, episode.task)}")
    for path in outputs.final():
        print(f"  wrote {path}")
    out = Path(args.out)
    print(f"  {time.perf_counter() - start:.1f} s; open the recording with `rerun {out / 'recording.rrd'}` and the "
          f"scene in a browser")
    return 0


def table2_context(variant: str, model_seed: int, task: str, table: Path | None = None) -> str:
    """'' or "; this model succeeds on N % of the test table's <task> rollouts (all tasks: M %; AIDS on the
    true videos with the same depth: K %)", read from results/table2.json, so that one demo's verdict reads
    as what it is: a draw from that rate."""
    from gem4d_lite.paths import REPO_ROOT

    path = table or REPO_ROOT / "results" / "table2.json"
    try:
        rows = json.loads(path.read_text())["rows"]
        row = rows[variant]
        rates = {k: v[row["seeds"].index(model_seed)] for k, v in row["per_seed"].items()}
        ceiling = rows["true video, estimated depth"]["per_seed"][task][0]
    except (OSError, ValueError, KeyError, IndexError):
        return ""  # no table for this model (a user's own checkpoint, or a checkout without results/)
    return (f" (this model succeeds on {rates[task]:.0%} of the test table's {task} rollouts, {rates['all']:.0%} "
            f"over all tasks; AIDS on the true videos with the same estimated depth: {ceiling:.0%}; "
            f"results/table2.md)")


def cmd_bench(args) -> int:
    if args.out:
        check_out_file(args.out, "--out")
    from gem4d_lite.bench.suite import as_json, format_table, run_bench

    rows = run_bench(skip_tests=args.skip_tests, progress=not args.no_progress)
    print(format_table(rows))
    if args.out:
        write_json(args.out, as_json(rows))
        print(f"wrote {args.out}")
    return 0


class _Parser(argparse.ArgumentParser):
    """argparse, with a usage error as one line (`gem4d-lite: error: ...`) like every other error."""

    def error(self, message: str):
        self.exit(2, f"gem4d-lite: error: {message} (see `{self.prog} --help`)\n")


def build_parser() -> argparse.ArgumentParser:
    from gem4d_lite.world.dataset import SPLIT_SIZE

    parser = _Parser(prog="gem4d-lite", description=__doc__.splitlines()[0])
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
    p.add_argument("--strength", type=float, default=1.0, help=f"fault severity in [0, {MAX_FAULT_STRENGTH:g}]")
    _add_allow_large(p)
    aids_options(p)
    p.set_defaults(func=cmd_aids)

    p = sub.add_parser("aids-eval", help="AIDS success and pose error on held-out episodes + the fault table")
    p.add_argument("--episodes", type=int, default=25, help="episodes per task")
    p.add_argument("--fault-episodes", type=int, default=8, help="episodes per task in the fault table")
    p.add_argument("--out", default="results")
    aids_options(p)
    p.set_defaults(func=cmd_aids_eval)

    p = sub.add_parser("aids-attribution", help="AIDS success per task when one stage's input is swapped for the "
                                                "truth (estimated depth and camera otherwise), + EE pose stats")
    p.add_argument("--split", choices=("val", "test"), default="val")
    p.add_argument("--episodes", type=int, default=8, help="episodes per task")
    p.add_argument("--rollout-episodes", type=int, default=0,
                   help="also the swaps on one world-model rollout of this many episodes per task")
    p.add_argument("--model", default="world_dynamic_s0", help="the world-model checkpoint of the rollouts")
    p.add_argument("--out", default="results")
    p.set_defaults(func=cmd_aids_attribution)

    p = sub.add_parser("demo", help="a held-out instruction -> world-model rollout -> AIDS -> replay, with recordings")
    p.add_argument("--task", choices=TASKS, default="reach_target")
    p.add_argument("--seed", type=int, default=0,
                   help=f"which held-out episode of the task, in [0, {SPLIT_SIZE - DEMO_SEED_OFFSET - 1}]")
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

    from gem4d_lite.studies.investigation import DEFAULT as STUDY_DEFAULT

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

    p = sub.add_parser("levers", help="world-model levers (guidance, width, finer tokens, loss weighting), one seed "
                                      "each at equal compute, graded by the motion of the gripper and the block on "
                                      "validation")
    p.add_argument("--only", help="';'-separated lever titles (see --list)")
    p.add_argument("--list", action="store_true", help="print the levers and exit")
    p.add_argument("--episodes", type=int, default=64, help="graded validation episodes")
    p.add_argument("--budget-steps", type=int, default=3000, help="compute per lever, in steps of the shipped model")
    p.add_argument("--checkpoints", help="shipped checkpoints (default: tiny_data/checkpoints)")
    p.add_argument("--cache", default="cache", help="dataset cache; the levers are trained into cache/levers")
    p.add_argument("--out", default="results")
    p.add_argument("--quick", action="store_true", help="a smoke run: a few clips, 3 training steps")
    p.add_argument("--no-progress", action="store_true")
    p.set_defaults(func=cmd_levers)

    from gem4d_lite.models.world_model_config import VARIANTS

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


def _one_line(err: BaseException) -> str:
    """The error as one line: OSErrors as '<file>: <what>', others as their message (type name if empty)."""
    if isinstance(err, OSError) and err.strerror and err.filename is not None:
        text = f"{err.filename}: {err.strerror}"
    else:
        text = str(err) or type(err).__name__
    if isinstance(err, (zipfile.BadZipFile, zlib.error, EOFError)):
        kind = "zlib.error" if isinstance(err, zlib.error) else type(err).__name__
        text = f"damaged file ({kind}: {text})"
    return " ".join(text.split())


def _fail(message: str, code: int = 2) -> int:
    print(f"gem4d-lite: error: {message}", file=sys.stderr)
    return code


def main(argv: list[str] | None = None) -> int:
    """Run one command; returns its exit status (2 and one line on stderr for bad arguments or inputs)."""
    argv = list(sys.argv[1:] if argv is None else argv)
    try:
        args = build_parser().parse_args(argv)
    except SystemExit as done:  # --help (0), or a usage error already printed as one line (2)
        return done.code if isinstance(done.code, int) else 0
    args.argv = argv
    try:
        return args.func(args)
    except KeyboardInterrupt:
        return _fail("interrupted", 130)
    except (CLIError, OSError, ValueError, EOFError, zipfile.BadZipFile, zlib.error) as err:
        if os.environ.get("GEM4D_LITE_TRACEBACK"):
            raise
        return _fail(_one_line(err))


if __name__ == "__main__":
    sys.exit(main())
