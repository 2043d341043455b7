"""`gem4d-lite train`: train one model, or rebuild every shipped checkpoint; `rebuild` retrains the world models
under a named recipe change and `ship-rebuild` moves a finished rebuild into tiny_data; `checkpoints` tabulates
the shipped ones; `regrade-frame-models` regrades two of them."""

from __future__ import annotations

import time
from pathlib import Path

from gem4d_lite.cli.checks import MAX_SEED, CLIError, check_float, check_in_dir, check_int, check_out_dir, check_out_file
from gem4d_lite.cli.output import OutputDir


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
    recipes.ensure_data(args.cache, quick=args.quick, progress=not args.no_progress)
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


def cmd_rebuild(args) -> int:
    from gem4d_lite.studies.rebuilds import REBUILDS, rebuild_folder, train_rebuild
    from gem4d_lite.studies.ship_rebuild import NAMES

    if args.name not in REBUILDS:
        raise CLIError(f"argument name: unknown rebuild {args.name!r}; known: {', '.join(sorted(REBUILDS))}")
    unknown = sorted(set(args.only or []) - set(NAMES))
    if unknown:
        raise CLIError(f"argument --only: not world models of the plan: {', '.join(unknown)}; "
                       f"the plan's: {', '.join(NAMES)}")
    folder = Path(args.folder) if args.folder else rebuild_folder(args.name)
    check_out_dir(args.cache, "--cache")
    check_out_dir(folder, "--folder")
    times = train_rebuild(args.cache, args.name, only=args.only, folder=folder, device=args.device,
                          progress=not args.no_progress, quick=args.quick)
    print(f"{folder}: trained {', '.join(times)}; commit each model as it lands, then "
          f"`gem4d-lite ship-rebuild {folder}` once all {len(NAMES)} are there")
    return 0


def cmd_ship_rebuild(args) -> int:
    from gem4d_lite.checkpoints.loaders import checkpoint_dir
    from gem4d_lite.studies.ship_rebuild import NAMES, check_rebuild, ship

    check_in_dir(args.folder, "folder")
    if args.check:
        check_rebuild(Path(args.folder))
        print(f"{args.folder}: all {len(NAMES)} world models, one recipe")
    else:
        print(ship(Path(args.folder), checkpoint_dir(), Path(args.results)))
    return 0


def cmd_checkpoints(args) -> int:
    if args.out:
        check_out_file(args.out, "--out")
    check_in_dir(args.checkpoints, "--checkpoints")
    from gem4d_lite.checkpoints.table import checkpoint_table

    text = checkpoint_table(Path(args.checkpoints) if args.checkpoints else None)
    if args.out:
        with OutputDir(Path(args.out).parent) as outputs:
            outputs.stage(Path(args.out).name).write_text(text)
        print(f"wrote {args.out}")
    else:
        print(text, end="")
    return 0


def cmd_regrade(args) -> int:
    if not args.note.strip():
        raise CLIError("argument --note: say why the numbers are regraded")
    check_in_dir(args.cache, "--cache")
    from gem4d_lite.studies.regrade import regrade_frame_models

    for name, values in regrade_frame_models(args.cache, args.note).items():
        print(name, values)
    return 0


def _add_training_options(p) -> None:
    """--quick, --device and --no-progress, shared by `train` and `rebuild`."""
    p.add_argument("--quick", action="store_true", help="a few clips and 3 steps per model (a smoke run)")
    p.add_argument("--device", default="cpu", help="torch device to train on, e.g. cuda")
    p.add_argument("--no-progress", action="store_true")


def add_parsers(sub) -> None:
    """The `train`, `rebuild`, `ship-rebuild`, `checkpoints` and `regrade-frame-models` commands."""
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
    _add_training_options(p)
    p.set_defaults(func=cmd_train)

    p = sub.add_parser("rebuild", help="retrain the plan's world models under a named recipe change, into their own "
                                       "folder (a few at a time: every run resumes where it stopped)")
    p.add_argument("name", help="the recipe change, e.g. instruction-tokens-3x (studies/rebuilds.py)")
    p.add_argument("--only", nargs="+", help="train only these world models, e.g. world_none_s0 world_dynamic_s0")
    p.add_argument("--folder", help="where the models are written (default: rebuild/<name>)")
    p.add_argument("--cache", default="cache", help="dataset cache (built when missing)")
    _add_training_options(p)
    p.set_defaults(func=cmd_rebuild)

    p = sub.add_parser("ship-rebuild", help="move a finished world-model rebuild into tiny_data/checkpoints: all of "
                                            "the plan's world models under one recipe, or nothing")
    p.add_argument("folder", help="the rebuild's folder, e.g. rebuild/<name>")
    p.add_argument("--check", action="store_true", help="only check that the rebuild is complete")
    p.add_argument("--results", default="results", help="where the results graded on the rebuild before the ship "
                                                         "(<folder>/results) move to")
    p.set_defaults(func=cmd_ship_rebuild)

    p = sub.add_parser("checkpoints", help="the markdown table of the shipped checkpoints, from their own headers")
    p.add_argument("--checkpoints", help="another folder of checkpoints (default: tiny_data/checkpoints)")
    p.add_argument("--out", help="write the table here (e.g. results/checkpoints.md) instead of printing it")
    p.set_defaults(func=cmd_checkpoints)

    p = sub.add_parser("regrade-frame-models", help="rewrite the shipped VAE's and depth estimator's held-out numbers "
                                                    "on the current validation split (they see one frame at a time)")
    p.add_argument("--note", required=True, help="why, recorded in the headers' meta")
    p.add_argument("--cache", default="cache", help="dataset cache holding the validation split")
    p.set_defaults(func=cmd_regrade)
