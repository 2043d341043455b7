"""Does a rollout follow its instruction, or the motion its scene usually gets? The same clip, another object named.

A world model can miss the instructed object for two reasons that call for different levers: it reads the
instruction but cannot find the named object's place in I_0, or it does not read the instruction and sends the
gripper where such scenes usually send it. The swap test tells them apart. For each clip whose scene holds
another object of the instructed one's kind (`target_choice.candidates`), the instruction is rewritten to name
that object instead, the color word only ("lift the blue block" -> "lift the red block", `swapped_instruction`),
and the model rolls out twice from the same I_0 with the same noise: once per instruction. `went_for` sorts
each rollout by the object its gripper went for (in the true clip's approach frames: the grasp of the instructed
block, the last frame of a reach):

* ``named``: the object its own instruction names;
* ``other named``: the object the other instruction of the pair names;
* ``another``: a third object of that kind; ``none``: near none of them.

A model that reads its instruction goes for ``named`` about as often in the swapped rollouts as in the original
ones, and the pair goes to two different objects; one that ignores it goes to the same object both times, so
that the swapped rollouts go for ``other named`` about as often as the originals go for ``named``.
"""

from __future__ import annotations

import numpy as np

from gem4d_lite.eval.target_choice import NONE, candidates, instructed_object, went_for
from gem4d_lite.world.episode import Episode

NAMED, OTHER_NAMED, ANOTHER = "named", "other named", "another"
SORTS = (NAMED, OTHER_NAMED, ANOTHER, NONE)


def color_of(name: str) -> str:
    """The color word of an object name: ``"blue_block"`` -> ``"blue"``."""
    return name.rsplit("_", 1)[0]


def swapped_instruction(episode: Episode) -> tuple[str, str] | None:
    """(the instruction with another object of the instructed one's kind named, that object), or None when the
    scene holds no other. Of several others, the one at ``seed % count`` in name order (fixed per episode)."""
    instructed = instructed_object(episode)
    others = sorted(c for c in candidates(episode) if c != instructed)
    if not others:
        return None
    other = others[episode.seed % len(others)]
    kind = instructed.rsplit("_", 1)[-1]
    old, new = f"the {color_of(instructed)} {kind}", f"the {color_of(other)} {kind}"
    if episode.instruction.count(old) != 1:
        raise ValueError(f"instruction {episode.instruction!r} does not name {old!r} exactly once")
    return episode.instruction.replace(old, new), other


def sort_rollout(frames: np.ndarray, episode: Episode, named: str, other_named: str) -> str:
    """One of ``SORTS`` for the rollout ``frames`` (F, H, W, 3) uint8 of ``episode``'s first frame, whose
    instruction named ``named``; ``other_named``: the object the other instruction of its pair names."""
    target = went_for(frames, episode)
    if target == NONE:
        return NONE
    return NAMED if target == named else OTHER_NAMED if target == other_named else ANOTHER


def swap_summary(original: list[str], swapped: list[str], tasks: list[str]) -> dict[str, dict]:
    """Per task and over ``"all"``: clips, the share of each sort among the original and the swapped rollouts, and
    of the pairs: ``both named`` (each rollout went for its own object) and ``same object`` (both went for the
    same one of the two: the instruction made no difference). original, swapped: sorts (N,); tasks: (N,)."""
    out = {}
    for task in [*sorted(set(tasks)), "all"]:
        idx = [i for i, t in enumerate(tasks) if task in ("all", t)]
        a, b = [original[i] for i in idx], [swapped[i] for i in idx]
        out[task] = {
            "clips": len(idx),
            "original": {s: a.count(s) / len(idx) for s in SORTS},
            "swapped": {s: b.count(s) / len(idx) for s in SORTS},
            "both named": sum(x == y == NAMED for x, y in zip(a, b)) / len(idx),
            "same object": sum({x, y} == {NAMED, OTHER_NAMED} for x, y in zip(a, b)) / len(idx),
        }
    return out
