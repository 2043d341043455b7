"""Mini Table 1 and mini Table 3: run the protocol over shipped world models, write Markdown + JSON.

``gem4d-lite eval --table 1`` grades ``none, repa, dynamic`` and the paper's baselines ``gf`` and
``tesseract`` (plus ``none`` trained for the wall-clock time of ``dynamic``, when shipped);
``--table 3`` grades the ablation ``none, dep, static, dynamic``. ``tesseract`` is given each test
clip's true first-frame depth (as TesserAct is given I_0's depth) and has a second row whose depth
columns grade the depth it generates itself (``protocol.model_rows``). Every training seed shipped for a variant (``world_<variant>_s<seed>``) is
used; the table shows mean +- standard deviation over (seed, generation) runs, and below it the
paired comparison of every variant against ``none``, and of the baselines against ``dynamic``
(bootstrap 95 % interval over test episodes and seeds).
"""

from __future__ import annotations

import json
import time
from pathlib import Path

import numpy as np

from gem4d_lite.checkpoints.loaders import (checkpoint_dir, load_depth_estimator, load_vae, load_video_encoder,
                                            load_world_model)
from gem4d_lite.checkpoints.provenance import stamp
from gem4d_lite.data.clips import Clips, load_clips
from gem4d_lite.eval.probes import mid_features, probe_report
from gem4d_lite.eval.protocol import (CLIP_METRICS, HIGHER_IS_BETTER, OWN_DEPTH_SUFFIX, Graders, ProtocolConfig, Row,
                                      guidance_words, model_row, model_rows, paired_difference, reference_rows,
                                      require_guidable, video_features)
from gem4d_lite.world.dataset import build_dataset

TABLE_VARIANTS = {1: ("none", "repa", "dynamic", "gf", "tesseract"), 3: ("none", "dep", "static", "dynamic")}
BASELINES = ("gf", "tesseract", "tesseract" + OWN_DEPTH_SUFFIX)  # also compared with `dynamic`, as in the paper
EQUAL_COMPUTE_STEM = "world_none_eqc_s0"
EQUAL_COMPUTE_ROW = "none (equal compute)"
COLUMNS = (("psnr", "PSNR", "{:.2f}"), ("ssim", "SSIM", "{:.3f}"), ("fvd_lite", "FVD-lite", "{:.2f}"),
           ("depth_abs_rel", "AbsRel", "{:.3f}"), ("depth_delta_1", "delta_1", "{:.3f}"),
           ("depth_delta_2", "delta_2", "{:.3f}"), ("chamfer_l1", "Chamfer (cm)", "{:.2f}"),
           ("tracking", "delta_avg", "{:.3f}"), ("tracking_moving", "delta_avg moving", "{:.3f}"))
QUICK = ProtocolConfig(episodes=8, k=1, steps=10, reference_clips=32, bootstrap=500)


def shipped_stems(variant: str, checkpoints: Path, max_seed: int = 9) -> list[Path]:
    """Stems of the shipped checkpoints of a variant, one per training seed (seed order)."""
    return [checkpoints / f"world_{variant}_s{s}" for s in range(max_seed + 1)
            if (checkpoints / f"world_{variant}_s{s}.safetensors").exists()]


def load_test_clips(cache: str | Path, count: int, offset: int = 0, progress: bool = True) -> Clips:
    """Test-split clips [offset, offset + count) (episodes built into the cache on first use)."""
    build_dataset("test", offset + count, cache, workers=2, progress=progress)
    return load_clips(cache, "test", count=offset + count, progress=progress).subset(slice(offset, offset + count))


def _scale(metric: str) -> float:
    return 100.0 if metric == "chamfer_l1" else 1.0  # Chamfer in cm


def summary_cell(row: Row, metric: str, fmt: str) -> str:
    """A table cell: the row's mean of ``metric`` (+- the spread when it has several runs; "-" if none)."""
    mean, std = row.summary(metric)
    if np.isnan(mean):
        return "-"
    scale = _scale(metric)
    text = fmt.format(mean * scale)
    several_runs = row.run_means(metric).size > 1  # the spread is over (seed, generation) runs
    return text + (" ± " + fmt.format(std * scale) if several_runs else "")


def runs_cell(row: Row) -> str:
    """"S x K" (training seeds x generations) for a model row, "-" for the reference rows."""
    return f"{len(row.seeds)} x {row.per_clip['psnr'].shape[1]}" if row.info.get("kind") == "model" else "-"


def difference_cell(comparison: dict, metric: str, fmt: str) -> str:
    """A paired difference from :func:`paired_difference`: value [95 % interval], `*` when it excludes 0."""
    scale = _scale(metric)
    mark = "*" if comparison["significant_better"] or comparison["significant_worse"] else ""
    low, high = comparison["ci95"]
    interval = "" if np.isnan([low, high]).any() else f" [{fmt.format(low * scale)}, {fmt.format(high * scale)}]"
    return f"{fmt.format(comparison['difference'] * scale)}{interval}{mark}"


def floor_flags(row: Row, floors: dict[str, Row]) -> list[str]:
    """Names of the floors a model row does not beat (copy-I_0 PSNR, zero-motion tracking)."""
    flags = []
    if row.summary("psnr")[0] <= floors["copy I_0"].summary("psnr")[0]:
        flags.append("PSNR below copy-I_0")
    for metric in ("tracking", "tracking_moving"):
        if row.summary(metric)[0] <= floors["zero motion"].summary(metric)[0]:
            flags.append(f"{'moving-point ' if metric == 'tracking_moving' else ''}tracking below zero motion")
    return flags


PROBE_CLIPS = 64  # validation clips of the m_t probes (half fit the probe, half grade it)


def probe_table(stems: dict[str, list[Path]], vae, clips: Clips) -> dict[str, list[dict[str, float]]]:
    """name -> one linear-probe report of m_t per training seed (`eval.probes.probe_report`)."""
    out = {}
    for name, paths in stems.items():
        out[name] = []
        for stem in paths:
            video, config, _ = load_world_model(stem)
            out[name].append(probe_report(mid_features(video, vae, config.tokenizer(), clips), clips))
    return out


def probe_markdown(probes: dict[str, list[dict[str, float]]]) -> list[str]:
    """Lines of the probe table: R^2 mean +- std over seeds."""
    keys = (("inverse_depth", "inverse depth"), ("camera_motion_u", "camera motion (u)"),
            ("moving_fraction", "moving pixels"))
    lines = ["", f"What m_t knows: R^2 of linear probes from m_t (block-2 tokens at t = 0.5) to per-token quantities "
             f"of the true clip, fitted on {PROBE_CLIPS // 2} validation clips and graded on {PROBE_CLIPS // 2} others "
             "(mean +- std over seeds):", "", "| model | " + " | ".join(t for _, t in keys) + " |",
             "|" + "---|" * (len(keys) + 1)]
    for name, reports in probes.items():
        cells = []
        for key, _ in keys:
            values = np.array([r[key] for r in reports])
            cells.append(f"{values.mean():.3f}" + (f" ± {values.std(ddof=1):.3f}" if len(values) > 1 else ""))
        lines.append(f"| {name} | " + " | ".join(cells) + " |")
    return lines


def markdown(rows: list[Row], comparisons: dict, config: ProtocolConfig, command: str, seconds: float,
             probes: dict | None = None) -> str:
    """The table, the paired comparisons and the protocol's settings as Markdown."""
    floors = {r.name: r for r in rows if r.info.get("kind") in ("floor", "ceiling")}
    header = "| row | seeds x gens | " + " | ".join(
        f"{title} {'↑' if HIGHER_IS_BETTER[m] else '↓'}" for m, title, _ in COLUMNS) + " | below a floor |"
    lines = [header, "|" + "---|" * (len(COLUMNS) + 3)]
    for row in rows:
        flags = ", ".join(floor_flags(row, floors)) if row.info.get("kind") == "model" else ""
        lines.append(f"| {row.name} | {runs_cell(row)} | " + " | ".join(summary_cell(row, m, f) for m, _, f in COLUMNS)
                     + f" | {flags or ('no' if row.info.get('kind') == 'model' else '')} |")
    lines += ["", "Paired differences (the first row minus the second, same test episodes and noise; 95 % bootstrap interval "
              "over episodes and training seeds; `*` = the interval excludes 0):", "",
              "| comparison | " + " | ".join(title for _, title, _ in COLUMNS) + " | episodes better (delta_avg) |",
              "|" + "---|" * (len(COLUMNS) + 2)]
    for name, by_metric in comparisons.items():
        cells = [difference_cell(by_metric[metric], metric, fmt) for metric, _, fmt in COLUMNS]
        lines.append(f"| {name} | " + " | ".join(cells) + f" | {by_metric['tracking']['fraction_of_episodes_better']:.0%} |")
    if any(r.name.endswith(OWN_DEPTH_SUFFIX) for r in rows):
        lines += ["", "`tesseract` is given each test clip's true first-frame depth, which no other row sees. Its row "
                  f"\"{OWN_DEPTH_SUFFIX.strip()}\" grades the depth it generates in the depth columns (AbsRel, delta_1, "
                  "delta_2, Chamfer); its other columns repeat the row above (the same rollouts)."]
    if probes:
        lines += probe_markdown(probes)
    lines += ["", f"{config.episodes} held-out test episodes (all tasks), k = {config.k} generations each, "
              f"{config.method} sampler with {config.steps} steps{guidance_words(config.guidance)}, "
              "FVD-lite on the shipped video encoder's features "
              f"against {config.reference_clips} real test clips of other seeds (N = {config.episodes} clips per set). "
              f"Command: `{command}` ({seconds / 60:.1f} min)."]
    return "\n".join(lines) + "\n"


def run_table(table: int, cache: str | Path, out: str | Path, config: ProtocolConfig = ProtocolConfig(),
              variants: tuple[str, ...] | None = None, checkpoints: str | Path | None = None,
              progress: bool = True, command: str = "", max_seeds: int | None = None,
              probe_clip_count: int = PROBE_CLIPS) -> dict:
    """Grade the reference rows and every shipped seed of ``variants``; write table<N>.md/.json.

    ``max_seeds`` keeps only the first seeds of each variant (the quick mode uses 1);
    ``probe_clip_count`` validation clips (built into ``cache`` when missing; 0: no probes) grade the
    linear probes of m_t.
    """
    start = time.perf_counter()
    checkpoints = Path(checkpoints) if checkpoints else checkpoint_dir()
    variants = tuple(variants or TABLE_VARIANTS[table])
    stems = {v: shipped_stems(v, checkpoints)[:max_seeds] for v in variants}
    missing = [v for v, s in stems.items() if not s]
    if missing:
        raise FileNotFoundError(f"no shipped checkpoints for {missing} in {checkpoints}; "
                                "train them with `gem4d-lite train world-model --variant ...`")
    require_guidable([s for v in variants for s in stems[v]], config.guidance)
    clips = load_test_clips(cache, config.episodes, progress=progress)
    reference_set = load_test_clips(cache, config.reference_clips, offset=config.episodes, progress=progress)
    graders = Graders(load_depth_estimator(checkpoints / "depth_estimator"),
                      load_video_encoder(checkpoints / "video_encoder"))
    vae = load_vae(checkpoints / "vae")
    reference = video_features(graders.video_encoder, reference_set.rgb)
    rows = reference_rows(clips, graders, reference)
    by_name: dict[str, Row] = {}
    for variant in variants:
        for row in model_rows(variant, stems[variant], vae, clips, graders, reference, config, progress):
            by_name[row.name] = row
    eqc = checkpoints / f"{EQUAL_COMPUTE_STEM}.safetensors"
    if table == 1 and "none" in variants and "dynamic" in variants and eqc.exists():
        by_name[EQUAL_COMPUTE_ROW] = model_row(EQUAL_COMPUTE_ROW, [eqc.with_suffix("")], vae, clips, graders, reference,
                                               config, progress)
    rows += list(by_name.values())
    comparisons = {}
    if "none" in by_name:
        for name, row in by_name.items():
            if name != "none":
                comparisons[f"{name} - none"] = {m: paired_difference(row, by_name["none"], m, config.bootstrap)
                                                 for m, _, _ in COLUMNS}
        for name in BASELINES:
            if name in by_name and "dynamic" in by_name:
                comparisons[f"{name} - dynamic"] = {m: paired_difference(by_name[name], by_name["dynamic"], m,
                                                                         config.bootstrap) for m, _, _ in COLUMNS}
        if EQUAL_COMPUTE_ROW in by_name and "dynamic" in by_name:
            comparisons[f"dynamic - {EQUAL_COMPUTE_ROW}"] = {
                m: paired_difference(by_name["dynamic"], by_name[EQUAL_COMPUTE_ROW], m, config.bootstrap)
                for m, _, _ in COLUMNS}
    probe_stems = {**stems, **({EQUAL_COMPUTE_ROW: [eqc.with_suffix("")]} if EQUAL_COMPUTE_ROW in by_name else {})}
    probes = {}
    if probe_clip_count:
        build_dataset("val", probe_clip_count, cache, workers=2, progress=progress)
        probes = probe_table(probe_stems, vae, load_clips(cache, "val", count=probe_clip_count, progress=progress))
    seconds = time.perf_counter() - start
    result = {"table": table, "probes": probes, "config": vars(config), "command": command, "seconds": round(seconds, 1),
              "test_seeds": clips.seeds.tolist(), "reference_seeds": reference_set.seeds.tolist(),
              "rows": [r.to_dict() for r in rows], "comparisons": comparisons}
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    (out / f"table{table}.json").write_text(json.dumps(stamp(result), indent=1))
    text = markdown(rows, comparisons, config, command, seconds, probes)
    (out / f"table{table}.md").write_text(text)
    result["markdown"] = text
    return result


__all__ = ["CLIP_METRICS", "QUICK", "TABLE_VARIANTS", "run_table", "shipped_stems", "load_test_clips"]
