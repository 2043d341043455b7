"""The replay of AIDS's actions in the simulator: what an evaluation does with them, not what AIDS reads.

    result = extract_actions(rgb, depth, K, world_T_cam0, instruction, start_joints)  # aids.pipeline
    success, states = replay_actions(result, layout, task_spec, start_joints, start_gripper)

AIDS never sees the simulator; the replay starts it from the episode's true layout and joints and asks
the task whether it succeeded.
"""

from __future__ import annotations

import numpy as np

from gem4d_lite.aids.pipeline import AIDSResult
from gem4d_lite.world.arm import default_arm
from gem4d_lite.world.scene import Layout
from gem4d_lite.world.simulator import SimState, Simulator
from gem4d_lite.world.tasks import TaskSpec, get_task


def replay_actions(result: AIDSResult, layout: Layout, spec: TaskSpec, start_joints: np.ndarray,
                   start_gripper: float, substeps: int = 8) -> tuple[bool, list[SimState]]:
    """Execute the extracted actions in the simulator; (task success, states after each step)."""
    if result.actions_joints is None:
        raise ValueError(f"no actions to replay (AIDS {result.status} at {result.stage}: {result.reason})")
    sim = Simulator(layout, default_arm(), substeps=substeps)
    states = [sim.reset(start_joints, start_gripper)]
    for joints, opening in zip(result.actions_joints, result.actions_gripper):
        states.append(sim.step(joints, opening))
    return get_task(spec.task).success(states[-1], spec), states
