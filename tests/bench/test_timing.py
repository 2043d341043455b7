"""bench/timing.py: the fastest of a few calls, and the last call's result."""

from gem4d_lite.bench.timing import best_time


def test_best_time_keeps_the_fastest_call():
    calls = []
    seconds, result = best_time(lambda: calls.append(1) or len(calls), repeats=3)
    assert result == 3 and len(calls) == 3 and 0 <= seconds < 1.0
    _, once = best_time(lambda: calls.append(1) or len(calls), repeats=0)  # at least one call
    assert once == 4
