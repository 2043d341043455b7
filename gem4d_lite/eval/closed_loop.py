"""The whole system (paper section 4.2): instruction -> world-model rollout -> AIDS -> replay.

:func:`closed_loop` takes a held-out episode's first frame and instruction, generates the future
frames with a world model (the video DiT and the VAE only), estimates their depth with the
evaluation depth estimator (a generated video has no true depth), runs AIDS on them, and replays the
extracted joint actions in the simulator from the episode's true start state. The episode's own
frames and end-effector path are the truth the rollout and the extracted trajectory are compared with;
AIDS never sees them.

A world model that generates depth (the ``tesseract`` baseline) is given the episode's true
first-frame depth, as it is given I_0, and AIDS can read either the estimator's depth of its frames
(``depth_source="estimator"``, as for every model) or the depth it generated itself
(``"generated"``, frame 0 being the given true depth); :func:`closed_loop_runs` runs both on one
rollout.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, replace

import numpy as np

from gem4d_lite.aids.config import AIDSConfig
from gem4d_lite.data.clips import clips_from_episodes
from gem4d_lite.eval.aids_evaluate import EpisodeReport, run_on_episode
from gem4d_lite.eval.competence import clip_psnr, generate_clips_4d, tracking_scores
from gem4d_lite.models.world_model import Guidance
from gem4d_lite.world.episode import Episode

CLOSED_LOOP_AIDS = AIDSConfig(depth_source="estimator")  # camera estimated from the video, depth estimated
DEPTH_SOURCES = ("estimator", "generated")  # what AIDS reads as a rollout's depth (generated: tesseract only)


@dataclass
class ClosedLoopRun:
    """episode: the held-out truth; generated: uint8 (F, H, W, 3), frame 0 = the true I_0;
    depth: (F, H, W) meters that AIDS read (estimated on the generated frames, or generated); report: AIDS on them, replayed;
    rollout: PSNR / tracking of the rollout against the truth; seconds: per stage."""

    episode: Episode
    generated: np.ndarray
    depth: np.ndarray
    report: EpisodeReport
    rollout: dict[str, float]
    seconds: dict[str, float]

    def summary(self) -> dict:
        r = self.report
        return {"task": self.episode.task, "seed": int(self.episode.seed), "instruction": self.episode.instruction,
                "success": bool(r.success), "aids_status": r.status, "aids_reason": r.reason,
                "median_ee_translation_error_m": _nan_median(r.translation_error),
                "median_ee_rotation_error_deg": float(np.degrees(_nan_median(r.rotation_error))),
                "rollout": self.rollout, "seconds": self.seconds, "events": r.events}


def _nan_median(x: np.ndarray) -> float:
    x = np.asarray(x, dtype=np.float64)
    return float(np.median(x[np.isfinite(x)])) if np.isfinite(x).any() else float("nan")


def closed_loop(episode: Episode, video, vae, tokenizer, depth_fn, noise_seed: int = 0, steps: int = 20,
                aids_config: AIDSConfig = CLOSED_LOOP_AIDS, depth_source: str = "estimator",
                guidance: Guidance | None = None) -> ClosedLoopRun:
    """Generate, extract, replay one held-out episode (see the module docstring).

    video, vae, tokenizer: a world model (``checkpoints.loaders.load_world_model`` + ``load_vae``);
    depth_fn: uint8 (F, H, W, 3) -> meters (F, H, W), e.g. ``checkpoints.loaders.depth_function()``;
    depth_source: "estimator" (depth_fn on the generated frames) or "generated" (a model with depth channels);
    guidance: classifier-free guidance of the rollout (``models.world_model.sampling_guidance``; None: off).
    """
    return closed_loop_runs(episode, video, vae, tokenizer, depth_fn, noise_seed, steps, aids_config,
                            (depth_source,), guidance)[depth_source]


def closed_loop_runs(episode: Episode, video, vae, tokenizer, depth_fn, noise_seed: int = 0, steps: int = 20,
                     aids_config: AIDSConfig = CLOSED_LOOP_AIDS,
                     depth_sources: tuple[str, ...] = ("estimator",),
                     guidance: Guidance | None = None) -> dict[str, ClosedLoopRun]:
    """:func:`closed_loop` on ONE rollout for each depth source in ``depth_sources`` -> {source: run}."""
    if aids_config.depth_source != "estimator":
        raise ValueError("a generated video has no true depth: use an AIDSConfig with depth_source='estimator'")
    unknown = [s for s in depth_sources if s not in DEPTH_SOURCES]
    if unknown or not depth_sources:
        raise ValueError(f"depth sources must be among {DEPTH_SOURCES}, got {depth_sources}")
    if "generated" in depth_sources and not video.depth_channels:
        raise ValueError("depth_source='generated' needs a world model that generates depth (the tesseract variant)")
    clips = clips_from_episodes([episode])
    start = time.perf_counter()
    frames, own_depth = generate_clips_4d(video, vae, tokenizer, clips, steps=steps, noise_seeds=[noise_seed],
                                          guidance=guidance)
    generated = frames[0]
    rollout_seconds = time.perf_counter() - start
    tracking, tracking_moving = tracking_scores(generated, clips.tracks[0], clips.visible[0], clips.track_moving[0],
                                                generated.shape[1:3])
    grades = {"psnr_db": clip_psnr(generated, episode.rgb), "tracking_delta_avg": tracking,
              "tracking_delta_avg_moving": tracking_moving}
    runs = {}
    for source in depth_sources:
        start = time.perf_counter()
        if source == "generated":
            depth = own_depth[0].copy()
            depth[0] = episode.depth[0]  # the observed first-frame depth, at its full precision
        else:
            depth = np.asarray(depth_fn(generated), dtype=np.float32)
        depth_seconds = time.perf_counter() - start
        dreamed = replace(episode, rgb=generated, depth=depth)  # what AIDS sees; the truth stays in `episode`
        report = run_on_episode(dreamed, aids_config, keep_result=True, depth_fn=lambda frames, d=depth: d)
        runs[source] = ClosedLoopRun(episode, generated, depth, report, grades,
                                     {"rollout": round(rollout_seconds, 3), "depth": round(depth_seconds, 3),
                                      "aids_and_replay": round(report.seconds, 3)})
    return runs


def true_video_run(episode: Episode, depth_fn, aids_config: AIDSConfig = CLOSED_LOOP_AIDS) -> ClosedLoopRun:
    """AIDS on the episode's own (true) frames with their depth estimated as a rollout's is, replayed: the
    closed loop with a perfect world model, the ceiling every rollout row is read against.

    The same AIDS settings and depth estimator as :func:`closed_loop`; `generated` holds the true frames, so
    the rollout grades are those of the truth itself (PSNR infinite; tracking: the LK tracker on true frames).
    """
    if aids_config.depth_source != "estimator":
        raise ValueError("the closed loop's ceiling uses estimated depth: depth_source='estimator'")
    clips = clips_from_episodes([episode])
    start = time.perf_counter()
    depth = np.asarray(depth_fn(episode.rgb), dtype=np.float32)
    depth_seconds = time.perf_counter() - start
    report = run_on_episode(episode, aids_config, keep_result=True, depth_fn=lambda frames: depth)
    tracking, tracking_moving = tracking_scores(episode.rgb, clips.tracks[0], clips.visible[0], clips.track_moving[0],
                                                episode.rgb.shape[1:3])
    grades = {"psnr_db": float("inf"), "tracking_delta_avg": tracking, "tracking_delta_avg_moving": tracking_moving}
    return ClosedLoopRun(episode, episode.rgb, depth, report, grades,
                         {"rollout": 0.0, "depth": round(depth_seconds, 3), "aids_and_replay": round(report.seconds, 3)})


def fallback_frames(run: ClosedLoopRun) -> list[int] | None:
    """The frames whose EE pose came from the geometry-kinematics fallback rather than the registration
    (None when AIDS stopped before any pose was recovered)."""
    recovered = run.report.result.recovered if run.report.result is not None else None
    if recovered is None:
        return None
    return [t for t, source in enumerate(recovered.source) if source != "registration"]
