"""Checks for notebook 03 (AIDS): the drop test off, which frames the temporal check sees, the kappa floor."""

from __future__ import annotations

import hashlib
from collections.abc import Callable

import numpy as np

from gem4d_lite.exercises import call
from gem4d_lite.geometry.se3 import geodesic_distance
from gem4d_lite.eval.aids_study import extract_with
from gem4d_lite.world.episode import Episode


_OUTCOMES: dict[tuple, dict] = {}  # (clip, settings) -> extract_with's outcome: a re-run check cell runs no AIDS


def outcome_of(episode: Episode, **settings) -> dict:
    """``extract_with(episode, **settings)``, remembered per clip (the hash of its frames) and settings: each check
    runs the pipeline once per setting, however often it is called."""
    key = (hashlib.sha1(episode.rgb.tobytes()).hexdigest(), tuple(sorted(settings.items())))
    if key not in _OUTCOMES:
        _OUTCOMES[key] = extract_with(episode, **settings)
    return _OUTCOMES[key]


def check_no_drop_test(answer: Callable[[], dict], episode: Episode) -> str:
    """Exercise 1: ``answer()`` -> {"event_kind": the gate event that replaces re-grounding, "succeeds": bool} at delta = 1."""
    yours = call(answer)
    outcome = outcome_of(episode, delta=1.0)
    kinds = {e.kind for e in outcome["gate_events"]}
    assert not [e for e in outcome["gate_events"] if e.kind == "re-ground" and e.drop < -1.0]
    assert yours["event_kind"] in kinds - {"re-ground"}, (
        f"{yours['event_kind']!r} is not among the events raised besides re-grounds; which test is left when "
        "the drop test cannot fire?")
    assert bool(yours["succeeds"]) == outcome["success"], "run extract_with(episode, delta=1.0) and read its success"
    return (f"with delta = 1 a falling s_t is caught only by s_t < tau ({len(outcome['reanchor_frames'])} re-anchors, "
            f"at frames {outcome['reanchor_frames']}), which re-samples keypoints in the last reliable mask instead of "
            f"segmenting the frame anew; the replay {'still succeeds' if outcome['success'] else 'fails'}")


def check_checked_frames(answer: Callable, episode: Episode, kappa_stars: tuple[float, ...] = (1.0, 0.9, 0.8)) -> str:
    """Exercise 2: ``answer(kappa (F,), kappa_floor, kappa_star)`` -> the frames that go through the temporal check."""
    lines = []
    for kappa_star in kappa_stars:
        outcome = outcome_of(episode, kappa_star=kappa_star)
        kappa, floor = outcome["result"].kappa, outcome["config"].pose.kappa_floor
        yours = [int(t) for t in call(answer, np.asarray(kappa), floor, kappa_star)]
        assert yours == outcome["checked_frames"], (f"kappa* = {kappa_star}: you say {yours}, the pipeline checked "
                                                    f"{outcome['checked_frames']} (kappa {np.round(kappa, 3)})")
        lines.append(f"kappa* = {kappa_star}: {len(yours)} frames {yours}")
    top = float(np.nanmax(outcome_of(episode)["result"].kappa))
    return ("; ".join(lines) + f". The largest kappa here is {top:.3f}: a perfect fit scores about 0.87 (0.8 mm RMSE "
            "against 2 mm CAD samples), so the default kappa* = 0.9 is never reached and every registered frame above "
            "the floor goes through the jump test; kappa* lets frames skip it only once it is set below ~0.87")


def collapsed_fakes(episode: Episode, fault_seeds=range(8)) -> list[dict]:
    """For each fault seed, the collapsed clip's fake frame: its kappa and its pose jump (m, rad) with every check off."""
    fakes = []
    for seed in fault_seeds:
        raw = outcome_of(episode, fault="collapse", fault_seed=int(seed), kappa_star=0.0, kappa_floor=0.0)
        t = int(np.nonzero(raw["clip"].source_frame < 0)[0][0])
        poses = raw["result"].recovered.world_T_ee  # every registered pose accepted, as registered
        ok = raw["result"].estimates[t].ok
        fakes.append({"seed": int(seed), "frame": t, "kappa": float(raw["result"].kappa[t]),
                      "jump_t": float(np.linalg.norm(poses[t, :3, 3] - poses[t - 1, :3, 3])) if ok else np.nan,
                      "jump_R": float(geodesic_distance(poses[t, :3, :3], poses[t - 1, :3, :3])) if ok else np.nan})
    return fakes


def pipeline_accepts(episode: Episode, fake: dict, floor: float) -> bool:
    """Does full AIDS, with the kappa floor at ``floor``, accept the pose of ``fake``'s fake frame (one entry of
    :func:`collapsed_fakes`)?"""
    kept = outcome_of(episode, fault="collapse", fault_seed=fake["seed"], kappa_floor=float(floor))["result"]
    assert np.isclose(kept.kappa[fake["frame"]], fake["kappa"])  # the same registration as in the table
    return bool(kept.recovered.accepted[fake["frame"]])


def check_floor(answer: Callable, episode: Episode, fakes: list[dict], pose_cfg) -> str:
    """Exercise 3: ``answer(fake, eps_t, eps_R, kappa_star, kappa_floor)`` -> is the fake frame's pose accepted?

    Checked against the pipeline with the floor off and at its default, for every fake of ``fakes``.
    """
    floors = (0.0, pose_cfg.kappa_floor)

    def you_accept(fake: dict, floor: float) -> bool:
        return call(answer, fake, pose_cfg.eps_t, pose_cfg.eps_R, pose_cfg.kappa_star, floor)

    # the answer first: a blank stub stops here, before the pipeline's 2 x len(fakes) runs
    yours = {floor: [f["seed"] for f in fakes if you_accept(f, floor)] for floor in floors}
    accepted = {floor: [f["seed"] for f in fakes if pipeline_accepts(episode, f, floor)] for floor in floors}
    for floor in floors:
        assert yours[floor] == accepted[floor], (f"floor {floor}: you accept the fakes of fault seeds {yours[floor]}, "
                                                 f"the pipeline accepted {accepted[floor]}")
    off, on = accepted[0.0], accepted[pose_cfg.kappa_floor]
    caught = [s for s in off if s not in on]
    return (f"the jump test alone lets {len(off)} of {len(fakes)} fake frames through; the floor rejects {len(caught)} of "
            f"them (fault seeds {caught}) and {len(on)} get past both (fault seeds {on}): a fake fit above the floor "
            "that lands within eps_t and eps_R of the previous pose passes both tests")
