"""`gem4d-lite eval`, `investigate` and `levers`: the tables and the studies of the world models; `results-status`:
which of the results files are graded on checkpoints replaced since; `regrade`: the graders a ship calls for."""

from __future__ import annotations

import json
from dataclasses import replace
from pathlib import Path

from gem4d_lite.cli.checks import CLIError, check_float, check_in_dir, check_in_file, check_int, check_out_dir
from gem4d_lite.cli.lever_diagnostics import heldout_loss, print_pair, swap_instruction
from gem4d_lite.cli.output import command_line


def check_grading(args) -> None:
    """`eval` / `investigate`: counts >= 1, --checkpoints an existing folder, --cache and --out usable."""
    for arg in ("episodes", "k", "steps", "reference_clips"):
        check_int(f"--{arg.replace('_', '-')}", getattr(args, arg), 1)
    check_int("--max-seeds", getattr(args, "max_seeds", None), 1)
    check_int("--probe-clips", getattr(args, "probe_clips", None), 0)
    check_float("--guidance", getattr(args, "guidance", None), 0.0)
    check_in_dir(args.checkpoints, "--checkpoints")
    check_out_dir(args.cache, "--cache")
    check_out_dir(args.out)


def cmd_eval(args) -> int:
    if args.pair_sweeps:
        return _eval_pair_sweeps(*args.pair_sweeps)
    check_grading(args)
    if args.guidance_sweep:
        return _eval_guidance_sweep(args)
    if args.split != "test" and (args.motion or args.learning_curves or args.table != 2):
        raise CLIError("argument --split: only --table 2 has a validation version (--motion and --learning-curves "
                       "grade validation clips already)")
    if args.motion:
        return _eval_motion(args)
    if args.learning_curves:
        return _eval_learning_curves(args)
    from gem4d_lite.eval.protocol import ProtocolConfig
    from gem4d_lite.eval.tables import QUICK, run_table

    if args.table == 2:
        return _eval_table2(args)
    if args.quick:
        config = replace(QUICK, **_guidance(args))
    else:
        config = ProtocolConfig(episodes=args.episodes, k=args.k, steps=args.steps,
                                reference_clips=args.reference_clips, **_guidance(args))
    variants = _variants(args, None)
    command = command_line(args)
    probe_clips = args.probe_clips if args.probe_clips is not None else (16 if args.quick else 64)
    result = run_table(args.table, args.cache, args.out, config, variants, checkpoints=args.checkpoints,
                       progress=not args.no_progress, command=command, max_seeds=_max_seeds(args),
                       probe_clip_count=probe_clips)
    print(result["markdown"])
    print(f"wrote {Path(args.out) / f'table{args.table}.md'} and .json in {result['seconds']:.0f} s")
    return 0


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
                         progress=not args.no_progress, command=command_line(args))
    print(result["markdown"])
    print(f"wrote {Path(args.out) / 'investigation.md'} and .json in {result['seconds']:.0f} s")
    return 0


def cmd_levers(args) -> int:
    from gem4d_lite.studies.levers import (LEVERS, RESULT_STEMS, SAMPLER_STEPS, SAMPLER_TITLE, TEMPERATURE_OF,
                                           TEMPERATURE_TITLE, TEMPERATURES, run_levers)

    if args.list:
        for title, settings in LEVERS.items():
            print(f"{title}: {settings}")
        print(f"{SAMPLER_TITLE}: the reference sampled with {SAMPLER_STEPS} Heun steps (no training)")
        print(f"{TEMPERATURE_TITLE}: {TEMPERATURE_OF!r} sampled at w 2 from its noise times {TEMPERATURES} "
              "(no training beyond that lever's)")
        return 0
    if args.pair:
        return print_pair(Path(args.out) / f"{RESULT_STEMS[args.split]}.json", *args.pair)
    if args.heldout_loss:
        return heldout_loss(args)
    if args.swap_instruction:
        return swap_instruction(args)
    for arg in ("episodes", "budget_steps"):
        check_int(f"--{arg.replace('_', '-')}", getattr(args, arg), 1)
    check_in_dir(args.checkpoints, "--checkpoints")
    check_out_dir(args.cache, "--cache")
    check_out_dir(args.out)
    titles = [t.strip() for t in args.only.split(";")] if args.only else None
    result = run_levers(args.cache, args.out, titles, episodes=args.episodes, budget_steps=args.budget_steps,
                        checkpoints=args.checkpoints, quick=args.quick, progress=not args.no_progress,
                        command=command_line(args), device=args.device, split=args.split)
    print(result["markdown"])
    print(f"wrote {Path(args.out) / RESULT_STEMS[args.split]}.md and .json in {result['seconds']:.0f} s")
    return 0


def _eval_motion(args) -> int:
    """`eval --motion`: tracking by part and the followed gripper and block (eval.motion_by_part)."""
    from gem4d_lite.eval.motion_by_part import RESULT_NAME, motion_by_part, motion_models, redo_task_tables

    out = Path(args.out) / f"{RESULT_NAME}.json"
    if args.tasks_only:
        check_in_file(out, "--out")
        print(redo_task_tables(out))
        return 0
    check_int("--clips", args.clips, 1)
    from gem4d_lite.checkpoints.loaders import checkpoint_dir

    checkpoints = Path(args.checkpoints) if args.checkpoints else checkpoint_dir()
    variants = [v for v in (args.variants or "none,dynamic").split(",") if v]
    models = motion_models(variants, args.extra, checkpoints)
    result = motion_by_part(models, args.clips, args.cache, args.out, checkpoints, command_line(args),
                            **_guidance(args))
    print(result["markdown"])
    print(f"wrote {out} and .md in {result['seconds']:.0f} s")
    return 0


def _eval_learning_curves(args) -> int:
    """`eval --learning-curves`: the runs' snapshots graded on validation clips (eval.learning_curve)."""
    from gem4d_lite.eval.learning_curve import RESULT_NAME, learning_curves, rewrite_table

    if args.tables_only:
        check_in_file(Path(args.out) / f"{RESULT_NAME}.json", "--out")
        print(f"wrote {rewrite_table(args.out)}")
        return 0
    check_int("--clips", args.clips, 1)
    check_int("--every", args.every, 1)
    from gem4d_lite.checkpoints.loaders import checkpoint_dir
    from gem4d_lite.eval.learning_curve import snapshot_stems

    bare = [run for run in args.runs if not snapshot_stems(Path(args.cache) / "runs" / run, args.every)]
    if bare:
        raise CLIError(f"argument --runs: no snapshots at multiples of {args.every} steps in "
                       f"{', '.join(str(Path(args.cache) / 'runs' / run / 'snapshots') for run in bare)} "
                       "(written by the training runs; a run trained elsewhere can be linked there)")

    curves = learning_curves(args.runs, args.clips, args.every, args.cache, args.checkpoints or checkpoint_dir(),
                             args.out, add=args.add, command=command_line(args))
    for run, rows in curves.items():
        print(run, [(r["step"], round(r["psnr"], 2), round(r["tracking"], 3)) for r in rows], flush=True)
    print(f"wrote {Path(args.out) / RESULT_NAME}.json and .md; draw docs/learning_curves.png with "
          "python scripts/make_learning_curves_figure.py")
    return 0


def _guidance(args) -> dict:
    """{"guidance": --guidance} when given; {} leaves the shipped models' scale (SHIPPED_GUIDANCE)."""
    return {} if args.guidance is None else {"guidance": args.guidance}


def _variants(args, default: tuple[str, ...] | None) -> tuple[str, ...] | None:
    """The variants --variants names (comma-separated), or ``default`` without it."""
    return tuple(v for v in args.variants.split(",") if v) if args.variants else default


def _max_seeds(args) -> int | None:
    """How many training seeds of each variant to grade: --max-seeds, 1 with --quick, else all."""
    return args.max_seeds if args.max_seeds is not None else (1 if args.quick else None)


def _eval_guidance_sweep(args) -> int:
    """`eval --guidance-sweep W ...`: the closed loop on validation episodes at each scale (eval.guidance_choice)."""
    if args.guidance is not None:
        raise CLIError("argument --guidance: not with --guidance-sweep, which sets the scale of each pass")
    for w in args.guidance_sweep:
        check_float("--guidance-sweep", w, 0.0)
    from gem4d_lite.checkpoints.loaders import checkpoint_dir
    from gem4d_lite.eval.guidance_choice import RESULT_NAME, SweepMismatch, sweep_guidance, sweep_stems
    from gem4d_lite.eval.task_success import SuccessConfig

    config = SuccessConfig(episodes_per_task=max(1, args.episodes // 4), k=args.k, steps=args.steps, split="val")
    variants = _variants(args, ("none", "dynamic"))
    checkpoints = args.checkpoints or checkpoint_dir()
    try:
        sweep_stems(checkpoints, args.guidance_sweep, variants)
    except (ValueError, FileNotFoundError) as err:
        raise CLIError(f"argument --guidance-sweep: {err}") from err
    try:
        result = sweep_guidance(checkpoints, args.guidance_sweep, variants, config, args.out, command_line(args),
                                progress=not args.no_progress, add=args.add)
    except SweepMismatch as err:
        raise CLIError(f"argument --add: {err}") from err
    print(result["markdown"])
    print(f"wrote {Path(args.out) / RESULT_NAME}.md and .json; chosen w = {result['chosen']:g}: set SHIPPED_GUIDANCE "
          "in gem4d_lite/models/world_model.py to it once these are the shipped models")
    return 0


def _eval_pair_sweeps(path_a: str, path_b: str) -> int:
    """`eval --pair-sweeps A B`: two guidance sweeps' closed loops, clip by clip (eval.guidance_choice.pair_sweeps)."""
    from gem4d_lite.eval.guidance_choice import pair_sweeps, pairs_markdown

    results = []
    for path in (path_a, path_b):
        if not Path(path).is_file():
            raise CLIError(f"argument --pair-sweeps: {path} is not a file")
        try:
            results.append(json.loads(Path(path).read_text()))
        except ValueError as err:
            raise CLIError(f"argument --pair-sweeps: {path} is not JSON: {err}") from err
    try:
        pairs = pair_sweeps(*results)
    except (KeyError, ValueError) as err:
        raise CLIError(f"argument --pair-sweeps: {err}") from err
    print(pairs_markdown(pairs, results[0]["checkpoints"], results[1]["checkpoints"]), end="")
    return 0


def _eval_table2(args) -> int:
    from gem4d_lite.eval.task_success import TABLE2_VARIANTS, SuccessConfig, run_table2, table2_name

    if args.quick:
        config = SuccessConfig(episodes_per_task=2, k=1, steps=10, split=args.split, **_guidance(args))
    else:
        config = SuccessConfig(episodes_per_task=max(1, args.episodes // 4), k=args.k, steps=args.steps,
                               split=args.split, **_guidance(args))
    variants = _variants(args, TABLE2_VARIANTS)
    result = run_table2(args.out, config, variants, checkpoints=args.checkpoints, progress=not args.no_progress,
                        command=command_line(args), max_seeds=_max_seeds(args), keep=args.add)
    print(result["markdown"])
    print(f"wrote {Path(args.out) / table2_name(config)}.md and .json in {result['seconds']:.0f} s")
    return 0


def cmd_results_status(args) -> int:
    """`results-status`: each results file against the checkpoints on disk (checkpoints.provenance)."""
    check_in_dir(args.results, "--results")
    from gem4d_lite.checkpoints.provenance import results_status

    statuses = results_status(args.results)
    width = max((len(s.path.name) for s in statuses), default=0)
    for status in statuses:
        line = f"{status.path.name:<{width}}  {status.state}"
        if status.changed:
            line += f": graded on {len(status.changed)} checkpoint(s) since replaced ({', '.join(status.changed)})"
        if status.absent:
            line += f"; {len(status.absent)} it read are not here to check"
        if status.state != "current" and status.command:
            line += f"\n{'':<{width}}  made by: {status.command}"
        print(line)
    states = ("current", "stale", "no record", "unreadable")
    count = {state: sum(s.state == state for s in statuses) for state in states}
    print(f"{len(statuses)} results files: {count['current']} current, {count['stale']} stale, "
          f"{count['no record']} without a record (written before results kept one, or by a command that keeps none)"
          + (f", {count['unreadable']} not JSON" if count["unreadable"] else ""))
    return 1 if args.check and count["stale"] else 0


def cmd_regrade(args) -> int:
    """`regrade`: the graders that a ship left stale, in order, then the figures and pages (studies.regrade_plan)."""
    check_in_dir(args.results, "--results")
    from gem4d_lite.studies.regrade_plan import FINISH, guidance_gate, plan, run_plan

    results = Path(args.results)
    if not args.dry_run:
        return run_plan(results, say=lambda line: print(line, flush=True))
    steps = plan(results)
    for step, why in steps:
        print(f"{'to do' if why else 'done':5s}  {step.name}" + (f" (about {step.minutes} min): {why}" if why else ""))
    left = [step for step, why in steps if why]
    if gate := guidance_gate(results):
        print(gate)
    print(f"{len(left)} of {len(steps)} graders left (about {sum(s.minutes for s in left)} min on 2 cores), then "
          f"{len(FINISH)} finishing steps: {', '.join(dict.fromkeys(s.name for s in FINISH))}")
    return 0


def add_parsers(sub) -> None:
    """The `eval`, `investigate`, `levers`, `results-status` and `regrade` commands."""
    p = sub.add_parser("eval", help="mini Table 1 / Table 3: grade shipped world models on held-out test episodes")
    p.add_argument("--table", type=int, choices=(1, 2, 3), default=1,
                   help="1: none, repa, dynamic, gf, tesseract (+ none at equal compute); 2: task success of AIDS on true videos "
                        "and rollouts; 3: none, dep, static, dynamic")
    p.add_argument("--variants", help="comma-separated variants instead of the table's")
    p.add_argument("--episodes", type=int, default=32, help="held-out test episodes (table 2: split over the tasks)")
    p.add_argument("--k", type=int, default=4, help="generations per episode and model")
    p.add_argument("--steps", type=int, default=20, help="sampler steps (Heun)")
    p.add_argument("--guidance", type=float,
                   help="classifier-free guidance scale w of every rollout (1: off; other values need world models "
                        "trained with instruction dropout; default: the shipped models' scale; --motion too)")
    p.add_argument("--guidance-sweep", type=float, nargs="+", metavar="W",
                   help="instead of a table: the closed loop on validation episodes at each of these guidance scales "
                        "(every seed of --variants, default none,dynamic), and the scale to ship "
                        "(results/guidance_choice.md and .json)")
    p.add_argument("--pair-sweeps", nargs=2, metavar=("A", "B"),
                   help="instead: print sweep A's success minus sweep B's at every scale and row both have, and at "
                        "their chosen scales, clip by clip (two --guidance-sweep results' .json), and exit")
    p.add_argument("--split", choices=("test", "val"), default="test",
                   help="--table 2: held-out test episodes (the table), or validation episodes to make choices on "
                        "(the guidance scale, the recipe, the best variant; writes table2_val.md and .json)")
    p.add_argument("--reference-clips", type=int, default=128, help="real test clips FVD-lite compares against")
    p.add_argument("--checkpoints", help="where the world models and graders are (default: tiny_data/checkpoints)")
    p.add_argument("--max-seeds", type=int, help="grade only the first N training seeds of each variant")
    p.add_argument("--probe-clips", type=int, help="validation clips for the m_t probes (default 64, quick 16; 0: none)")
    p.add_argument("--cache", default="cache", help="where the test episodes are built")
    p.add_argument("--out", default="results")
    p.add_argument("--quick", action="store_true", help="8 episodes, k = 1, 10 steps, one seed per variant")
    p.add_argument("--motion", action="store_true",
                   help="instead of a table: tracking split by part and the gripper and block followed by color, on "
                        "validation clips (results/motion_by_part.json and .md; --variants default none,dynamic)")
    p.add_argument("--clips", type=int, default=32, help="--motion: validation clips")
    p.add_argument("--extra", nargs="*", default=[], metavar="NAME=STEM[,STEM...]",
                   help="--motion: more rows: a checkpoint, or the seeds of one model separated by commas")
    p.add_argument("--tasks-only", action="store_true",
                   help="--motion: redo only the per-task tables from the per-clip values in --out")
    p.add_argument("--learning-curves", action="store_true",
                   help="instead of a table: the runs' snapshots (cache/runs/<run>/snapshots) graded on --clips "
                        "validation clips (results/learning_curves.json and .md)")
    p.add_argument("--runs", nargs="+", default=["world_none_s0", "world_dynamic_s0"], help="--learning-curves: runs")
    p.add_argument("--every", type=int, default=1000, help="--learning-curves: grade the snapshots at multiples of this")
    p.add_argument("--add", action="store_true",
                   help="--learning-curves: keep the curves already in --out; --table 2: keep the rows of "
                        "--out/table2.json made with the same settings, episodes and checkpoints; --guidance-sweep: "
                        "keep the other scales of --out/guidance_choice.json and choose among all")
    p.add_argument("--tables-only", action="store_true",
                   help="--learning-curves: rewrite only the .md from the curves already in --out")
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

    p = sub.add_parser("levers", help="world-model levers (guidance, width, finer tokens, loss weighting, longer "
                                      "training, sampler steps), one seed each at equal compute, graded by the "
                                      "motion of the gripper and the block on validation")
    p.add_argument("--only", help="';'-separated lever titles (see --list)")
    p.add_argument("--list", action="store_true", help="print the levers and exit")
    p.add_argument("--pair", nargs=2, metavar=("ROW_A", "ROW_B"),
                   help="print row A minus row B of OUT/levers.json (levers_train.json with --split train), clip by "
                        "clip (paired intervals), and exit")
    p.add_argument("--heldout-loss", nargs="+", metavar="RUN",
                   help="instead: the training objective of these runs (lever titles or folders under CACHE/runs) on "
                        "--episodes training and validation clips, snapshot by snapshot (OUT/heldout_loss.*), and exit")
    p.add_argument("--swap-instruction", nargs="+", metavar="MODEL",
                   help="instead: the instruction-swap test of these models (lever titles, or checkpoint names under "
                        "--checkpoints) on --episodes validation episodes (OUT/instruction_swap.*), and exit")
    p.add_argument("--episodes", type=int, default=64, help="graded validation episodes")
    p.add_argument("--split", choices=("val", "train"), default="val",
                   help="train: grade the first --episodes TRAINING episodes instead (OUT/levers_train.*), to see "
                        "how much of a lever's motion is memorized")
    p.add_argument("--budget-steps", type=int, default=3000,
                   help="compute per lever, in steps of the base recipe (the reference row, trained to this length)")
    p.add_argument("--checkpoints", help="where the VAE is read (default: tiny_data/checkpoints)")
    p.add_argument("--cache", default="cache", help="dataset cache; the levers are trained into cache/levers")
    p.add_argument("--out", default="results")
    p.add_argument("--quick", action="store_true", help="a smoke run: a few clips, 3 training steps")
    p.add_argument("--device", default="cpu", help="torch device to train the levers on, e.g. cuda (grading: CPU)")
    p.add_argument("--no-progress", action="store_true")
    p.set_defaults(func=cmd_levers)

    p = sub.add_parser("results-status", help="which results files were graded on checkpoints that have been "
                                              "replaced since (what a regrade has left to do)")
    p.add_argument("--results", default="results", help="the folder of results files")
    p.add_argument("--check", action="store_true", help="exit 1 when a results file is stale")
    p.set_defaults(func=cmd_results_status)

    p = sub.add_parser("regrade", help="after a ship: run the graders whose results are not yet graded on the shipped "
                                       "world models, then redraw the figures and pages (resumes where it stopped)")
    p.add_argument("--results", default="results", help="the folder of results files")
    p.add_argument("--dry-run", action="store_true", help="only say what is done and what is left, and why")
    p.set_defaults(func=cmd_regrade)
