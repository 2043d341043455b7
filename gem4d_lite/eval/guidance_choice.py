"""The guidance scale to ship, chosen on validation episodes by the closed loop (docs/design.md §10).

For each scale w of a sweep, every seed of each variant rolls out k generations of the same validation
episodes (mini Table 2's episodes, drawn from the validation split; the same noise for every w and model), AIDS
extracts the actions and the simulator replays them. The table gives the success per task and overall (mean ±
sd over seeds), the median EE error of the extracted path, and, per variant and for all variants together, the
paired difference to w = 1 (the same episodes, seeds and noise). The choice is the scale with the highest
success over every rollout of the sweep; a tie goes to the smaller w (at w = 1 a step costs one pass, not two).
The test tables are then graded once, at that scale (``SHIPPED_GUIDANCE``).

    gem4d-lite eval --guidance-sweep 1 1.5 2 3 --checkpoints rebuild/<name> [--episodes 64] [--k 1]
"""

from __future__ import annotations

import json
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

from gem4d_lite.checkpoints.loaders import depth_function, load_vae
from gem4d_lite.checkpoints.provenance import GRADED_ON, changed_checkpoints, record_key, stamp
from gem4d_lite.eval.protocol import require_guidable
from gem4d_lite.eval.tables import shipped_stems
from gem4d_lite.eval.task_success import (SuccessConfig, model_success_rows, paired_success, rate_cells,
                                          success_rates, table2_episodes)
from gem4d_lite.models.world_model import check_guidance_scale
from gem4d_lite.world.tasks import TASKS

RESULT_NAME = "guidance_choice"  # results/<this>.json and .md
ALL = "all variants"  # the pooled row of each scale


def chosen_scale(success: dict[float, np.ndarray]) -> float:
    """The scale whose rollouts succeed most often (scale -> pooled (S, K, N) bool); the smaller one on a tie."""
    return min(success, key=lambda w: (-float(np.mean(success[w])), w))


def sweep_stems(checkpoints: str | Path, scales: list[float], variants: tuple[str, ...]) -> dict[str, list[Path]]:
    """Variant -> its world models' stems (every seed) in ``checkpoints``, after the checks a sweep needs before
    any work: distinct scales >= 0, a world model for every variant, instruction dropout in all of them where a
    scale is not 1 (ValueError, FileNotFoundError)."""
    if not scales or len(set(scales)) != len(scales):
        raise ValueError(f"the scales must be distinct and at least one, got {list(scales)}")
    for w in scales:
        check_guidance_scale(w)
    stems = {v: shipped_stems(v, Path(checkpoints)) for v in variants}
    missing = [v for v, s in stems.items() if not s]
    if missing:
        raise FileNotFoundError(f"no world models for {missing} in {checkpoints}")
    for w in scales:
        require_guidable([s for paths in stems.values() for s in paths], w)
    return stems


class SweepMismatch(ValueError):
    """An earlier sweep that a sweep with --add cannot keep."""


def kept_scales(earlier: dict, config: SuccessConfig, episodes: list, variants: tuple[str, ...],
                stems: dict[str, list[Path]]) -> dict[tuple[float, str], dict]:
    """The rows (scale, variant) -> row of an ``earlier`` sweep that a sweep of other scales can keep beside its own:
    SweepMismatch unless it ran on the same episodes and settings (but the scale) and on the same world models, their
    weights unchanged since (``provenance.changed_checkpoints``)."""
    record, keys = earlier.get(GRADED_ON, {}), {record_key(s) for paths in stems.values() for s in paths}
    differs = [what for what, same in (
        ("settings", {**earlier["config"], "guidance": None} == {**vars(config), "guidance": None}),
        ("episodes", earlier["episodes"] == [{"task": e.task, "seed": int(e.seed)} for e in episodes]),
        ("variants", earlier["variants"] == list(variants)),
        ("world models", keys <= set(record) and not changed_checkpoints({k: record[k] for k in keys})[0]
         and all(len(row["success"]) == len(stems[row["row"]]) for row in earlier["rows"] if row["row"] in stems)),
    ) if not same]
    if differs:
        raise SweepMismatch(f"the earlier sweep was made with other {', '.join(differs)}; run it without --add")
    return {(row["scale"], row["row"]): row for row in earlier["rows"] if row["row"] in variants}


def sweep_guidance(checkpoints: str | Path, scales: list[float], variants: tuple[str, ...] = ("none", "dynamic"),
                   config: SuccessConfig = SuccessConfig(episodes_per_task=16, k=1, split="val"),
                   out: str | Path = "results", command: str = "", progress: bool = True, add: bool = False) -> dict:
    """Grade every seed of ``variants`` in ``checkpoints`` in the closed loop at each guidance scale of ``scales``
    on the validation episodes of ``config`` (its own guidance is ignored); with ``add``, keep the other scales of
    the sweep already in ``out`` (:func:`kept_scales`) and choose among all. Writes ``out/guidance_choice.json``
    and ``.md``; returns the result (with "chosen" and "markdown")."""
    if config.split != "val":
        raise ValueError(f"the guidance scale is chosen on validation episodes, got split {config.split!r}")
    checkpoints, path = Path(checkpoints), Path(out) / f"{RESULT_NAME}.json"
    stems = sweep_stems(checkpoints, scales, variants)
    start = time.perf_counter()
    episodes = table2_episodes(config)
    tasks = [e.task for e in episodes]
    earlier = json.loads(path.read_text()) if add and path.exists() else None
    kept = kept_scales(earlier, config, episodes, variants, stems) if earlier else {}
    success = {key: np.array(row["success"], dtype=bool) for key, row in kept.items()}  # (w, variant) -> (S, K, N)
    ee_error = {key: row["median_ee_error_m"] for key, row in kept.items()}  # median EE error (m)
    vae, depth_fn = load_vae(checkpoints / "vae"), depth_function(checkpoints / "depth_estimator")
    for w in sorted(set(scales) - {w for w, _ in kept}):
        for variant in variants:
            row = model_success_rows(f"{variant}, w {w:g}", stems[variant], vae, depth_fn, episodes,
                                     replace(config, guidance=w), progress)[f"{variant}, w {w:g}"]
            success[w, variant], ee_error[w, variant] = row["success"], row["median_ee_error_m"]
    scales = sorted({w for w, _ in success})
    pooled = {w: np.concatenate([success[w, v] for v in variants]) for w in scales}
    chosen = chosen_scale(pooled)
    rows = []
    for w in sorted(scales):
        for name in (*variants, ALL):
            value = pooled[w] if name == ALL else success[w, name]
            unguided = None
            if 1.0 in scales and w != 1.0:
                unguided = paired_success(value, pooled[1.0] if name == ALL else success[1.0, name])
            rows.append({"scale": w, "row": name, "success": value.tolist(), "rates": success_rates(value, tasks),
                         "median_ee_error_m": ee_error.get((w, name)), "vs_unguided": unguided})
    seconds = time.perf_counter() - start + (earlier["seconds"] if kept else 0.0)
    commands = (earlier.get("commands") or [earlier["command"]] if kept else []) + [command]
    result = {"config": vars(config), "scales": scales, "variants": list(variants), "chosen": chosen,
              "checkpoints": str(checkpoints), "command": command, "commands": commands, "seconds": round(seconds, 1),
              "episodes": [{"task": e.task, "seed": int(e.seed)} for e in episodes], "rows": rows}
    result["markdown"] = markdown(result)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(stamp(result, earlier if kept else None), indent=1))
    path.with_suffix(".md").write_text(result["markdown"])
    return result


def markdown(result: dict) -> str:
    """The sweep's table (one row per scale and variant, then all variants pooled) and its footnote."""
    columns = [*TASKS, "all"]
    lines = ["| w | row | seeds x gens | " + " | ".join(columns) + " | median EE error (cm) | - w 1 (paired, 95 %) |",
             "|" + "---|" * (len(columns) + 5)]
    for row in result["rows"]:
        cells = rate_cells(row["rates"], columns)
        shape = np.array(row["success"]).shape
        error = "-" if row["median_ee_error_m"] is None else f"{100 * row['median_ee_error_m']:.1f}"
        paired = row["vs_unguided"]
        paired = ("-" if paired is None else f"{100 * paired['difference']:+.1f} points "
                  f"[{100 * paired['ci95'][0]:+.1f}, {100 * paired['ci95'][1]:+.1f}]")
        name = f"**{row['row']}**" if row["row"] == ALL else row["row"]
        lines.append(f"| {row['scale']:g} | {name} | {shape[0]} x {shape[1]} | " + " | ".join(cells)
                     + f" | {error} | {paired} |")
    config, commands = result["config"], result.get("commands") or [result["command"]]
    lines += ["", f"Chosen: w = {result['chosen']:g} (the most successes over every rollout; a tie goes to the "
              f"smaller w). {config['episodes_per_task']} validation episodes per task, k = {config['k']} "
              f"rollouts each ({config['steps']} Heun steps), the same noise at every w; AIDS on estimated depth "
              f"with the camera estimated from the video; world models from `{result['checkpoints']}`; "
              f"{'commands' if len(commands) > 1 else 'command'}: " + "; ".join(f"`{c}`" for c in commands)
              + f" ({result['seconds'] / 60:.1f} min)."]
    return "\n".join(lines) + "\n"


SAME_ROLLOUTS = ("episodes_per_task", "k", "steps", "seed", "split")  # config fields two paired sweeps share


def pair_sweeps(a: dict, b: dict) -> list[dict]:
    """Sweep result ``a`` minus sweep result ``b`` (two `sweep_guidance` results, e.g. a rebuild's and the shipped
    set's), at every scale and for every variant both have (all variants pooled where both pool the same), and at
    each sweep's chosen scale: the success over all rollouts of a's seeds and of b's, and a - b with its paired
    95 % interval (`paired_success`: the episodes shared, each side's seeds resampled). ValueError where the two
    were not rolled out on the same episodes with the same noise, sampler and generations."""
    if [a["config"][f] for f in SAME_ROLLOUTS] != [b["config"][f] for f in SAME_ROLLOUTS] or a["episodes"] != b[
            "episodes"]:
        raise ValueError("the two sweeps rolled out other episodes or settings ("
                         + ", ".join(f"{f} {a['config'][f]} / {b['config'][f]}" for f in SAME_ROLLOUTS)
                         + "); only sweeps of the same episodes pair clip by clip")
    # the pooled row pairs only where both pool the same variants
    names = set(a["variants"]) & set(b["variants"]) | ({ALL} if set(a["variants"]) == set(b["variants"]) else set())
    rows_a, rows_b = ({(r["scale"], r["row"]): np.array(r["success"], dtype=bool) for r in x["rows"]
                       if r["row"] in names} for x in (a, b))
    keys = [(w, name, w, name) for w, name in rows_a if (w, name) in rows_b]
    if a["chosen"] != b["chosen"]:
        keys += [(a["chosen"], name, b["chosen"], name) for w, name in rows_a
                 if w == a["chosen"] and (b["chosen"], name) in rows_b]
    if not keys:
        raise ValueError("the two sweeps share no scale and row")
    return [{"scale_a": wa, "scale_b": wb, "row": name, "success_a": float(rows_a[wa, name].mean()),
             "success_b": float(rows_b[wb, name].mean()), **paired_success(rows_a[wa, name], rows_b[wb, name])}
            for wa, name, wb, _ in keys]


def pairs_markdown(pairs: list[dict], name_a: str, name_b: str) -> str:
    """The table of `pair_sweeps`: one line per scale (or pair of chosen scales) and row."""
    lines = [f"| w | row | {name_a} | {name_b} | difference (paired, 95 %) |", "|---|---|---|---|---|"]
    for p in pairs:
        w = f"{p['scale_a']:g}" if p["scale_a"] == p["scale_b"] else f"{p['scale_a']:g} / {p['scale_b']:g} (chosen)"
        lines.append(f"| {w} | {p['row']} | {p['success_a']:.0%} | {p['success_b']:.0%} | "
                     f"{100 * p['difference']:+.1f} points [{100 * p['ci95'][0]:+.1f}, {100 * p['ci95'][1]:+.1f}] |")
    return "\n".join(lines) + "\n"


__all__ = ["ALL", "RESULT_NAME", "SweepMismatch", "chosen_scale", "kept_scales", "markdown", "pair_sweeps",
           "pairs_markdown", "sweep_guidance", "sweep_stems"]
