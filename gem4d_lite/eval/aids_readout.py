"""What an AIDS result says beyond its fields, for the views, the notebook and the tests: the thresholds it
was extracted with, the grasp candidates the pipeline sampled ranked as it ranked them, the frames the
fallback's temporal check and its kappa floor looked at, where each pose came from, the corrupted clip a
fault makes, and the replay of the extracted actions in the simulator.
"""

from __future__ import annotations

import numpy as np

from gem4d_lite.aids.config import AIDSConfig
from gem4d_lite.aids.faults import FaultyClip, inject_fault
from gem4d_lite.aids.grasp import GraspCandidates, rank_grasps
from gem4d_lite.aids.pipeline import AIDSResult
from gem4d_lite.eval.replay import replay_actions
from gem4d_lite.world.episode import Episode
from gem4d_lite.world.tasks import TaskSpec


def faulty_clip(episode: Episode, fault: str = "none", strength: float = 1.0, fault_seed: int = 0) -> FaultyClip:
    """The corrupted clip exactly as `eval.aids_evaluate.run_on_episode` builds it (occluder on the true EE mask)."""
    ee_masks = episode.instance == episode.instance_names.index("gripper")
    return inject_fault(episode.rgb, episode.depth, fault, strength, np.random.default_rng(fault_seed), ee_masks)


def config_of(result: AIDSResult, config: AIDSConfig | None = None) -> AIDSConfig:
    """The thresholds to draw: `config` if given, else the config the result was extracted with
    (`result.config`), else AIDSConfig()."""
    if config is not None:
        return config
    own = getattr(result, "config", None)
    return own if own is not None else AIDSConfig()


def grasp_candidates(result: AIDSResult) -> GraspCandidates:
    """The grasp candidates the pipeline sampled (`result.grasp_candidates`); an empty set, with the
    reason as its message, when it sampled none (a reach or slide task, or AIDS failed before the grasp)."""
    if result.grasp_candidates is not None:
        return result.grasp_candidates
    why = (f"AIDS {result.status} at {result.stage}: {result.reason}" if not result.ok
           else f"task {result.task or '?'} samples no grasp")
    return GraspCandidates.empty(f"no grasp candidates ({why})")


def best_ranked(candidates: GraspCandidates, result: AIDSResult, config: AIDSConfig | None = None,
                limit: int | None = None) -> np.ndarray:
    """Indices of the candidates (at most `limit`; all with None), best first, ranked against the reference EE
    pose the pipeline used (the recovered pose at `result.grasp_frame`, with `config_of(result, config).grasp`);
    in sampler order without one. For the pipeline's own candidates the first is `result.grasp.index`."""
    config = config_of(result, config)
    if candidates.is_empty:
        return np.zeros(0, dtype=int)
    if result.trajectory is not None and result.grasp_frame is not None:
        order, _ = rank_grasps(candidates, result.trajectory[result.grasp_frame], config.grasp)
    else:
        order = np.arange(len(candidates))
    return order[:limit]


def _pose_thresholds(result: AIDSResult, kappa_star, fallback, kappa_floor) -> tuple[float, bool, float]:
    pose = config_of(result).pose
    return (pose.kappa_star if kappa_star is None else kappa_star, pose.fallback if fallback is None else fallback,
            pose.kappa_floor if kappa_floor is None else kappa_floor)


def temporal_check_frames(result: AIDSResult, kappa_star: float | None = None, fallback: bool | None = None,
                          kappa_floor: float | None = None) -> list[int]:
    """Frames whose registration went through the temporal (jump) check of `aids.fallback`: registered,
    t >= 1 and kappa_floor <= kappa < kappa*. Thresholds left None are the result's (`result.config`).

    (Frame 0 has no previous pose; an unregistered frame is rejected outright, a fit below the floor
    too, before any jump is measured; with the fallback off nothing is checked.)
    """
    kappa_star, fallback, kappa_floor = _pose_thresholds(result, kappa_star, fallback, kappa_floor)
    if not fallback:
        return []
    return [t for t, e in enumerate(result.estimates)
            if t >= 1 and e is not None and e.ok and kappa_floor <= e.kappa < kappa_star]


def floor_rejected_frames(result: AIDSResult, fallback: bool | None = None,
                          kappa_floor: float | None = None) -> list[int]:
    """Frames whose registration the kappa floor rejected, whatever the jump: registered, t >= 1 and
    kappa < kappa_floor (thresholds left None are the result's; none with the fallback off)."""
    _, fallback, kappa_floor = _pose_thresholds(result, None, fallback, kappa_floor)
    if not fallback:
        return []
    return [t for t, e in enumerate(result.estimates) if t >= 1 and e is not None and e.ok and e.kappa < kappa_floor]


def pose_sources(result: AIDSResult) -> list[str]:
    """Per frame, where the recovered EE pose came from ("registration" or a fallback source); [] before recovery."""
    if result.recovered is None:
        return []
    return list(result.recovered.source)


def replay_states(episode: Episode, result: AIDSResult) -> list | None:
    """The simulator states of replaying the result's actions in the episode's scene (None without actions)."""
    if result.actions_joints is None:
        return None
    spec = TaskSpec(episode.task, episode.instruction, episode.task_objects)
    _, states = replay_actions(result, episode.layout(), spec, episode.joints[0], episode.gripper[0],
                               substeps=episode.config["substeps"])
    return states
