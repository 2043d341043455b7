"""``gem4d-lite bench``: speed of every part of the kit, printed as ratios measured side by side in one run.

- :mod:`.world_model`: video-DiT training FLOP/s against fp32 ``torch.mm``, joint step against
  video-only step, sampling with and without the geometry branch;
- :mod:`.rendering`: the renderer's frames/s against a bare embree cast of the same rays;
- :mod:`.aids_speed`: AIDS seconds per clip with the per-stage split;
- :mod:`.suite`: the demo's wall time, the test suite's and each notebook's, and the table that
  puts them all together (:func:`.suite.run_bench`).
- :mod:`.world_speed` (``--world``): renderer against a bare cast, make_episode's stage split, a dataset
  build; :mod:`.tracker_quality` (``--tracker``): the LK tracker against the exact tracks, per part;
- :mod:`.timing`: the fastest of a few calls (notebook 02's timings).

Timings never become test assertions; ``docs/benchmarks.md`` records runs.
"""

from gem4d_lite.bench.suite import as_json, format_table, run_bench

__all__ = [
    "as_json",
    "format_table",
    "run_bench",
]
