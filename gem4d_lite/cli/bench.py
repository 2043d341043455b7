"""`gem4d-lite bench`: speed of every part of the kit, printed as ratios measured side by side in one run."""

from __future__ import annotations

from gem4d_lite.cli.checks import check_out_file
from gem4d_lite.cli.output import write_json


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


def add_parsers(sub) -> None:
    """The `bench` command."""
    p = sub.add_parser("bench", help="speed of every part, printed as ratios measured side by side in one run")
    p.add_argument("--skip-tests", action="store_true", help="leave out the test suite and notebooks (~5 min)")
    p.add_argument("--out", help="also write the table as JSON here")
    p.add_argument("--no-progress", action="store_true")
    p.set_defaults(func=cmd_bench)
