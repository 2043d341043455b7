"""The whole benchmark: every measurement of the kit in one run, printed as a table of ratios.

Each row holds a measured value, what it is compared with (another measurement of the same run,
or the issue's goal) and their ratio. ``gem4d-lite bench`` prints it; ``--skip-tests`` leaves out
the slowest rows (the test suite and the notebooks, ~5 min).
"""

from __future__ import annotations

import os
import subprocess
import sys
import tempfile
import time
import xml.etree.ElementTree as ET
from dataclasses import asdict, dataclass
from pathlib import Path

import torch
from tqdm.auto import tqdm

from gem4d_lite.bench.aids_speed import aids_seconds
from gem4d_lite.bench.host import cpu_model, simd_level
from gem4d_lite.bench.rendering import render_fps
from gem4d_lite.bench.world_model import (compile_speed, measure_sizes, measure_world_model, mm_flops_per_second,
                                          wait_policy_speed)
from gem4d_lite.paths import REPO_ROOT

DEMO_GOAL_S = 60.0
SUITE_GOAL_S = 600.0
NOTEBOOK_GOAL_S = 120.0
AIDS_GOAL_S = 0.5


@dataclass
class Row:
    """One line of the table: ``value`` (in ``unit``) against ``reference`` (a measurement of the
    same run, or a goal), ``ratio`` = value / reference, and the goal for that ratio in words."""

    name: str
    value: float
    unit: str
    reference: float
    reference_name: str
    goal: str

    @property
    def ratio(self) -> float:
        return self.value / self.reference if self.reference else float("nan")


def world_model_rows(**measure) -> list[Row]:
    """Training FLOP/s / torch.mm, joint step / video step, sampling with / without the branch, and
    the step with 4x finer tokens / the shipped step (``measure``: keyword arguments of :func:`measure_world_model`)."""
    s = measure_world_model(**measure)
    achieved = s.video_flops_per_step / s.step_none_s
    identical = "bit-identical" if s.bit_identical else "NOT bit-identical"
    return [
        Row("video DiT training FLOP/s", achieved / 1e9, "GFLOP/s", s.mm_flops_per_s / 1e9,
            "fp32 torch.mm 512^3, GFLOP/s", ">= 0.5"),
        Row(f"training step dynamic (batch {s.batch})", s.step_dynamic_s * 1e3, "ms", s.step_none_s * 1e3,
            "step none, ms", "<= 1.25"),
        Row(f"sampling with geometry branch ({s.sample_clips} clips)", s.sample_with_branch_s, "s",
            s.sample_without_branch_s, f"branch removed, s ({identical})", "1.00"),
        Row(f"training step none, {s.fine_tokens_per_frame} tokens per frame", s.step_fine_tokens_s * 1e3, "ms",
            s.step_none_s * 1e3, "step none (shipped tokens), ms", "(cost of finer tokens)"),
    ]


def size_rows(**measure) -> list[Row]:
    """Video-DiT training FLOP/s / fp32 torch.mm at the shipped size, twice the width and 8x8-pixel tokens,
    then the compiled step against the eager one (and how many steps pay for the compile)."""
    sizes = measure_sizes(**measure)
    mm = mm_flops_per_second()
    rows = [Row(f"video DiT training FLOP/s, {s.name} ({s.step_s * 1e3:.0f} ms/step)", s.flops_per_s / 1e9,
                "GFLOP/s", mm / 1e9, "fp32 torch.mm 512^3, GFLOP/s", ">= 0.5") for s in sizes]
    rows += [Row(f"bf16 autocast step, {s.name}", s.bf16_step_s * 1e3, "ms", s.step_s * 1e3, "fp32 step, ms",
                 "(< 1 pays)") for s in sizes if s.bf16_step_s is not None]
    policy = wait_policy_speed()
    rows.append(Row("training step, OMP_WAIT_POLICY=PASSIVE (fresh process)", policy["PASSIVE"] * 1e3, "ms",
                    policy["default"] * 1e3, "default wait policy, ms", "(thread setting)"))
    eager, compiled, first = compile_speed()
    saved = eager - compiled
    pays = f"pays after {first / saved:.0f} steps" if saved > 0 else "never pays"
    rows.append(Row(f"torch.compile step, shipped (first step {first:.0f} s: {pays})", compiled * 1e3, "ms",
                    eager * 1e3, "eager step, ms", "(optional)"))
    return rows


def rendering_rows() -> list[Row]:
    fps, bare = render_fps()
    return [Row("rendering 64x64", fps, "frames/s", bare, "bare embree cast of the same rays", "(floor)")]


def aids_rows(episodes_per_task: int = 4) -> list[Row]:
    """AIDS per clip against its goal, then each stage's share of it."""
    totals, stages = aids_seconds(episodes_per_task)
    total = float(totals.mean())
    rows = [Row(f"AIDS per clip ({len(totals)} clips)", total, "s", AIDS_GOAL_S, "goal, s", "<= 1")]
    rows += [Row(f"  stage: {name}", seconds, "s", total, "AIDS per clip, s", "(share)") for name, seconds in stages.items()]
    return rows


def demo_rows() -> list[Row]:
    """Wall time of ``gem4d-lite demo`` as a user runs it (a fresh interpreter, imports included)."""
    with tempfile.TemporaryDirectory() as out:
        start = time.perf_counter()
        subprocess.run([sys.executable, "-m", "gem4d_lite.cli", "demo", "--no-progress", "--out", out],
                       check=True, capture_output=True)
        seconds = time.perf_counter() - start
    return [Row("gem4d-lite demo", seconds, "s", DEMO_GOAL_S, "goal, s", "<= 1")]


def test_rows() -> list[Row]:
    """The README's test command (``python -m pytest``) and each notebook's test, from pytest's JUnit XML."""
    if not (REPO_ROOT / "tests").is_dir():
        raise FileNotFoundError(f"no tests/ under {REPO_ROOT}: run the benchmark from a checkout")
    with tempfile.TemporaryDirectory() as tmp:
        xml = Path(tmp) / "junit.xml"
        start = time.perf_counter()
        subprocess.run([sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider", f"--junitxml={xml}"],
                       cwd=REPO_ROOT, check=False, capture_output=True)
        seconds = time.perf_counter() - start
        notebooks = notebook_seconds(xml)
        outcome = suite_outcome(xml)
    rows = [Row(f"test suite (python -m pytest; {outcome})", seconds, "s", SUITE_GOAL_S, "goal, s", "<= 1")]
    rows += [Row(f"  notebook {Path(name).stem} (quick mode)", value, "s", NOTEBOOK_GOAL_S, "goal, s", "<= 1")
             for name, value in notebooks.items()]
    return rows


def suite_outcome(junit_xml: str | Path) -> str:
    """'N passed' or 'N passed, M failed' (failures + errors) from a JUnit XML report."""
    root = ET.parse(junit_xml).getroot()
    suites = [root] if root.tag == "testsuite" else list(root.iter("testsuite"))
    total = sum(int(x.get("tests", 0)) for x in suites)
    bad = sum(int(x.get("failures", 0)) + int(x.get("errors", 0)) for x in suites)
    skipped = sum(int(x.get("skipped", 0)) for x in suites)
    passed = total - bad - skipped
    return f"{passed} passed" + (f", {bad} failed" if bad else "") + (f", {skipped} skipped" if skipped else "")


def notebook_seconds(junit_xml: str | Path) -> dict[str, float]:
    """Seconds of each ``test_notebook_runs_without_errors[<notebook>]`` case in a JUnit XML report."""
    cases = ET.parse(junit_xml).getroot().iter("testcase")
    prefix = "test_notebook_runs_without_errors["
    return {c.get("name")[len(prefix):-1]: float(c.get("time")) for c in cases
            if c.get("name", "").startswith(prefix)}


def run_bench(skip_tests: bool = False, progress: bool = True) -> list[Row]:
    """Every measurement, one after the other on a quiet machine (the rows' order is the table's)."""
    parts = [world_model_rows, size_rows, rendering_rows, aids_rows, demo_rows] + ([] if skip_tests else [test_rows])
    rows: list[Row] = []
    for part in tqdm(parts, desc="bench", disable=not progress):
        rows += part()
    return rows


def machine_line() -> str:
    return (f"machine: {cpu_model()} ({', '.join(simd_level()) or 'no AVX2'}), {os.cpu_count()} cores, torch threads "
            f"{torch.get_num_threads()}, torch {torch.__version__}, python {sys.version.split()[0]}")


def format_table(rows: list[Row]) -> str:
    """Fixed-width text: measurement, value, what it is compared with, ratio, goal of the ratio."""
    lines = [machine_line(), "",
             f"{'measurement':54s} {'value':>17s}   {'against':52s} {'ratio':>6s}  goal"]
    for r in rows:
        against = f"{r.reference:.4g} {r.reference_name}"
        lines.append(f"{r.name:54s} {r.value:9.4g} {r.unit:7s}   {against:52s} {r.ratio:6.2f}  {r.goal}")
    return "\n".join(lines)


def as_json(rows: list[Row]) -> dict:
    return {"machine": machine_line(), "rows": [{**asdict(r), "ratio": r.ratio} for r in rows]}
