"""AIDS in matplotlib figures for notebooks: the gate's signals (`gate_plot`), the pose errors and kappa
(`pose_error_plot`), the faulty clips (`fault_gallery`), the grounded masks (`grounding_plot`), the gated EE
masks (`mask_strip`) and the grasp candidates (`grasp_plot`) (conventions: `viz.aids_views`).
"""

from __future__ import annotations

import numpy as np
from matplotlib.figure import Figure

from gem4d_lite.aids.config import AIDSConfig
from gem4d_lite.aids.grasp import GraspCandidates
from gem4d_lite.aids.pipeline import AIDSResult
from gem4d_lite.eval.aids_evaluate import EpisodeReport
from gem4d_lite.eval.aids_readout import best_ranked, config_of, faulty_clip, grasp_candidates
from gem4d_lite.viz.aids_views import (ACCEPTED_COLOR, CANDIDATE_COLOR, CHOSEN_COLOR, EVENT_COLORS, FALLBACK_COLOR,
                                       MAX_CANDIDATES, clip_view, gripper_wireframe)
from gem4d_lite.world.episode import Episode


def gate_plot(result: AIDSResult, config: AIDSConfig | None = None) -> Figure:
    """s_t (top) and ds_t (bottom) per frame with tau and -delta (default: `result.config`'s), and the
    gate's events.

    s_t is drawn as measured, before the gate acted; each event is a cross on it in the event's color
    (red re-ground, blue re-anchor, gray lost). ds_t compares s_t with the anchors in use after frame
    t-1's intervention (1 after a re-ground that found EE pixels), not with the s_{t-1} drawn: see
    `aids.gated_tracker`.
    """
    if result.gate is None:
        raise ValueError(f"no gated track to plot (AIDS {result.status} at {result.stage}: {result.reason})")
    config = config_of(result, config)
    gate = result.gate
    frames = np.arange(len(gate.retention))
    fig = Figure(figsize=(7.0, 4.2), layout="constrained")
    top, bottom = fig.subplots(2, 1, sharex=True)
    top.plot(frames, gate.retention, "o-", color="tab:blue", label="$s_t$ (retention)")
    top.axhline(config.gate.tau, color="tab:blue", ls="--", lw=1, label=f"$\\tau$ = {config.gate.tau:g}")
    bottom.plot(frames, gate.drop, "o-", color="tab:orange", label="$\\Delta s_t$ (drop)")
    bottom.axhline(-config.gate.delta, color="tab:orange", ls="--", lw=1, label=f"$-\\delta$ = {-config.gate.delta:g}")
    seen = set()
    for event in gate.events:
        color = EVENT_COLORS.get(event.kind, (0, 0, 0))
        label = event.kind if event.kind not in seen else None
        seen.add(event.kind)
        for ax in (top, bottom):
            ax.axvline(event.frame, color=color, alpha=0.25, lw=3)
        top.plot([event.frame], [event.retention], "x", color=color, ms=8, mew=2, label=label)
    top.set_ylim(-0.05, 1.08)
    bottom.set_ylim(-1.08, 0.3)
    top.set_ylabel("$s_t$")
    bottom.set_ylabel("$\\Delta s_t$")
    bottom.set_xlabel("frame")
    bottom.set_xticks(frames)
    top.legend(fontsize=7, loc="lower left", ncol=3)
    bottom.legend(fontsize=7, loc="lower left", ncol=2)
    counts = {k: sum(e.kind == k for e in gate.events) for k in EVENT_COLORS}
    top.set_title("dual-criterion gate: " + ", ".join(f"{n} {k}" for k, n in counts.items()), fontsize=9)
    return fig


def pose_error_plot(report: EpisodeReport, kappa_star: float | None = None, kappa_floor: float | None = None) -> Figure:
    """Per-frame EE translation error (mm) and rotation error (deg) against the truth; frames whose pose
    came from the fallback are shaded orange; with the result kept, kappa_t below, with kappa* and the
    kappa floor (those given, else the result's `config`; none drawn when neither is there)."""
    t_err = 1000.0 * np.asarray(report.translation_error)
    r_err = np.degrees(np.asarray(report.rotation_error))
    frames = np.arange(len(t_err))
    result = report.result
    rows = 3 if result is not None and result.estimates else 2
    fig = Figure(figsize=(7.0, 1.7 * rows + 0.6), layout="constrained")
    axes = np.atleast_1d(fig.subplots(rows, 1, sharex=True))
    axes[0].plot(frames, t_err, "o-", color=ACCEPTED_COLOR)
    axes[0].set_ylabel("translation (mm)")
    axes[1].plot(frames, r_err, "o-", color=FALLBACK_COLOR)
    axes[1].set_ylabel("rotation (deg)")
    if result is not None and result.recovered is not None:
        for t, source in enumerate(result.recovered.source):
            if source != "registration":
                for ax in axes:
                    ax.axvspan(t - 0.4, t + 0.4, color=FALLBACK_COLOR, alpha=0.2, lw=0)
    if rows == 3:
        kappa = result.kappa
        axes[2].plot(np.arange(len(kappa)), kappa, "o-", color="0.3", label="$\\kappa_t$")
        pose = result.config.pose if result.config is not None else None
        kappa_star = kappa_star if kappa_star is not None or pose is None else pose.kappa_star
        kappa_floor = kappa_floor if kappa_floor is not None or pose is None else pose.kappa_floor
        if kappa_star is not None:
            axes[2].axhline(kappa_star, color="0.6", ls="--", lw=1, label=f"$\\kappa^*$ = {kappa_star:g}")
        if kappa_floor is not None:
            axes[2].axhline(kappa_floor, color="tab:red", ls=":", lw=1, label=f"floor = {kappa_floor:g}")
        axes[2].set_ylim(-0.05, 1.05)
        axes[2].set_ylabel("$\\kappa_t$")
        axes[2].legend(fontsize=7, loc="lower left")
    axes[-1].set_xlabel("frame (a fake is scored against the frame it was faked from)")
    axes[-1].set_xticks(frames)
    median_t = np.nanmedian(t_err) if np.isfinite(t_err).any() else np.nan
    axes[0].set_title(f"{report.task} seed {report.seed}, fault {report.fault}: success {report.success}, "
                      f"median {median_t:.1f} mm (orange = fallback frames)", fontsize=9)
    return fig


def fault_gallery(episode: Episode, faults: list[str] | tuple[str, ...], strength: float = 1.0,
                  fault_seed: int = 0, panel_inches: float = 1.1) -> Figure:
    """One row per fault: the frames AIDS would see (as `faulty_clip` makes them), each titled with the
    original frame it shows ("fake" for a collapsed frame); a dropped frame leaves the row one short."""
    clips = [faulty_clip(episode, fault, strength, fault_seed) for fault in faults]
    columns = max(len(c.rgb) for c in clips)
    fig = Figure(figsize=(panel_inches * columns, panel_inches * 1.2 * len(faults) + 0.3), layout="constrained")
    axes = np.atleast_2d(fig.subplots(len(faults), columns))
    for row, (fault, clip) in enumerate(zip(faults, clips)):
        for col in range(columns):
            ax = axes[row, col]
            ax.set_xticks([])
            ax.set_yticks([])
            if col >= len(clip.rgb):
                ax.set_axis_off()
                continue
            ax.imshow(clip.rgb[col], interpolation="nearest")
            src = int(clip.source_frame[col])
            changed = src != col or not np.array_equal(clip.rgb[col], episode.rgb[src])
            name = "fake" if src < 0 else f"src {src}"
            ax.set_title(f"{col}: {name}", fontsize=6, color="tab:red" if changed else "black")
        axes[row, 0].set_ylabel(fault, fontsize=8)
        axes[row, -1].text(1.05, 0.5, clip.description, transform=axes[row, -1].transAxes, fontsize=6,
                           va="center", ha="left", wrap=True)
    fig.suptitle(f"{episode.instruction}: faults at strength {strength:g} (red = changed frame)", fontsize=8)
    return fig


def _overlay(ax, rgb: np.ndarray, mask: np.ndarray, color, alpha: float = 0.55) -> None:
    ax.imshow(rgb, interpolation="nearest")
    layer = np.zeros(mask.shape + (4,))
    layer[mask] = (*color, alpha)
    ax.imshow(layer, interpolation="nearest")


def grounding_plot(rgb0: np.ndarray, result: AIDSResult) -> Figure:
    """Frame 0 and the grounded masks: target, end effector and place (if any), with point counts."""
    if result.grounding is None:
        raise ValueError(f"no grounding to plot (AIDS {result.status} at {result.stage}: {result.reason})")
    objects = result.grounding.objects()
    fig = Figure(figsize=(1.9 * (len(objects) + 1), 2.2), layout="constrained")
    axes = np.atleast_1d(fig.subplots(1, len(objects) + 1))
    axes[0].imshow(rgb0, interpolation="nearest")
    parsed = result.grounding.instruction
    axes[0].set_title(f"frame 0: task {parsed.task}", fontsize=7)
    colors = {"target": (0.1, 0.9, 0.9), "ee": (1.0, 1.0, 0.0), "place": (0.2, 1.0, 0.2)}
    for ax, obj in zip(axes[1:], objects):
        _overlay(ax, rgb0, obj.mask, colors.get(obj.role, (1, 1, 1)))
        state = f"{len(obj.points)} points" if obj.found else obj.reason
        ax.set_title(f"{obj.role}: {obj.name}\n{state}", fontsize=7)
    for ax in axes:
        ax.set_axis_off()
    return fig


def mask_strip(frames, result: AIDSResult) -> Figure:
    """Every frame AIDS saw with the gate's EE mask (yellow), its reliable keypoints (dots) and, in the
    title, s_t (as measured, before the gate acted) and the gate's event there. `frames`: (F, H, W, 3),
    an Episode or a FaultyClip (the frames AIDS saw)."""
    if result.gate is None:
        raise ValueError(f"no gated track to plot (AIDS {result.status} at {result.stage}: {result.reason})")
    rgb = clip_view(frames).rgb
    gate = result.gate
    F = len(rgb)
    fig = Figure(figsize=(1.5 * F, 1.9), layout="constrained")
    axes = np.atleast_1d(fig.subplots(1, F))
    events = {e.frame: e for e in gate.events}
    for t, ax in enumerate(axes):
        _overlay(ax, rgb[t], gate.masks[t], (1.0, 1.0, 0.0), 0.45)
        uv = np.asarray(gate.keypoints[t]).reshape(-1, 2)
        ax.scatter(uv[:, 0], uv[:, 1], s=3, c=[CHOSEN_COLOR], linewidths=0)
        kind = events[t].kind if t in events else ""
        ax.set_title(f"{t}: s={gate.retention[t]:.2f}\n{kind}", fontsize=7,
                     color=EVENT_COLORS.get(kind, (0, 0, 0)))
        ax.set_axis_off()
    return fig


def grasp_plot(result: AIDSResult, config: AIDSConfig | None = None, candidates: GraspCandidates | None = None) -> Figure:
    """Top (x-y) and side (x-z) views of the target cloud with the best-ranked candidates' closing lines
    (blue; default: the pipeline's `result.grasp_candidates`), the chosen grasp (lime, thick) and the
    reference EE position (teal star)."""
    config = config_of(result, config)
    if result.grounding is None or result.grasp is None:
        raise ValueError("this result has no grasp (a reach or slide task, or AIDS failed before the grasp)")
    candidates = candidates if candidates is not None else grasp_candidates(result)
    keep = best_ranked(candidates, result, config, MAX_CANDIDATES)
    points = result.grounding.target.points
    reference = result.trajectory[result.grasp_frame, :3, 3]
    fig = Figure(figsize=(7.0, 3.2), layout="constrained")
    axes = fig.subplots(1, 2)
    for ax, (i, j), name in zip(axes, ((0, 1), (0, 2)), ("top view (x, y)", "side view (x, z)")):
        ax.scatter(points[:, i], points[:, j], s=4, c="0.6", label="target points")
        for k in keep:
            c = candidates.contacts[k]
            ax.plot(c[:, i], c[:, j], "-", color=CANDIDATE_COLOR, lw=0.8, alpha=0.6)
        wire = gripper_wireframe(result.grasp.pose, result.grasp.width).reshape(4, 2, 3)
        for seg in wire:
            ax.plot(seg[:, i], seg[:, j], "-", color=CHOSEN_COLOR, lw=2.5)
        ax.plot(*result.grasp.pose[[i, j], 3], "o", color="olivedrab", label="chosen grasp center")
        ax.plot(reference[i], reference[j], "*", color=ACCEPTED_COLOR, ms=12, label=f"reference (frame {result.grasp_frame})")
        ax.set_aspect("equal", adjustable="datalim")
        ax.set_title(name, fontsize=8)
        ax.tick_params(labelsize=7)
    axes[0].legend(fontsize=6, loc="best")
    fig.suptitle(f"{len(candidates)} candidates (best {len(keep)} drawn); chosen: width {1000 * result.grasp.width:.0f} mm, "
                 f"quality {result.grasp.quality:.2f}, cost {result.grasp.cost:.3f}", fontsize=8)
    return fig
