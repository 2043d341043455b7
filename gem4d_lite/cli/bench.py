"""`gem4d-lite bench`: speed of every part of the kit, printed as ratios measured side by side in one run;
`--world` and `--tracker` print the two reports the table does not hold."""

from __future__ import annotations

from gem4d_lite.cli.checks import CLIError, check_int, check_out_file
from gem4d_lite.cli.output import write_json


def cmd_bench(args) -> int:
    if args.world and args.tracker:
        raise CLIError("argument --tracker: not allowed with --world (one report per run)")
    if args.world or args.tracker:
        return _report(args)
    if args.out:
        check_out_file(args.out, "--out")
    from gem4d_lite.bench.suite import as_json, format_table, run_bench

    rows = run_bench(skip_tests=args.skip_tests, progress=not args.no_progress)
    print(format_table(rows))
    if args.out:
        write_json(args.out, as_json(rows))
        print(f"wrote {args.out}")
    return 0


def _report(args) -> int:
    """`--world`: the toy world's speed; `--tracker`: the LK tracker against the exact tracks."""
    if args.world:
        check_int("--dataset-episodes", args.dataset_episodes, 1)
        check_int("--workers", args.workers, 1, 256)
        from gem4d_lite.bench.world_speed import world_speed_lines

        lines = world_speed_lines(episodes=args.dataset_episodes, workers=args.workers)
    else:
        check_int("--tracker-episodes", args.tracker_episodes, 1)
        from gem4d_lite.bench.tracker_quality import tracker_quality_lines

        lines = tracker_quality_lines(episodes=args.tracker_episodes, variants=args.variants)
    for line in lines:
        print(line, flush=True)
    return 0


def add_parsers(sub) -> None:
    """The `bench` command."""
    p = sub.add_parser("bench", help="speed of every part, printed as ratios measured side by side in one run")
    p.add_argument("--skip-tests", action="store_true", help="leave out the test suite and notebooks (~5 min)")
    p.add_argument("--out", help="also write the table as JSON here")
    p.add_argument("--no-progress", action="store_true")
    p.add_argument("--world", action="store_true",
                   help="instead: renderer frames/s against a bare embree cast, make_episode's stage split and "
                        "the wall time of building a dataset")
    p.add_argument("--dataset-episodes", type=int, default=512, help="--world: episodes of the dataset built")
    p.add_argument("--workers", type=int, default=2, help="--world: processes building it")
    p.add_argument("--tracker", action="store_true",
                   help="instead: the LK point tracker against the exact tracks of held-out episodes (TAP-Vid "
                        "delta_avg, occlusion accuracy, average Jaccard, beside the zero-motion floor, per part)")
    p.add_argument("--tracker-episodes", type=int, default=8, help="--tracker: held-out episodes per task")
    p.add_argument("--variants", action="store_true", help="--tracker: also a few TrackerConfig alternatives")
    p.set_defaults(func=cmd_bench)
