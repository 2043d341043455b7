"""Which checkpoints a result was graded on, and whether they are still the ones on disk.

Every checkpoint a process reads is logged (``io.read_stored``: its stem and the weights' sha256 that its header
records). A grader writes that record into its results file (:func:`stamp`); once a retrain replaces checkpoints,
:func:`result_status` tells, for each results file, whether what it was graded on has changed since, so that a
regrade spread over several sessions knows what is left (``gem4d-lite results-status``, docs/design.md §10).

A process that grades several things in turn logs the union of their reads, so a record may name more
checkpoints than one result needed: a stale verdict can be too cautious, never too lenient.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path

from gem4d_lite.checkpoints.io import CheckpointError, read_header, read_log
from gem4d_lite.paths import REPO_ROOT

GRADED_ON = "graded_on"  # the key of the record in a results JSON


def record_key(stem: str | Path) -> str:
    """A checkpoint stem as a record keeps it: resolved, and relative to the repository root when inside it (so
    that a clone can check it)."""
    stem = Path(stem).resolve()
    try:
        return stem.relative_to(REPO_ROOT).as_posix()
    except ValueError:
        return stem.as_posix()


def graded_on() -> dict[str, str]:
    """{checkpoint stem: weights sha256} of every checkpoint this process has read, sorted by stem."""
    return dict(sorted((record_key(stem), sha) for stem, sha in read_log().items()))


def stamp(result: dict, earlier: dict | None = None) -> dict:
    """``result`` with its record under GRADED_ON (in place; returned). ``earlier``: the result whose rows it keeps,
    if any: its record is carried on under this process's reads, and when it has none, neither has ``result``."""
    if earlier is None:
        result[GRADED_ON] = graded_on()
    elif GRADED_ON in earlier:
        result[GRADED_ON] = dict(sorted({**earlier[GRADED_ON], **graded_on()}.items()))
    else:
        result.pop(GRADED_ON, None)
    return result


def changed_checkpoints(record: dict[str, str]) -> tuple[list[str], list[str]]:
    """(the stems of ``record`` whose weights on disk are not the recorded ones, the stems no longer on disk)."""
    changed, absent = [], []
    for stem, sha in record.items():
        path = Path(stem) if Path(stem).is_absolute() else REPO_ROOT / stem
        try:
            now = read_header(path)["weights_sha256"]
        except (CheckpointError, OSError, KeyError):
            absent.append(stem)
            continue
        if now != sha:
            changed.append(stem)
    return changed, absent


@dataclass
class ResultStatus:
    """One results file against the checkpoints on disk: state is "current", "stale", "no record" or "unreadable"
    (not JSON)."""

    path: Path
    state: str
    changed: list[str] = field(default_factory=list)
    absent: list[str] = field(default_factory=list)
    command: str = ""


def result_status(path: str | Path) -> ResultStatus:
    """The state of the results JSON at ``path``: "stale" when a checkpoint it was graded on has changed, "current"
    when none has (stems that are gone, e.g. training snapshots in a cache this clone lacks, are listed, not
    judged), "no record" when it carries no ``graded_on`` (or is not a JSON object), "unreadable" when it is not
    JSON."""
    path = Path(path)
    try:
        result = json.loads(path.read_text())
    except (UnicodeDecodeError, json.JSONDecodeError):
        return ResultStatus(path, "unreadable")
    if not isinstance(result, dict):
        return ResultStatus(path, "no record")
    return ResultStatus(path, *_verdict(result), command=_command_of(result))


def _command_of(result: dict) -> str:
    """What made a result: its "command", else its "commands" (a list of strings or of {"command": ...}, or a
    dict of them) joined by "; "."""
    if result.get("command"):
        return str(result["command"])
    commands = result.get("commands") or []
    commands = list(commands.values()) if isinstance(commands, dict) else commands
    return "; ".join(str(c.get("command", "")) if isinstance(c, dict) else str(c) for c in commands)


def _verdict(result: dict) -> tuple[str, list[str], list[str]]:
    """(state, changed stems, absent stems) of a result JSON object."""
    if GRADED_ON not in result:
        return "no record", [], []
    changed, absent = changed_checkpoints(result[GRADED_ON])
    return "stale" if changed else "current", changed, absent


def results_status(folder: str | Path) -> list[ResultStatus]:
    """:func:`result_status` of every ``*.json`` in ``folder``, by name."""
    return [result_status(p) for p in sorted(Path(folder).glob("*.json"))]


__all__ = ["GRADED_ON", "ResultStatus", "changed_checkpoints", "graded_on", "record_key", "result_status",
           "results_status", "stamp"]
