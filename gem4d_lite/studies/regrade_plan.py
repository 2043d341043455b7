"""The regrade after a ship, as one plan that resumes where it stopped (docs/design.md §10).

Once `gem4d-lite ship-rebuild` has replaced the world models, every result graded on them is stale, and
regrading them takes several hours on 2 cores, so more than one session. ``REGRADE`` lists the graders in the
design's order, each with the results files it writes; ``gem4d-lite regrade`` runs the ones not done, one after
another, each as its own `gem4d-lite` process (a crash or a killed session loses one step), then the steps that
only redraw what the graders wrote (``FINISH``: the checkpoints table, the figures, the rendered notebooks, the
docs' copies), once every grader is done.

A grader is done when every results file it writes is current (``checkpoints.provenance``: graded on the
checkpoints now on disk), was graded on the shipped world models and, where the file says at which guidance
scale it sampled, at ``SHIPPED_GUIDANCE``. The same weights in a rebuild's folder count as shipped (a shipped
file is a copy, with the same sha256): a grader that needs only the models already landed may run beside the
rebuild's training (``--checkpoints rebuild/<name> --guidance W --out rebuild/<name>/results``; `ship-rebuild`
moves those files into results/). The guidance sweep comes first: while its choice differs from
``SHIPPED_GUIDANCE`` the plan stops there and says what to set, since every later grader samples at that scale.

    gem4d-lite regrade --dry-run       # what is done and what is left, with the reasons
    gem4d-lite regrade                 # run what is left (nohup it: hours)
"""

from __future__ import annotations

import json
import subprocess
import sys
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path

from gem4d_lite.checkpoints.io import CheckpointError, read_header
from gem4d_lite.checkpoints.loaders import checkpoint_dir
from gem4d_lite.checkpoints.provenance import GRADED_ON, record_key, result_status
from gem4d_lite.eval.guidance_choice import RESULT_NAME as SWEEP_RESULT
from gem4d_lite.eval.tables import EQUAL_COMPUTE_STEM, TABLE_VARIANTS
from gem4d_lite.eval.task_success import TABLE2_VARIANTS
from gem4d_lite.models.world_model import SHIPPED_GUIDANCE
from gem4d_lite.paths import REPO_ROOT

SEEDS_OF_THE_CURVES = tuple(f"world_{v}_s{s}" for v in ("none", "dynamic") for s in range(3))


@dataclass(frozen=True)
class Step:
    """One command of the regrade. argv: what to run, "gem4d-lite ..." or "python ...", with "{results}" standing
    for the results folder; results: the names of the results JSONs (in that folder) that it writes, which tell
    whether it is done (none: a finishing step); minutes: its cost on 2 idle cores, as last measured; grades: the
    world models each of its results must have been graded on, as the variants whose shipped seeds it reads (and
    checkpoint names that it reads where shipped), so that a table graded on only some of them is not done."""

    name: str
    argv: tuple[str, ...]
    results: tuple[str, ...] = ()
    minutes: int = 0
    grades: tuple[str, ...] = ()

    def models(self, shipped: Path) -> list[str]:
        """The names of the shipped checkpoints (in the folder ``shipped``) that ``grades`` names."""
        names = []
        for entry in self.grades:
            pattern = entry if entry.startswith("world_") else f"world_{entry}_s[0-9]"
            names += sorted(p.stem for p in shipped.glob(f"{pattern}.safetensors"))
        return names

    def command(self, results: Path) -> list[str]:
        """The argv with the results folder filled in."""
        return [a.replace("{results}", str(results)) for a in self.argv]


REGRADE: tuple[Step, ...] = (
    Step("guidance sweep", ("gem4d-lite", "eval", "--guidance-sweep", "1", "1.5", "2", "3", "4", "5", "--episodes",
                            "64", "--k", "1", "--out", "{results}", "--no-progress"), (SWEEP_RESULT,), 60,
         ("none", "dynamic")),
    Step("motion by part", ("gem4d-lite", "eval", "--motion", "--clips", "128", "--out", "{results}",
                            "--no-progress"), ("motion_by_part",), 15, ("none", "dynamic")),
    Step("learning curves", ("gem4d-lite", "eval", "--learning-curves", "--runs", *SEEDS_OF_THE_CURVES, "--out",
                             "{results}", "--no-progress"), ("learning_curves",), 20),
    Step("table 1", ("gem4d-lite", "eval", "--table", "1", "--out", "{results}", "--no-progress"), ("table1",), 25,
         (*TABLE_VARIANTS[1], EQUAL_COMPUTE_STEM)),
    Step("table 3", ("gem4d-lite", "eval", "--table", "3", "--out", "{results}", "--no-progress"), ("table3",), 25,
         TABLE_VARIANTS[3]),
    # --add: rows graded beside the rebuild's training (some variants at a time) are kept, the stale ones redone
    Step("table 2", ("gem4d-lite", "eval", "--table", "2", "--episodes", "64", "--k", "2", "--add", "--out",
                     "{results}", "--no-progress"), ("table2",), 90, TABLE2_VARIANTS),
    Step("AIDS attribution", ("gem4d-lite", "aids-attribution", "--split", "val", "--episodes", "8",
                              "--rollout-episodes", "4", "--model", "world_dynamic_s0", "--out", "{results}"),
         ("aids_attribution",), 5, ("world_dynamic_s0",)),
)
FINISH: tuple[Step, ...] = (
    Step("checkpoints table", ("gem4d-lite", "checkpoints", "--out", "{results}/checkpoints.md")),
    Step("learning-curves figure", ("python", "scripts/make_learning_curves_figure.py")),
    Step("rollout figure", ("python", "scripts/make_rollout_figure.py")),
    Step("demo run", ("gem4d-lite", "demo", "--out", "cache/regrade_demo"), minutes=2),
    Step("demo figure", ("python", "scripts/make_demo_figure.py", "cache/regrade_demo")),
    Step("rendered notebooks", ("python", "-m", "gem4d_lite.notebook_html", "--force", "02_dual_flow_matching",
                                "02b_evaluation_protocol", "04_closed_loop"), minutes=15),
    Step("docs' copies of the results", ("python", "-m", "gem4d_lite.docs_sync")),
)


def recorded_guidance(result: dict) -> float | None:
    """The guidance scale a results file says it sampled at (its "guidance", its config's or its rollouts'), if it
    says."""
    for holder in (result, result.get("config") or {}, result.get("rollouts") or {}):
        if isinstance(holder, dict) and isinstance(holder.get("guidance"), (int, float)):
            return float(holder["guidance"])
    return None


def _is_shipped(stem: str, sha: str, shipped: str) -> bool:
    """Whether the checkpoint ``stem`` (a record key) with weights ``sha`` is a shipped one: it lies in the shipped
    folder (record key ``shipped``), or the shipped checkpoint of its name has the same weights (a rebuild's model,
    graded before the ship)."""
    if str(Path(stem).parent) == shipped:
        return True
    try:
        return read_header(REPO_ROOT / shipped / Path(stem).name)["weights_sha256"] == sha
    except (CheckpointError, OSError, KeyError):
        return False


def why_not_done(path: Path, shipped: Path | None = None, guidance: float = SHIPPED_GUIDANCE,
                 models: Sequence[str] = ()) -> str:
    """'' when the results JSON at ``path`` is a regrade of the shipped world models (see the module docstring)
    graded on every checkpoint named in ``models``, else the reason: missing, no record, stale, graded elsewhere,
    at another scale or without some of ``models``."""
    shipped = record_key(checkpoint_dir() if shipped is None else shipped)
    if not path.exists():
        return "not written yet"
    status = result_status(path)
    if status.state == "stale":
        return f"graded on {len(status.changed)} checkpoint(s) since replaced"
    if status.state != "current":
        return f"{status.state} of what it was graded on"
    result = json.loads(path.read_text())
    elsewhere = sorted({str(Path(stem).parent) for stem, sha in result[GRADED_ON].items()
                        if Path(stem).name.startswith("world_") and not _is_shipped(stem, sha, shipped)})
    if elsewhere:
        return f"graded on world models in {', '.join(elsewhere)} that are not the shipped ones"
    graded = {Path(stem).name for stem in result[GRADED_ON]}
    if lacking := [name for name in models if name not in graded]:
        return f"not graded on {', '.join(lacking)}"
    scale = recorded_guidance(result)
    if scale is not None and path.stem != SWEEP_RESULT and scale != guidance:
        return f"sampled at w {scale:g}; the shipped scale is {guidance:g}"
    return ""


def sweep_choice(results: Path, shipped: Path | None = None) -> float | None:
    """The scale that the guidance sweep in ``results`` chose for the shipped world models, if it has run on them."""
    path = results / f"{SWEEP_RESULT}.json"
    return None if why_not_done(path, shipped) else float(json.loads(path.read_text())["chosen"])


def guidance_gate(results: Path, guidance: float = SHIPPED_GUIDANCE, shipped: Path | None = None) -> str:
    """'' unless the sweep has chosen, for the shipped world models, another scale than ``guidance``; then what to
    do about it."""
    chosen = sweep_choice(results, shipped)
    if chosen is None or chosen == guidance:
        return ""
    return (f"the guidance sweep chose w {chosen:g} and SHIPPED_GUIDANCE is {guidance:g}: set SHIPPED_GUIDANCE = "
            f"{chosen:g} in gem4d_lite/models/world_model.py, commit, and run `gem4d-lite regrade` again")


def plan(results: Path, steps: Sequence[Step] = REGRADE, shipped: Path | None = None,
         guidance: float = SHIPPED_GUIDANCE) -> list[tuple[Step, str]]:
    """Each grader of ``steps`` with why it is not done ('' when it is)."""
    folder = checkpoint_dir() if shipped is None else shipped
    return [(step, "; ".join(f"{name}.json: {why}" for name in step.results
                             if (why := why_not_done(results / f"{name}.json", shipped, guidance,
                                                     step.models(folder)))))
            for step in steps]


def run_command(argv: list[str]) -> int:
    """Run one step's command in its own process (``gem4d-lite`` and ``python`` as this interpreter); its exit
    status."""
    head = {"gem4d-lite": [sys.executable, "-m", "gem4d_lite.cli"], "python": [sys.executable]}[argv[0]]
    return subprocess.call(head + argv[1:])


def run_plan(results: Path, steps: Sequence[Step] = REGRADE, finish: Sequence[Step] = FINISH,
             runner: Callable[[list[str]], int] = run_command, guidance: float = SHIPPED_GUIDANCE,
             shipped: Path | None = None, say: Callable[[str], None] = print) -> int:
    """Run the graders that are not done, in order, then (once all are) the finishing steps; stops at the first
    command that fails (its exit status is returned) and after the sweep when its choice is not the shipped
    scale (returns 3). 0 when the regrade is complete."""
    for step, why in plan(results, steps, shipped, guidance):
        if why:
            say(f"{step.name} (about {step.minutes} min): {why}\n  $ {' '.join(step.command(results))}")
            start = time.perf_counter()
            code = runner(step.command(results))
            if code:
                say(f"{step.name}: failed with exit status {code}; fix it and run again")
                return code
            say(f"{step.name}: done in {(time.perf_counter() - start) / 60:.1f} min")
        if gate := guidance_gate(results, guidance, shipped):
            say(gate)
            return 3
    for step in finish:
        say(f"{step.name}\n  $ {' '.join(step.command(results))}")
        if code := runner(step.command(results)):
            say(f"{step.name}: failed with exit status {code}; fix it and run again")
            return code
    say("regrade complete: commit results/ and docs/, then rewrite the prose that quotes the old numbers "
        "(docs/results.md, the README summary)")
    return 0
