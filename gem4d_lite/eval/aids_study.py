"""AIDS on one episode with chosen thresholds and one injected fault, in plain numbers and words (notebook 03's
widget, its exercises and the tests), and the fault study's summary in sentences.
"""

from __future__ import annotations

import numpy as np

from gem4d_lite.aids.config import AIDSConfig
from gem4d_lite.eval.aids_evaluate import VARIANTS, run_on_episode
from gem4d_lite.eval.aids_readout import faulty_clip, floor_rejected_frames, pose_sources, temporal_check_frames
from gem4d_lite.world.episode import Episode


def _nan_median(x: np.ndarray) -> float:
    x = np.asarray(x, dtype=np.float64)
    return float(np.median(x[np.isfinite(x)])) if np.isfinite(x).any() else float("nan")


def extract_with(episode: Episode, tau: float = 0.5, delta: float = 0.3, kappa_star: float = 0.9,
                 eps_t: float = 0.3, eps_R: float = 1.0, fault: str = "none", strength: float = 1.0,
                 fault_seed: int = 0, variant: str = "full", base: AIDSConfig | None = None,
                 kappa_floor: float = 0.5) -> dict:
    """Run AIDS on `episode` with these thresholds and one fault; plain numbers for a widget or a test.

    tau, delta: the gate (re-anchor when s_t < tau, re-ground when ds_t < -delta); kappa_star, eps_t (m),
    eps_R (rad): the fallback's temporal check; kappa_floor: fits below it are rejected whatever the jump;
    fault / strength / fault_seed: `aids.faults.inject_fault` as `run_on_episode` applies it; variant: a
    key of `eval.aids_evaluate.VARIANTS` applied on top; base: the config whose other fields are kept.

    Returns a dict: success, status, stage, reason, median_translation_error_m, median_rotation_error_deg,
    events (strings), gate_events (GateEvent list), reground_frames, reanchor_frames, lost_frames,
    fallback_frames (poses from the fallback), floor_frames (rejected by the kappa floor), checked_frames
    (went through the temporal check), num_frames, seconds, config (also `result.config`), report
    (EpisodeReport with its result), result, clip (the FaultyClip).
    """
    if variant not in VARIANTS:
        raise ValueError(f"unknown variant {variant!r}; choose one of {', '.join(VARIANTS)}")
    config = (base or AIDSConfig()).with_(gate={"tau": float(tau), "delta": float(delta)},
                                          pose={"kappa_star": float(kappa_star), "eps_t": float(eps_t),
                                                "eps_R": float(eps_R), "kappa_floor": float(kappa_floor)})
    config = config.with_(**VARIANTS[variant])
    clip = faulty_clip(episode, fault, strength, fault_seed)
    report = run_on_episode(episode, config, fault, strength, fault_seed, keep_result=True)
    result = report.result
    gate_events = list(result.gate.events) if result.gate is not None else []
    sources = pose_sources(result)
    return {
        "success": bool(report.success),
        "status": result.status,
        "stage": result.stage,
        "reason": result.reason,
        "median_translation_error_m": _nan_median(report.translation_error),
        "median_rotation_error_deg": float(np.degrees(_nan_median(report.rotation_error))),
        "events": list(result.events),
        "gate_events": gate_events,
        "reground_frames": [e.frame for e in gate_events if e.kind == "re-ground"],
        "reanchor_frames": [e.frame for e in gate_events if e.kind == "re-anchor"],
        "lost_frames": [e.frame for e in gate_events if e.kind == "lost"],
        "fallback_frames": [t for t, s in enumerate(sources) if s != "registration"],
        "floor_frames": floor_rejected_frames(result, config.pose.fallback, config.pose.kappa_floor),
        "checked_frames": temporal_check_frames(result, config.pose.kappa_star, config.pose.fallback,
                                                config.pose.kappa_floor),
        "num_frames": len(clip.rgb),
        "seconds": float(report.seconds),
        "config": config,
        "report": report,
        "result": result,
        "clip": clip,
    }


def describe(outcome: dict) -> str:
    """A few lines summarizing an `extract_with` outcome (what the widget prints)."""
    lines = [f"success: {outcome['success']}   status: {outcome['status']}"
             + (f" at {outcome['stage']}: {outcome['reason']}" if outcome["status"] != "ok" else ""),
             (f"median EE error: {1000 * outcome['median_translation_error_m']:.1f} mm, "
              f"{outcome['median_rotation_error_deg']:.1f} deg   ({outcome['seconds']:.2f} s)"),
             (f"re-ground at {outcome['reground_frames']}, re-anchor at {outcome['reanchor_frames']}, "
              f"EE lost at {outcome['lost_frames']}"),
             (f"below the kappa floor at {outcome['floor_frames']}, temporal check on frames "
              f"{outcome['checked_frames']}, fallback poses at {outcome['fallback_frames']}")]
    return "\n".join(lines)


def fault_table_summary(table: dict, baseline: str = "full", clean: str = "none") -> str:
    """Sentences comparing each variant of an `eval.aids_evaluate.fault_table` with the baseline variant, fault by
    fault, and saying how much of a variant's deficit already shows on clean clips (computed from the table,
    so it says what this run measured)."""
    if baseline not in table:
        raise ValueError(f"the table has no {baseline!r} variant")
    sentences = []
    for name, row in table.items():
        if name == baseline:
            continue
        parts = [f"{fault} {row[fault]['success_rate']:.0%} vs {table[baseline][fault]['success_rate']:.0%}"
                 for fault in row]
        sentence = f"Success of '{name}' vs '{baseline}': " + ", ".join(parts)
        deficits = [f for f in row if table[baseline][f]["success_rate"] > row[f]["success_rate"]]
        clean_gap = (table[baseline][clean]["success_rate"] - row[clean]["success_rate"]) if clean in row else 0.0
        if not deficits:
            sentence += f"; it does as well as '{baseline}' in every column of this run"
        elif clean_gap > 0:
            sentence += (f"; it already loses {clean_gap:.0%} on clean clips, so that much of its deficit under "
                         "the faults is not caused by them")
        elif clean in row:
            sentence += f"; on clean clips it does as well, so its deficits ({', '.join(deficits)}) come with the faults"
        sentences.append(sentence + ".")
    episodes = next(iter(table[baseline].values()))["episodes"]
    return " ".join(sentences) + (f" With {episodes} episodes per cell one episode moves a rate by "
                                  f"{1 / max(episodes, 1):.0%}: a sketch, not a measurement.")
