"""AIDS on world episodes: success, pose errors against the truth, and the fault-injection table.

`run_on_episode` extracts actions from an episode's frames (optionally corrupted by a fault),
replays them in the simulator from the episode's initial layout and compares the recovered EE
trajectory with the true `world_T_ee` of the frames it saw. `evaluate` does that for a list of
episodes and aggregates per task; `fault_table` crosses faults with the AIDS variants (full, no
gate, no fallback).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field, replace

import numpy as np
from tqdm.auto import tqdm

from gem4d_lite.aids.config import AIDSConfig
from gem4d_lite.aids.ee_pose import ee_pose_error
from gem4d_lite.aids.faults import inject_fault
from gem4d_lite.aids.pipeline import AIDSResult, GivenStages, extract_actions
from gem4d_lite.eval.replay import replay_actions
from gem4d_lite.world.episode import Episode
from gem4d_lite.world.tasks import TaskSpec

VARIANTS = {
    "full": {},
    "no gate": {"gate": {"enabled": False}},
    "no fallback": {"pose": {"fallback": False}},
}


@dataclass
class EpisodeReport:
    task: str
    seed: int
    fault: str
    success: bool
    status: str
    reason: str
    translation_error: np.ndarray  # (F',) meters per frame seen (a fake against the frame it was faked from;
    #                                 nan where AIDS has no pose)
    rotation_error: np.ndarray  # (F',) radians (gripper symmetry taken into account)
    events: list[str] = field(default_factory=list)
    seconds: float = 0.0
    stage_seconds: dict = field(default_factory=dict)
    result: AIDSResult | None = None

    def to_dict(self) -> dict:
        return {"task": self.task, "seed": self.seed, "fault": self.fault, "success": self.success,
                "status": self.status, "reason": self.reason,
                "translation_error_m": [None if np.isnan(x) else float(x) for x in self.translation_error],
                "rotation_error_rad": [None if np.isnan(x) else float(x) for x in self.rotation_error],
                "events": self.events, "seconds": self.seconds, "stage_seconds": self.stage_seconds}


def run_on_episode(episode: Episode, config: AIDSConfig = AIDSConfig(), fault: str = "none", strength: float = 1.0,
                   fault_seed: int = 0, keep_result: bool = False, depth_fn=None,
                   given: GivenStages = GivenStages()) -> EpisodeReport:
    """AIDS on one episode (its frames and depth, corrupted by `fault`), replayed in the simulator.

    With ``config.depth_source == "estimator"`` the depth AIDS sees is ``depth_fn(frames)`` of the
    (corrupted) frames, uint8 (F, H, W, 3) -> meters (F, H, W), e.g. the shipped evaluation depth
    estimator (`gem4d_lite.checkpoints.loaders.depth_function()`); aids does not load models itself.
    ``given``: stage outputs that replace AIDS's own (the attribution study's swaps, built by the caller).
    """
    ee_masks = episode.instance == episode.instance_names.index("gripper")
    clip = inject_fault(episode.rgb, episode.depth, fault, strength, np.random.default_rng(fault_seed), ee_masks,
                        world_T_ee=episode.world_T_ee)
    if config.depth_source == "estimator":
        if depth_fn is None:
            raise ValueError("depth_source='estimator' needs depth_fn, "
                             "e.g. gem4d_lite.checkpoints.loaders.depth_function()")
        depth = np.asarray(depth_fn(clip.rgb), dtype=np.float32)
        if depth.shape != clip.depth.shape:
            raise ValueError(f"depth_fn returned shape {depth.shape}, expected {clip.depth.shape}")
        clip = replace(clip, depth=depth)
    src = clip.truth_frame  # a fake frame's truth: the frame it was faked from (aids.faults)
    cams = episode.world_T_cam[src]
    start = time.perf_counter()
    result = extract_actions(clip.rgb, clip.depth, episode.K, episode.world_T_cam[0], episode.instruction,
                             episode.joints[0], config, world_T_cam=cams, given=given)
    seconds = time.perf_counter() - start
    F = len(src)
    t_err, r_err = np.full(F, np.nan), np.full(F, np.nan)
    if result.trajectory is not None:
        for t in range(F):  # every frame has a truth, a faked one included
            t_err[t], r_err[t] = ee_pose_error(result.trajectory[t], clip.world_T_ee[t])
    success = False
    if result.ok:
        spec = TaskSpec(episode.task, episode.instruction, episode.task_objects)
        success, _ = replay_actions(result, episode.layout(), spec, episode.joints[0], episode.gripper[0],
                                    substeps=episode.config["substeps"])
    return EpisodeReport(episode.task, episode.seed, fault, bool(success), result.status, result.reason, t_err, r_err,
                         result.events, seconds, dict(result.seconds), result if keep_result else None)


def summarize(reports: list[EpisodeReport]) -> dict:
    """Success rate and median pose errors (over all seen frames) of a list of reports."""
    t = np.concatenate([r.translation_error for r in reports]) if reports else np.zeros(0)
    r = np.concatenate([r.rotation_error for r in reports]) if reports else np.zeros(0)
    return {
        "episodes": len(reports),
        "success_rate": float(np.mean([x.success for x in reports])) if reports else float("nan"),
        "median_translation_error_m": float(np.nanmedian(t)) if np.isfinite(t).any() else float("nan"),
        "median_rotation_error_deg": float(np.degrees(np.nanmedian(r))) if np.isfinite(r).any() else float("nan"),
        "p90_translation_error_m": float(np.nanpercentile(t, 90)) if np.isfinite(t).any() else float("nan"),
        "failed_extractions": int(sum(x.status != "ok" for x in reports)),
        "mean_seconds": float(np.mean([x.seconds for x in reports])) if reports else float("nan"),
    }


def evaluate(episodes: list[Episode], config: AIDSConfig = AIDSConfig(), fault: str = "none",
             strength: float = 1.0, progress: bool = False, depth_fn=None) -> tuple[dict, list[EpisodeReport]]:
    """Per-task and overall summaries of AIDS on the episodes; also the per-episode reports."""
    reports = [run_on_episode(ep, config, fault, strength, fault_seed=ep.seed, depth_fn=depth_fn)
               for ep in tqdm(episodes, desc=f"AIDS ({fault})", disable=not progress)]
    tasks = sorted({r.task for r in reports})
    table = {task: summarize([r for r in reports if r.task == task]) for task in tasks}
    table["all"] = summarize(reports)
    return table, reports


def fault_table(episodes: list[Episode], faults: list[str], base: AIDSConfig = AIDSConfig(),
                variants: dict = VARIANTS, strength: float = 1.0, progress: bool = False, depth_fn=None) -> dict:
    """{variant: {fault: summary over all episodes}} (``depth_fn``: as in :func:`run_on_episode`)."""
    out = {}
    for name, changes in variants.items():
        config = base.with_(**changes)
        out[name] = {}
        for fault in faults:
            summary, _ = evaluate(episodes, config, fault, strength, progress=progress, depth_fn=depth_fn)
            out[name][fault] = summary["all"]
    return out


def task_table_markdown(table: dict) -> str:
    """Markdown of `evaluate`'s per-task summary."""
    lines = ["| task | episodes | success | median EE translation error | median EE rotation error | "
             "p90 translation error | failed extractions | s per clip |", "|---|---|---|---|---|---|---|---|"]
    for task, row in table.items():
        lines.append(f"| {task} | {row['episodes']} | {row['success_rate']:.0%} | "
                     f"{row['median_translation_error_m'] * 1000:.1f} mm | {row['median_rotation_error_deg']:.1f} deg | "
                     f"{row['p90_translation_error_m'] * 1000:.1f} mm | {row['failed_extractions']} | "
                     f"{row['mean_seconds']:.2f} |")
    return "\n".join(lines)


def fault_table_markdown(table: dict) -> str:
    """Markdown of `fault_table`: success (and median translation error) per variant and fault."""
    variants = list(table)
    faults = list(next(iter(table.values())))
    lines = ["| fault | " + " | ".join(variants) + " |", "|---|" + "---|" * len(variants)]
    for fault in faults:
        cells = [f"{table[v][fault]['success_rate']:.0%} ({table[v][fault]['median_translation_error_m'] * 1000:.1f} mm)"
                 for v in variants]
        lines.append(f"| {fault} | " + " | ".join(cells) + " |")
    return "\n".join(lines)
