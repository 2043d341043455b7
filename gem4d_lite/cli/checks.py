"""Argument and output checks of the command line: each raises `CLIError` (one line, exit status 2) before any work."""

from __future__ import annotations

import math
import os
import sys
from pathlib import Path

LARGE_OUTPUT_BYTES = 50_000_000  # an output expected above this needs --allow-large
MAX_SEED = 2**63 - 1


class CLIError(Exception):
    """A bad argument or input: `main` prints it as one line `gem4d-lite: error: ...` and exits 2."""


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
