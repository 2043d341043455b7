"""Where AIDS fails when it sees estimated instead of true depth, on true frames of VALIDATION episodes.

For each depth estimator given (checkpoint stems; default the shipped one), runs AIDS with the camera
estimated from the video (the closed loop's settings) on the first ``--per-task`` validation episodes of
every task, replays the actions, and prints per estimator: the depth error on those frames, successes,
and the failures grouped by stage and reason. Validation seeds by default, so nothing here is tuned on the
test episodes of Table 2 (`--split test` grades those, once, at the end).

    gem4d-lite aids-depth [--per-task 6] [--estimators STEM ...] [--out results/aids_depth.json] [--no-shapes]
                          [--split val|test]

--no-shapes runs the method without the known-shape fits (no known-shape fits, insertions or start anchoring).
"""

from __future__ import annotations

import collections
from pathlib import Path

import numpy as np
from tqdm.auto import tqdm

from gem4d_lite.checkpoints.loaders import depth_function
from gem4d_lite.eval.aids_evaluate import run_on_episode
from gem4d_lite.eval.closed_loop import CLOSED_LOOP_AIDS
from gem4d_lite.eval.task_success import SuccessConfig, table2_episodes
from gem4d_lite.metrics.depth import depth_metrics
from gem4d_lite.world.dataset import SEED_START
from gem4d_lite.world.episode import make_episode
from gem4d_lite.world.tasks import TASKS


BEFORE_ISSUE_23 = CLOSED_LOOP_AIDS.with_(shape={"enabled": False}, pose={"anchor_start": False})


def diagnose(stem: Path, episodes: list, progress: bool = True, config=CLOSED_LOOP_AIDS) -> dict:
    """AIDS on ``episodes`` with the depth of estimator ``stem``: successes, failures by stage, AbsRel."""
    depth_fn = depth_function(stem)
    outcomes, abs_rel = [], []
    for episode in tqdm(episodes, desc=stem.name, disable=not progress):
        depth = depth_fn(episode.rgb)
        abs_rel.append(np.mean([depth_metrics(depth[f], episode.depth[f])["abs_rel"] for f in range(len(depth))]))
        report = run_on_episode(episode, config, depth_fn=lambda frames, d=depth: d, keep_result=True)
        result = report.result
        stage = "replay" if result.ok else result.stage  # "replay": every stage passed, the replay failed
        outcomes.append({"task": episode.task, "seed": int(episode.seed), "success": bool(report.success),
                         "stage": "success" if report.success else stage,
                         "reason": "" if result.ok else result.reason})
    failures = collections.Counter(o["stage"] for o in outcomes if not o["success"])
    by_task = {t: float(np.mean([o["success"] for o in outcomes if o["task"] == t])) for t in TASKS
               if any(o["task"] == t for o in outcomes)}
    return {"estimator": str(stem), "episodes": len(episodes), "successes": sum(o["success"] for o in outcomes),
            "success_by_task": by_task,
            "abs_rel": float(np.mean(abs_rel)), "failures_by_stage": dict(failures), "outcomes": outcomes}


def diagnosis_episodes(split: str, per_task: int) -> list:
    """The first ``per_task`` validation episodes of every task, or (``split="test"``) mini Table 2's test episodes."""
    if split == "test":
        return table2_episodes(SuccessConfig(episodes_per_task=per_task))
    return [make_episode(task, SEED_START["val"] + i) for task in TASKS for i in range(per_task)]


def summary_lines(result: dict, label: str | None = None) -> list[str]:
    """What one estimator's diagnosis says (under ``label``, default its stem): successes, AbsRel, failures by
    stage, success by task, the reasons."""
    lines = [f"{label or result['estimator']}: {result['successes']}/{result['episodes']} succeed, AbsRel "
             f"{result['abs_rel']:.4f}, failures by stage {result['failures_by_stage']}",
             "    by task: " + ", ".join(f"{t} {r:.0%}" for t, r in result["success_by_task"].items())]
    reasons = collections.Counter(o["reason"].split(":")[-1].strip() for o in result["outcomes"] if o["reason"])
    lines += [f"    {count} x {reason}" for reason, count in reasons.most_common()]
    return lines
