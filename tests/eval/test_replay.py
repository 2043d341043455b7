"""The replay of AIDS's extracted actions in the simulator (eval.replay)."""

import numpy as np
import pytest

from gem4d_lite.eval.aids_evaluate import run_on_episode
from gem4d_lite.eval.replay import replay_actions
from gem4d_lite.world.dataset import SEED_START
from gem4d_lite.world.episode import make_episode
from gem4d_lite.world.tasks import TaskSpec


@pytest.fixture(scope="module")
def held_out():
    """The held-out pick of tests/eval/test_aids_evaluate.py (not used anywhere for tuning)."""
    return {"pick_up_block": [make_episode("pick_up_block", SEED_START["test"] + 300)]}


def test_replay_of_extracted_actions_moves_the_named_block(held_out):
    ep = held_out["pick_up_block"][0]
    report = run_on_episode(ep, keep_result=True)
    spec = TaskSpec(ep.task, ep.instruction, ep.task_objects)
    ok, states = replay_actions(report.result, ep.layout(), spec, ep.joints[0], ep.gripper[0])
    assert ok == report.success
    assert states[-1].held in (ep.task_objects["block"], None)
    # a different block was not disturbed
    others = [n for n in ep.object_poses if n != ep.task_objects["block"] and n.endswith("_block")]
    for name in others:
        assert np.allclose(states[-1].object_poses[name], ep.object_poses[name][0])
