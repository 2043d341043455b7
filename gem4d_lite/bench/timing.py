"""Wall time of a call, the fastest of a few (notebook 02's step and rollout timings)."""

from __future__ import annotations

import time
from collections.abc import Callable


def best_time(fn: Callable[[], object], repeats: int = 3) -> tuple[float, object]:
    """(fastest wall time in seconds over ``repeats`` calls, the last call's result)."""
    best, result = float("inf"), None
    for _ in range(max(1, int(repeats))):
        start = time.perf_counter()
        result = fn()
        best = min(best, time.perf_counter() - start)
    return best, result
