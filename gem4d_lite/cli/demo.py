"""`gem4d-lite demo`: a held-out instruction -> world-model rollout -> AIDS -> replay, with recordings."""

from __future__ import annotations

import json
import math
import time
from pathlib import Path

from gem4d_lite.cli.checks import CLIError, check_float, check_int, check_out_dir
from gem4d_lite.cli.output import OutputDir, json_text
from gem4d_lite.world.tasks import TASKS

DEMO_SEED_OFFSET = 900_000  # demo episodes: test-split seeds far from those the tables grade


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
    check_float("--guidance", args.guidance, 0.0)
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
    from gem4d_lite.models.world_model import SHIPPED_GUIDANCE, sampling_guidance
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
    guidance = sampling_guidance(config, SHIPPED_GUIDANCE if args.guidance is None else args.guidance)
    run = closed_loop(episode, video, vae, config.tokenizer(), depth_fn, noise_seed=args.noise_seed, guidance=guidance)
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


def add_parsers(sub) -> None:
    """The `demo` command."""
    from gem4d_lite.world.dataset import SPLIT_SIZE

    p = sub.add_parser("demo", help="a held-out instruction -> world-model rollout -> AIDS -> replay, with recordings")
    p.add_argument("--task", choices=TASKS, default="reach_target")
    p.add_argument("--seed", type=int, default=0,
                   help=f"which held-out episode of the task, in [0, {SPLIT_SIZE - DEMO_SEED_OFFSET - 1}]")
    p.add_argument("--variant", default="dynamic", help="world model: none, dep, static, dynamic, repa, gf, tesseract")
    p.add_argument("--model-seed", type=int, default=0, help="training seed of the world model")
    p.add_argument("--noise-seed", type=int, default=0, help="seed of the rollout noise")
    p.add_argument("--guidance", type=float, help="classifier-free guidance scale w of the rollout (1: off; default: "
                                                  "the shipped models' scale)")
    p.add_argument("--out", default="demo_out")
    p.add_argument("--no-progress", action="store_true")
    p.set_defaults(func=cmd_demo)
