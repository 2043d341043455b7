"""How good is the scripted expert? Success over many seeds, measured before any rejection.

For each seed, the first layout (attempt 0) is sampled, planned and executed once:
- `layout_rejected`: the sampler could not place the objects (table too full);
- `plan_failed`: IK found no continuous joint trajectory (unreachable layout);
- `succeeded` / `failed`: the plan ran in the simulator and the task's predicate judged it.
`execution_success_rate` = succeeded / (succeeded + failed) is the expert's own skill;
`make_episode` then rejects and resamples every non-success, so emitted episodes all succeed.
"""

from __future__ import annotations

from collections import Counter
from dataclasses import dataclass

import numpy as np
from tqdm.auto import tqdm

from gem4d_lite.world import tasks as task_lib
from gem4d_lite.world.arm import default_arm
from gem4d_lite.world.episode import WorldConfig, run_expert
from gem4d_lite.world.expert import PlanningError


@dataclass
class ExpertStats:
    task: str
    seeds: int
    counts: dict[str, int]

    @property
    def execution_success_rate(self) -> float:
        done = self.counts.get("succeeded", 0) + self.counts.get("failed", 0)
        return self.counts.get("succeeded", 0) / max(done, 1)

    @property
    def first_attempt_success_rate(self) -> float:
        return self.counts.get("succeeded", 0) / max(self.seeds, 1)


def measure_expert(task: str, seeds: range | list[int], config: WorldConfig | None = None,
                   progress: bool = False) -> ExpertStats:
    """Run the expert once per seed (attempt 0) and count the outcomes."""
    config = config or WorldConfig()
    arm = default_arm()
    task_obj = task_lib.get_task(task)
    counts: Counter[str] = Counter()
    for seed in tqdm(list(seeds), desc=f"expert {task}", disable=not progress):
        rng = np.random.default_rng([int(seed), 0])
        try:
            _, spec, _, states = run_expert(task_obj, rng, config, arm)
        except PlanningError:
            counts["plan_failed"] += 1
            continue
        except RuntimeError:
            counts["layout_rejected"] += 1
            continue
        counts["succeeded" if task_obj.success(states[-1], spec) else "failed"] += 1
    return ExpertStats(task, len(list(seeds)), dict(counts))
