"""The AIDS results the views draw, extracted once per session: a held-out pick, at the default thresholds
(`clean`) and with a tight jump threshold that makes fallback frames (`tight`), and the replay of `clean`'s actions."""

import pytest

from gem4d_lite.aids.config import AIDSConfig
from gem4d_lite.eval.aids_study import extract_with
from gem4d_lite.eval.replay import replay_actions
from gem4d_lite.world.dataset import SEED_START
from gem4d_lite.world.episode import make_episode
from gem4d_lite.world.tasks import TaskSpec


@pytest.fixture(scope="session")
def episode():
    """A held-out pick (it has grasp candidates), as in notebook 03."""
    return make_episode("pick_up_block", SEED_START["test"] + 501)


@pytest.fixture(scope="session")
def clean(episode):
    return extract_with(episode)


@pytest.fixture(scope="session")
def tight(episode):
    """eps_t = 2 cm: the EE moves ~5 cm per frame, so correct low-kappa poses are rejected: fallback frames exist.

    kappa* and the floor are moved off their defaults (without changing any decision: every clean kappa lies
    between them) so that the views must take the drawn thresholds from `result.config`."""
    out = extract_with(episode, eps_t=0.02, kappa_star=0.95, kappa_floor=0.45)
    assert out["fallback_frames"], "expected the 2 cm jump threshold to reject some poses"
    assert out["result"].config is out["config"]
    assert (out["config"].pose.kappa_star, out["config"].pose.kappa_floor) != (AIDSConfig().pose.kappa_star,
                                                                              AIDSConfig().pose.kappa_floor)
    return out


@pytest.fixture(scope="session")
def replay_states(episode, clean):
    spec = TaskSpec(episode.task, episode.instruction, episode.task_objects)
    _, states = replay_actions(clean["result"], episode.layout(), spec, episode.joints[0], episode.gripper[0],
                               substeps=episode.config["substeps"])
    return states
