"""Which AIDS stage costs the closed loop its success? Swap one stage's input for the truth at a time.

On true videos with the closed loop's settings (the evaluation depth estimator's depth, the camera
estimated from the video), AIDS runs once as is and once per swap, where the EVALUATION reads the
episode's truth and hands it to AIDS (`aids.pipeline.GivenStages`, or the config's true depth /
camera); AIDS itself never reads it. Rows:

- **AIDS (estimated depth, estimated camera)**: the closed loop's ceiling;
- **true depth**: `depth_source="true"`;
- **true camera**: `camera_source="true"` (the episode's camera poses);
- **true EE pose**: the episode's world_T_ee per frame replaces the recovered trajectory;
- **true object pose and grasp**: the expert's top-down grasp on the true block pose and the true
  block center (pick, put) and the true bin center (put); reach and slide use no object pose
  (their actions are the EE trajectory), so this row equals the first there;
- **true gripper schedule**: the episode's gripper (open where it is more than `OPEN_FRACTION`
  of the expert's open command, else closed) replaces the rule-based opening per video frame;
- **all true**: every swap at once.

Also reported, from the first row: the EE pose error against the truth and the share of frames
whose registration passed the temporal/confidence check (the rest come from the fallback).
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np
from tqdm.auto import tqdm

from gem4d_lite.aids.config import AIDSConfig
from gem4d_lite.aids.pipeline import GivenStages
from gem4d_lite.aids.trajectory import CLOSED, OPEN
from gem4d_lite.checkpoints.loaders import load_vae, load_world_model
from gem4d_lite.eval.aids_evaluate import EpisodeReport, run_on_episode
from gem4d_lite.eval.closed_loop import closed_loop
from gem4d_lite.eval.protocol import guidance_words, noise_seed, require_guidable
from gem4d_lite.models.world_model import SHIPPED_GUIDANCE, sampling_guidance
from gem4d_lite.world import assets
from gem4d_lite.world.dataset import SEED_START
from gem4d_lite.world.episode import Episode, make_episode
from gem4d_lite.world.tasks import OPEN as EXPERT_OPEN
from gem4d_lite.world.tasks import TASKS, grasp_yaw, top_down

BASE = AIDSConfig(depth_source="estimator", camera_source="estimated")
OPEN_FRACTION = 0.9  # a true opening above this fraction of the expert's open command counts as "open"
ROWS = ("AIDS (estimated depth, estimated camera)", "true depth", "true camera", "true EE pose",
        "true object pose and grasp", "true gripper schedule", "all true")
GRASP_TASKS = ("pick_up_block", "put_block_in_bin")


@dataclass(frozen=True)
class Swap:
    """One row: the AIDS config and the truth handed to AIDS."""

    config: AIDSConfig
    given: GivenStages


def true_object_stages(episode: Episode) -> GivenStages:
    """The expert's grasp on the true block pose, the block center and the bin center (pick / put only)."""
    if episode.task not in GRASP_TASKS:
        return GivenStages()
    pose = episode.object_poses[episode.task_objects["block"]][0]
    center = pose[:3, 3] + np.array([0.0, 0.0, assets.BLOCK_SIZE / 2])
    place = episode.object_poses["bin"][0][:3, 3].copy() if episode.task == "put_block_in_bin" else None
    return GivenStages(grasp=top_down(center, grasp_yaw(pose)), object_center=center, place_point=place)


def true_gripper(episode: Episode) -> np.ndarray:
    """(F,) opening commands (m) read from the episode's gripper: OPEN where it is open, else CLOSED."""
    return np.where(episode.gripper > OPEN_FRACTION * EXPERT_OPEN, OPEN, CLOSED)


def swaps(episode: Episode) -> dict[str, Swap]:
    """The rows of the table for one episode (the truth each row hands to AIDS)."""
    objects = true_object_stages(episode)
    ee = GivenStages(world_T_ee=episode.world_T_ee)
    gripper = GivenStages(gripper=true_gripper(episode))
    everything = GivenStages(world_T_ee=episode.world_T_ee, grasp=objects.grasp, object_center=objects.object_center,
                             place_point=objects.place_point, gripper=gripper.gripper)
    truth = BASE.with_(depth_source="true", camera_source="true")
    return {ROWS[0]: Swap(BASE, GivenStages()), ROWS[1]: Swap(BASE.with_(depth_source="true"), GivenStages()),
            ROWS[2]: Swap(BASE.with_(camera_source="true"), GivenStages()), ROWS[3]: Swap(BASE, ee),
            ROWS[4]: Swap(BASE, objects), ROWS[5]: Swap(BASE, gripper), ROWS[6]: Swap(truth, everything)}


def attribution_episodes(split: str, per_task: int) -> list[Episode]:
    """The first `per_task` episodes of every task in a split ("val" or "test"), task-major."""
    return [make_episode(task, SEED_START[split] + i) for task in TASKS for i in range(per_task)]


def ee_pose_stats(reports: list[EpisodeReport]) -> dict:
    """Median EE translation (m) / rotation (deg) error and the share of frames whose registration passed the check."""
    t = np.concatenate([r.translation_error for r in reports])
    r = np.concatenate([r.rotation_error for r in reports])
    accepted = [x.result.recovered.accepted for x in reports if x.result is not None and x.result.recovered is not None]
    later = np.concatenate([a[1:] for a in accepted]) if accepted else np.zeros(0, dtype=bool)
    accepted = np.concatenate(accepted) if accepted else np.zeros(0, dtype=bool)
    return {"frames": int(np.isfinite(t).sum()),
            "median_translation_error_m": float(np.nanmedian(t)) if np.isfinite(t).any() else float("nan"),
            "median_rotation_error_deg": float(np.degrees(np.nanmedian(r))) if np.isfinite(r).any() else float("nan"),
            "registration_accepted_share": float(accepted.mean()) if len(accepted) else float("nan"),
            "registration_accepted_share_after_frame0": float(later.mean()) if len(later) else float("nan")}


def run_attribution(episodes: list[Episode], depth_fn, progress: bool = True) -> dict:
    """{"rows": {row: {task or "all": success rate}}, "ee_pose": {...}, "outcomes": [...]} over the episodes.

    depth_fn: uint8 frames (F, H, W, 3) -> meters (F, H, W), run once per episode and reused by every row.
    """
    outcomes, base_reports = [], []
    for episode in tqdm(episodes, desc="AIDS attribution", disable=not progress):
        depth = np.asarray(depth_fn(episode.rgb), dtype=np.float32)
        row = {"task": episode.task, "seed": int(episode.seed)}
        for name, swap in swaps(episode).items():
            report = run_on_episode(episode, swap.config, depth_fn=lambda frames, d=depth: d, given=swap.given,
                                    keep_result=name == ROWS[0])
            row[name] = bool(report.success)
            if name == ROWS[0]:
                base_reports.append(report)
                row["stage"] = "success" if report.success else (report.result.stage or "replay")
        outcomes.append(row)
    tasks = [t for t in TASKS if any(o["task"] == t for o in outcomes)]
    rows = {name: {**{t: float(np.mean([o[name] for o in outcomes if o["task"] == t])) for t in tasks},
                   "all": float(np.mean([o[name] for o in outcomes]))} for name in ROWS}
    ee = {t: ee_pose_stats([r for r in base_reports if r.task == t]) for t in tasks}
    ee["all"] = ee_pose_stats(base_reports)
    return {"rows": rows, "ee_pose": ee, "outcomes": outcomes}


ROLLOUT_ROWS = (ROWS[0], "without the shape fits", *ROWS[2:6], "all true but depth")


def rollout_attribution(episodes: list[Episode], stem, depth_fn, generation: int = 0, steps: int = 20,
                        progress: bool = True, guidance: float = SHIPPED_GUIDANCE) -> dict:
    """The swaps on world-model rollouts of the episodes: AIDS on the generated frames and their estimated depth.

    The truth handed in is the episode's (the video the instruction should have produced): a rollout
    has no true depth, so the depth row is left out, and "without the shape fits" runs the previous
    AIDS (no shape fits, insertions or start anchoring) on the same rollout. stem: a world-model checkpoint,
    sampled at classifier-free guidance scale ``guidance`` (default: the shipped models').
    """
    require_guidable([stem], guidance)
    video, model_config, _ = load_world_model(stem)
    vae, tokenizer = load_vae(), model_config.tokenizer()
    before = BASE.with_(shape={"enabled": False}, pose={"anchor_start": False})
    outcomes, reports = [], []
    for episode in tqdm(episodes, desc=f"rollout attribution {Path(stem).name}", disable=not progress):
        run = closed_loop(episode, video, vae, tokenizer, depth_fn, noise_seed(episode.seed, generation, 0), steps,
                          guidance=sampling_guidance(model_config, guidance))
        reports.append(run.report)
        dreamed = replace(episode, rgb=run.generated, depth=run.depth)
        depth = lambda frames, d=run.depth: d  # noqa: E731
        rows = swaps(episode)
        row = {"task": episode.task, "seed": int(episode.seed), ROWS[0]: bool(run.report.success),
               "without the shape fits": bool(run_on_episode(dreamed, before, depth_fn=depth).success)}
        for name in ROWS[2:6]:
            row[name] = bool(run_on_episode(dreamed, rows[name].config, depth_fn=depth, given=rows[name].given).success)
        all_but_depth = rows[ROWS[6]]
        row["all true but depth"] = bool(run_on_episode(dreamed, all_but_depth.config.with_(depth_source="estimator"),
                                                        depth_fn=depth, given=all_but_depth.given).success)
        outcomes.append(row)
    tasks = [t for t in TASKS if any(o["task"] == t for o in outcomes)]
    return {"rows": {name: {**{t: float(np.mean([o[name] for o in outcomes if o["task"] == t])) for t in tasks},
                            "all": float(np.mean([o[name] for o in outcomes]))} for name in ROLLOUT_ROWS},
            "ee_pose": {**{t: ee_pose_stats([r for r in reports if r.task == t]) for t in tasks},
                        "all": ee_pose_stats(reports)},
            "outcomes": outcomes, "model": str(stem), "guidance": guidance}


def markdown(result: dict, split: str, per_task: int, command: str, seconds: float) -> str:
    """The attribution table and the EE pose table as Markdown."""
    columns = [*[t for t in TASKS if t in result["rows"][ROWS[0]]], "all"]
    lines = ["# AIDS attribution: success when one stage's input is the truth", "",
             f"{per_task} {split} episodes per task, true videos; first row = the closed loop's settings "
             f"(estimated depth, estimated camera). Command: `{command}` ({seconds / 60:.1f} min).", "",
             "| swapped in | " + " | ".join(columns) + " |", "|---|" + "---|" * len(columns)]
    for name, rates in result["rows"].items():
        lines.append(f"| {name} | " + " | ".join(f"{rates[c]:.0%}" for c in columns) + " |")
    lines += ["", "## EE pose on estimated depth (first row)", "", *ee_pose_table(result["ee_pose"]), "",
              "Frame 0 is the start pose the robot knows (`PoseConfig.anchor_start`) and always passes; "
              "the other frames come from the geometry-kinematics fallback where the registration fails the check."]
    return "\n".join(lines) + "\n"


def ee_pose_table(stats: dict) -> list[str]:
    """Markdown rows of :func:`ee_pose_stats` per task."""
    lines = ["| task | frames | median translation error | median rotation error | registration passes the check "
             "| same, frames after 0 |", "|---|---|---|---|---|---|"]
    for task, s in stats.items():
        lines.append(f"| {task} | {s['frames']} | {s['median_translation_error_m'] * 1000:.1f} mm | "
                     f"{s['median_rotation_error_deg']:.1f} deg | {s['registration_accepted_share']:.0%} | "
                     f"{s['registration_accepted_share_after_frame0']:.0%} |")
    return lines


def rollout_markdown(result: dict, per_task: int) -> str:
    """The rollout attribution rows as a Markdown section."""
    columns = [*[t for t in TASKS if t in result["rows"][ROWS[0]]], "all"]
    scale = guidance_words(result.get("guidance", 1.0))
    lines = ["", f"## On world-model rollouts ({Path(result['model']).name}, {per_task} episodes per task, one rollout "
             f"each{scale}; estimated depth on the generated frames)", "",
             "| swapped in | " + " | ".join(columns) + " |", "|---|" + "---|" * len(columns)]
    for name, rates in result["rows"].items():
        lines.append(f"| {name} | " + " | ".join(f"{rates[c]:.0%}" for c in columns) + " |")
    if "ee_pose" in result:
        lines += ["", "EE pose of AIDS on the rollouts (first row), against the episode's true EE path: the error "
                  "measures the generated motion and its extraction together.", "", *ee_pose_table(result["ee_pose"])]
    return "\n".join(lines) + "\n"
