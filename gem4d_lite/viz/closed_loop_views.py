"""Figures of the closed loop: the end-effector paths AIDS extracted from rollouts, beside the expert's.

:func:`trajectory_figure` draws, seen from above and over time, the expert's EE path of a held-out
episode (the truth the rollouts should imitate) and the path AIDS recovered from each model's rollout;
:func:`summary_rows` turns closed-loop runs into one row per model for a Markdown table.
"""

from __future__ import annotations

import numpy as np
from matplotlib.figure import Figure

TRUTH_STYLE = {"color": "k", "lw": 2.0, "label": "expert (truth)"}


def trajectory_figure(expert: np.ndarray, extracted: dict[str, np.ndarray | None], title: str = "") -> Figure:
    """expert: (F, 4, 4) world_T_ee; extracted: label -> (F, 4, 4) AIDS trajectory (None: none recovered).

    Left: the EE origin's path seen from above (x, y in cm); right: its height z (cm) per frame.
    """
    expert = np.asarray(expert)
    if expert.ndim != 3 or expert.shape[1:] != (4, 4):
        raise ValueError(f"expert must be (F, 4, 4), got {expert.shape}")
    fig = Figure(figsize=(9, 3.4), layout="constrained")
    top, height = fig.subplots(1, 2)
    frames = np.arange(len(expert))
    top.plot(expert[:, 0, 3] * 100, expert[:, 1, 3] * 100, marker="o", ms=3, **TRUTH_STYLE)
    height.plot(frames, expert[:, 2, 3] * 100, marker="o", ms=3, **TRUTH_STYLE)
    for label, path in extracted.items():
        if path is None:
            top.plot([], [], ls="--", label=f"{label}: no trajectory")
            continue
        path = np.asarray(path)
        top.plot(path[:, 0, 3] * 100, path[:, 1, 3] * 100, marker="o", ms=3, ls="--", label=label)
        height.plot(np.arange(len(path)), path[:, 2, 3] * 100, marker="o", ms=3, ls="--", label=label)
    top.plot(expert[0, 0, 3] * 100, expert[0, 1, 3] * 100, "k*", ms=10)
    top.set_xlabel("x (cm)")
    top.set_ylabel("y (cm)")
    top.set_aspect("equal", adjustable="datalim")
    top.set_title("seen from above (star: start)", fontsize=9)
    height.set_xlabel("frame")
    height.set_ylabel("z (cm)")
    height.set_title("height", fontsize=9)
    top.legend(fontsize=7)
    if title:
        fig.suptitle(title, fontsize=10)
    return fig


def summary_rows(runs: dict) -> str:
    """Markdown table of closed-loop runs (label -> :class:`gem4d_lite.eval.closed_loop.ClosedLoopRun`)."""
    lines = ["| model | rollout PSNR (dB) | tracking delta_avg | AIDS | median EE error vs expert | replay |",
             "|---|---|---|---|---|---|"]
    for label, run in runs.items():
        s = run.summary()
        aids = s["aids_status"] + (f" ({s['aids_reason']})" if s["aids_reason"] else "")
        error = s["median_ee_translation_error_m"]
        psnr = s["rollout"]["psnr_db"]  # infinite for the true video itself
        psnr = "true frames" if np.isinf(psnr) else f"{psnr:.2f}"
        lines.append(f"| {label} | {psnr} | {s['rollout']['tracking_delta_avg']:.3f} | {aids} | "
                     f"{'-' if np.isnan(error) else f'{error * 100:.1f} cm'} | "
                     f"{'success' if s['success'] else 'failure'} |")
    return "\n".join(lines) + "\n"
