"""The tables of the lever study (``results/levers.md``): every row over all validation clips, the share of the
latent ceiling per task, where the gripper ended and went, and each row paired with the reference clip by clip."""

from __future__ import annotations

import numpy as np

from gem4d_lite.studies.lever_list import (LEVERS, REFERENCE_ROW, SAMPLER_STEPS, SAMPLER_TITLE, TEMPERATURE_OF,
                                           TEMPERATURE_TITLE, TEMPERATURES)


def _cell(value: float, fmt: str) -> str:
    return "-" if value is None or not np.isfinite(value) else fmt.format(value)


COLUMNS = (("gripper_progress", "gripper progress", "{:.2f}"), ("gripper_of_ceiling", "of ceiling", "{:.2f}"),
           ("gripper_final_error_px", "gripper final error (px)", "{:.1f}"),
           ("object_progress", "block progress", "{:.2f}"), ("object_of_ceiling", "of ceiling", "{:.2f}"),
           ("object_final_error_px", "block final error (px)", "{:.1f}"), ("object_lost", "block lost", "{:.0%}"),
           ("gripper_wrong_way", "gripper wrong way", "{:.0%}"),
           ("other_object", "went for another of its kind", "{:.0%}"), ("reached_none", "reached none", "{:.0%}"))


def levers_markdown(result: dict) -> str:
    """One table over all validation clips, then per task for every row: the share of the ceiling, the gripper's
    final error and where the gripper went; then the rows paired with the reference."""
    summaries = result["summaries"]
    lines = ["| row | " + " | ".join(title for _, title, _ in COLUMNS) + " |", "|---|" + "---|" * len(COLUMNS)]
    for name, by_task in summaries.items():
        lines.append(f"| {name} | " + " | ".join(_cell(by_task["all"].get(k), f) for k, _, f in COLUMNS) + " |")
    tasks = [t for t in next(iter(summaries.values())) if t != "all"]
    lines += ["", "Path progress as a share of the VAE reconstruction's (gripper / block), per task:", "",
              "| row | " + " | ".join(tasks) + " |", "|---|" + "---|" * len(tasks)]
    for name, by_task in summaries.items():
        cells = [f"{_cell(by_task[t].get('gripper_of_ceiling'), '{:.2f}')} / "
                 f"{_cell(by_task[t].get('object_of_ceiling'), '{:.2f}')}" for t in tasks]
        lines.append(f"| {name} | " + " | ".join(cells) + " |")
    lines += ["", "The gripper's final-frame error (px, median over the task's clips), per task: a reach or a slide "
              "counts within 3 cm of its goal, 3-5 px at the 0.4-0.7 m the camera sees the gripper at:", "",
              "| row | " + " | ".join(tasks) + " |", "|---|" + "---|" * len(tasks)]
    for name, by_task in summaries.items():
        cells = [_cell(by_task[t].get("gripper_final_error_px"), "{:.1f}") for t in tasks]
        lines.append(f"| {name} | " + " | ".join(cells) + " |")
    lines += miss_markdown(summaries, tasks)
    lines += grounding_markdown(summaries, tasks)
    lines += choice_markdown(summaries, tasks)
    lines += paired_markdown(result.get("paired_with_reference", {}),
                             result.get("paired_final_error_with_reference", {}))
    costs = result["step_costs_s"]
    cost_text = ", ".join(f"{t} {1e3 * s:.0f} ms ({result['steps'][t]} steps)" for t, s in costs.items()
                          if t in result["steps"] and t in LEVERS)
    more = [f"{t} at {LEVERS[t]['compute']:g} times that" for t in result["steps"]
            if t in LEVERS and LEVERS[t].get("compute", 1.0) != 1.0]
    if SAMPLER_TITLE in result["steps"]:
        more.append(f"{SAMPLER_TITLE}: the reference sampled with {' and '.join(map(str, SAMPLER_STEPS))} Heun "
                    "steps instead of 20")
    if TEMPERATURE_TITLE in result["steps"]:
        more.append(f"{TEMPERATURE_TITLE}: the model of `{TEMPERATURE_OF}` sampled at w 2 from its starting noise "
                    f"times {' and '.join(f'{t:g}' for t in TEMPERATURES)}")
    split = {"val": "validation", "train": "TRAINING"}[result.get("split", "val")]
    lines += ["", f"{result['episodes']} {split} episodes, one rollout each (20 Heun steps, the protocol's noise "
              f"for generation 0). Lever runs: the base `none` recipe ({result['budget_steps']} steps, EMA "
              f"{result.get('base_ema_decay', 0.998)}, the reference row) with one change and the instruction "
              f"dropped in {result['instruction_dropout']:.0%} of the training clips, at the compute of "
              f"{result['budget_steps']} base steps ({1e3 * costs['reference']:.0f} CPU ms each on one thread): "
              f"{cost_text}" + "".join(f"; {m}" for m in more) + ". "
              + "Commands: " + "; ".join(f"`{c['command']}` ({c['minutes']:.1f} min)" for c in result["commands"])
              + "."]
    return "\n".join(lines) + "\n"


def miss_markdown(summaries: dict, tasks: list[str]) -> list[str]:
    """Lines of the per-task table of the gripper's final miss along / across its true path (rows graded before it
    was recorded are left out)."""
    rows = {name: by_task for name, by_task in summaries.items() if "gripper_across_px" in by_task["all"]}
    if not rows:
        return []
    lines = ["", "The gripper's final miss split along its true path (px short of the path's end; negative: past it) "
             "/ across it (px to the side), median over the task's clips (`eval.motion_grades.final_miss`):", "",
             "| row | all | " + " | ".join(tasks) + " |", "|---|---|" + "---|" * len(tasks)]
    for name, by_task in rows.items():
        cells = [" / ".join(_cell(by_task[t].get(k), "{:.1f}") for k in ("gripper_short_px", "gripper_across_px"))
                 for t in ["all", *tasks]]
        lines.append(f"| {name} | " + " | ".join(cells) + " |")
    return lines


def grounding_markdown(summaries: dict, tasks: list[str]) -> list[str]:
    """Lines of the per-task table of how far the gripper's and the block's last positions follow the scene
    (`eval.motion_grades.grounding_slope`; rows graded before it was recorded are left out)."""
    rows = {name: by_task for name, by_task in summaries.items() if "gripper_grounding" in by_task["all"]}
    if not rows:
        return []
    lines = ["", "Whether the parts end where each scene says (gripper / block): the slope of the followed last "
             "position on the true one over the task's clips (`eval.motion_grades.grounding_slope`), 1 where each "
             "clip ends where its scene asks, 0 where every clip ends at the task's usual place whatever the scene:",
             "", "| row | all | " + " | ".join(tasks) + " |", "|---|---|" + "---|" * len(tasks)]
    for name, by_task in rows.items():
        cells = [" / ".join(_cell(by_task[t].get(k), "{:.2f}") for k in ("gripper_grounding", "object_grounding"))
                 for t in ["all", *tasks]]
        lines.append(f"| {name} | " + " | ".join(cells) + " |")
    return lines


def choice_markdown(summaries: dict, tasks: list[str]) -> list[str]:
    """Lines of the per-task table of where the gripper went (rows graded before it was recorded are left out)."""
    rows = {name: by_task for name, by_task in summaries.items() if "other_object" in by_task["all"]}
    if not rows:
        return []
    lines = ["", "Where the gripper went in the true approach frame or the one before (`eval.target_choice`), per "
             "task: the share of clips in which it went for another block (another target, for a reach) than the "
             "instructed one / came within 8 px of none:", "",
             "| row | " + " | ".join(tasks) + " |", "|---|" + "---|" * len(tasks)]
    for name, by_task in rows.items():
        cells = [" / ".join(_cell(by_task[t].get(k), "{:.0%}") for k in ("other_object", "reached_none"))
                 for t in tasks]
        lines.append(f"| {name} | " + " | ".join(cells) + " |")
    return lines


def paired_markdown(paired: dict, paired_error: dict | None = None) -> list[str]:
    """Lines of the table of each row's paired difference from the reference (none when nothing is paired): path
    progress, and the gripper's final error where the row's per-clip errors were recorded (``paired_error``)."""
    if not paired:
        return []
    paired_error = paired_error or {}

    def cell(d: dict | None, fmt: str = "{:+.2f}") -> str:
        if d is None or not d["clips"]:
            return "-"
        return f"{fmt.format(d['difference'])} [{fmt.format(d['ci95'][0])}, {fmt.format(d['ci95'][1])}]"
    lines = ["", f"Paired with `{REFERENCE_ROW}`, clip by clip: the mean difference of path progress (a share of the "
             "path) and of the gripper's final error (px; negative: nearer its goal), 95 % bootstrap interval over "
             "the validation clips:", "",
             "| row | gripper | block | gripper final error (px) |", "|---|---|---|---|"]
    return lines + [f"| {name} | {cell(d['gripper'])} | {cell(d['object'])} | "
                    f"{cell(paired_error.get(name, {}).get('gripper'), '{:+.1f}')} |" for name, d in paired.items()]
