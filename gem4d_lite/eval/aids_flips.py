"""Where a threshold or an artifact of notebook 03's widget changes AIDS's success, and the clip it shows that on.

On most clips no single widget setting changes the outcome: with true depth, the fallback's mask
centroid carries the extraction even where every registration is rejected (a pick of the test split
succeeds with the jump threshold eps_t at 2 cm, under blur, under a collapse with the floor off).
`one_at_a_time` moves one knob at a time away from a base setting and reports where success differs
from the base; `search` does that over several clips and fault seeds within a time budget.

A scan of 7 test clips (3 picks, 2 bin tasks, 2 slides), 4 collapse / occlusion fault seeds each,
then the widget's ranges on the candidates, found the flips on a slide: its push phase is decided by
the EE height, which a wrong pose gets wrong. `WIDGET_CLIP` with `WIDGET_BASE` (a collapse on frame 4,
fault seed 1, default thresholds) succeeds: the fake frame's fit scores kappa 0.35, under the floor, and
its pose is interpolated. `WIDGET_FLIPS` are single changes that make it fail, each with the fake or a
lost frame's pose 2-18 cm off (every frame is scored, the fake against the frame it was faked from):

- kappa_floor 0.3 or lower: the fake frame's fit is kept (it lands within eps_t and eps_R);
- kappa_floor 0.9 (above every fit), eps_t 0.1 m or lower (the EE moves up to 10.6 cm between frames
  here) or eps_R 0.1 rad: every pose is rejected, and the fake frame, with no accepted neighbor to
  interpolate from, takes its collapsed mask's centroid (on the clean clip the floor at 0.9 succeeds);
- strength 0.25-0.5: a milder collapse whose fit (kappa 0.65) passes the floor and the jump test;
- delta 0.8 or more (a drop test that almost never fires): the re-anchored tracker loses the EE on frames 3 and 5;
- the "no gate" and "no fallback" variants.

An occlusion (fault seed 1: frames 4-5) instead of the collapse is a borderline case, left out of
`WIDGET_FLIPS`: its fits (kappa 0.6-0.7) pass the floor 3.7 cm off on one host (an AMD EPYC with AVX2
only), where the push still succeeds, and farther on the hosts where the flips were found, where it fails
(the rendered frames differ in their last float bits between CPUs).

Collapse fault seeds 1, 4, 6, 7 and 11 (of 0-11) flip with the floor at 0. kappa* never flips this clip:
kappa stays below 0.88 (a perfect fit scores ~0.87, which is why the default kappa* = 0.9 sits above
it: every fit goes through the jump test), and below it the floor still catches the fake frame.
kappa* matters only with the floor off, on a clip whose fake pose the jump test catches:
`KAPPA_STAR_CLIP` (a pick, collapse on frame 7, fake kappa 0.56) succeeds with the floor off and
kappa* >= 0.7, and fails with kappa* <= 0.5 (the fake pose skips the jump test; IK cannot reach it).

The tests (tests/eval/test_aids_flips.py) rerun the chosen flips, so the notebook's claims are checked.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from gem4d_lite.aids.config import AIDSConfig
from gem4d_lite.eval.aids_evaluate import VARIANTS, EpisodeReport, run_on_episode
from gem4d_lite.world.dataset import SEED_START
from gem4d_lite.world.episode import Episode, make_episode

# the widget's knobs and their defaults (notebook 03, section 8; `eval.aids_study.extract_with`'s arguments)
DEFAULTS = {"tau": 0.5, "delta": 0.3, "kappa_floor": 0.5, "kappa_star": 0.9, "eps_t": 0.3, "eps_R": 1.0,
            "fault": "none", "strength": 1.0, "fault_seed": 0, "variant": "full"}
# a coarse grid over the widget's slider ranges (what `one_at_a_time` tries by default)
GRID = {
    "tau": [0.0, 0.25, 0.75, 1.0],
    "delta": [0.0, 0.1, 0.6, 1.0],
    "kappa_floor": [0.0, 0.25, 0.4, 0.6, 0.75, 0.9],
    "kappa_star": [0.0, 0.5, 0.7, 0.8, 0.85, 1.0],
    "eps_t": [0.01, 0.05, 0.1, 0.2, 0.5],
    "eps_R": [0.05, 0.3, 0.6, 2.0, 3.14],
    "strength": [0.0, 0.5, 1.5, 2.0],
    "fault": ["none", "blur", "noise", "drop", "duplicate", "collapse", "occlusion"],
    "variant": list(VARIANTS),
}

WIDGET_CLIP = ("slide_block_to_target", "test", 506)  # task, split, offset of the seed in the split
WIDGET_BASE = {"fault": "collapse", "fault_seed": 1}  # succeeds with the default thresholds
WIDGET_FLIPS = (  # each one change makes WIDGET_BASE fail
    {"kappa_floor": 0.0},  # the fake frame's fit (kappa 0.35) is kept: it lands within eps_t, eps_R
    {"kappa_floor": 0.3},
    {"kappa_floor": 0.9},  # above every fit: the fake frame takes its collapsed mask's centroid
    {"eps_t": 0.1},  # the EE moves up to 10.6 cm between frames: every correct pose is rejected
    {"eps_R": 0.1},
    {"strength": 0.25},  # a milder collapse: its fit (kappa 0.65 at 0.5) passes the floor and the jump test
    {"strength": 0.5},
    {"delta": 0.8},  # the drop test off: the re-anchored tracker loses the EE on frames 3 and 5
)  # not {"fault": "occlusion"}: its fits land 3.7 cm off on one CPU (the push succeeds) and farther on others
FLOOR_SEEDS = (1, 4, 6, 7, 11)  # collapse fault seeds (of 0-11) that succeed at the default floor and fail at 0
KAPPA_STAR_CLIP = ("pick_up_block", "test", 503)
KAPPA_STAR_BASE = {"fault": "collapse", "fault_seed": 0, "kappa_floor": 0.0}  # succeeds: the jump test catches it
KAPPA_STAR_FLIP = {"kappa_star": 0.5}  # the fake fit (kappa 0.56) skips the jump test: IK cannot reach it


def clip_episode(clip: tuple[str, str, int]) -> Episode:
    """The episode of a (task, split, offset) clip."""
    task, split, offset = clip
    return make_episode(task, SEED_START[split] + offset)


def widget_config(setting: dict, base: AIDSConfig | None = None) -> AIDSConfig:
    """The AIDSConfig a widget setting runs with (as `extract_with` builds it); unknown keys are refused."""
    unknown = set(setting) - set(DEFAULTS)
    if unknown:
        raise ValueError(f"unknown widget knobs {sorted(unknown)}; choose among {', '.join(DEFAULTS)}")
    s = {**DEFAULTS, **setting}
    if s["variant"] not in VARIANTS:
        raise ValueError(f"unknown variant {s['variant']!r}; choose one of {', '.join(VARIANTS)}")
    config = (base or AIDSConfig()).with_(gate={"tau": float(s["tau"]), "delta": float(s["delta"])},
                                          pose={"kappa_star": float(s["kappa_star"]), "eps_t": float(s["eps_t"]),
                                                "eps_R": float(s["eps_R"]), "kappa_floor": float(s["kappa_floor"])})
    return config.with_(**VARIANTS[s["variant"]])


def run_setting(episode: Episode, setting: dict, base: AIDSConfig | None = None,
                keep_result: bool = False) -> EpisodeReport:
    """AIDS on `episode` at one widget setting (the defaults for the knobs it leaves out)."""
    s = {**DEFAULTS, **setting}
    return run_on_episode(episode, widget_config(setting, base), s["fault"], float(s["strength"]),
                          int(s["fault_seed"]), keep_result=keep_result)


@dataclass
class Trial:
    knob: str  # the knob moved away from the base ("" for the base itself)
    value: object
    setting: dict  # the whole setting (base + the change)
    success: bool
    status: str
    max_translation_error_m: float  # over every frame (a fake against the frame it was faked from)
    flips: bool  # success differs from the base's

    def row(self) -> str:
        change = "base" if not self.knob else f"{self.knob} = {self.value}"
        return (f"{change:24s} success {self.success!s:5s} ({self.status}), "
                f"largest EE error {1000 * self.max_translation_error_m:.0f} mm" + ("  <- flips" if self.flips else ""))


def _trial(episode, knob, value, setting, base_success, config) -> Trial:
    report = run_setting(episode, setting, config)
    err = report.translation_error
    worst = float(np.max(err[np.isfinite(err)])) if np.isfinite(err).any() else float("nan")
    flips = base_success is not None and bool(report.success) != base_success
    return Trial(knob, value, dict(setting), bool(report.success), report.status, worst, flips)


def one_at_a_time(episode: Episode, base: dict | None = None, grid: dict | None = None,
                  config: AIDSConfig | None = None, budget_s: float | None = None) -> list[Trial]:
    """The base setting, then each knob of `grid` moved alone to each of its values (values equal to the
    base's are skipped). First trial: the base; `flips` marks the trials whose success differs from it.
    Stops early (returning what it has) once `budget_s` seconds have passed."""
    base = dict(base or {})
    grid = GRID if grid is None else grid
    start = time.perf_counter()
    trials = [_trial(episode, "", None, base, None, config)]
    for knob, values in grid.items():
        for value in values:
            if budget_s is not None and time.perf_counter() - start > budget_s:
                return trials
            if {**DEFAULTS, **base}[knob] == value:
                continue
            trials.append(_trial(episode, knob, value, {**base, knob: value}, trials[0].success, config))
    return trials


def search(clips: list[tuple[str, str, int]], bases: list[dict], grid: dict | None = None,
           config: AIDSConfig | None = None, budget_s: float = 180.0) -> list[dict]:
    """`one_at_a_time` over clips x base settings within `budget_s` seconds in all: one dict per clip and base
    with its trials and the flipping ones (`flips`), in the order run."""
    start, out = time.perf_counter(), []
    for clip in clips:
        episode = clip_episode(clip)
        for base in bases:
            left = budget_s - (time.perf_counter() - start)
            if left <= 0:
                return out
            trials = one_at_a_time(episode, base, grid, config, budget_s=left)
            out.append({"clip": clip, "base": dict(base), "trials": trials,
                        "flips": [t for t in trials if t.flips]})
    return out


def flip_ranges(trials: list[Trial]) -> dict[str, list]:
    """{knob: the values at which success differs from the base} of `one_at_a_time`'s trials."""
    out: dict[str, list] = {}
    for t in trials:
        if t.flips:
            out.setdefault(t.knob, []).append(t.value)
    return out
