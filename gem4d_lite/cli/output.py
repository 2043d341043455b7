"""Outputs of the command line: folders written whole or not at all, strict JSON (no NaN or Infinity)."""

from __future__ import annotations

import json
import math
import os
import shlex
import shutil
from pathlib import Path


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


def command_line(args) -> str:
    """The command as typed, quoted so that it can be pasted back into a shell (for the results files)."""
    return shlex.join(["gem4d-lite", *args.argv])


def size_text(path: Path) -> str:
    """A file's size in KiB, for the commands' summaries."""
    return f"{path.stat().st_size / 1024:.0f} KiB"
