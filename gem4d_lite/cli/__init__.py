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
import os
import sys
import zipfile
import zlib

from gem4d_lite.cli import aids, bench, demo, grading, train, world
from gem4d_lite.cli.checks import LARGE_OUTPUT_BYTES, CLIError, check_sizes, world_output_bytes
from gem4d_lite.cli.demo import table2_context
from gem4d_lite.cli.output import json_text, write_json

__all__ = ["main", "build_parser", "CLIError", "LARGE_OUTPUT_BYTES", "check_sizes", "world_output_bytes", "json_text",
           "write_json", "table2_context"]
COMMAND_GROUPS = (world, aids, demo, bench, grading, train)  # in the order `gem4d-lite --help` lists them


class _Parser(argparse.ArgumentParser):
    """argparse, with a usage error as one line (`gem4d-lite: error: ...`) like every other error."""

    def error(self, message: str):
        self.exit(2, f"gem4d-lite: error: {message} (see `{self.prog} --help`)\n")


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(prog="gem4d-lite", description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="command", required=True)
    for group in COMMAND_GROUPS:
        group.add_parsers(sub)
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
