"""Flow matching core (paper section 3.2), shared by the video DiT and the geometry DiT.

- :mod:`gem4d_lite.flow.path`: THE statement of the time convention
  (``x_t = (1 - t) x_data + t noise``, ``v* = noise - x_data``, sampling runs t = 1 -> 0),
  the straight-path interpolation and training-time sampling.
- :mod:`gem4d_lite.flow.losses`: the flow-matching MSE (optionally over a token mask) and
  REPA's negative cosine alignment loss.
- :mod:`gem4d_lite.flow.samplers`: fixed-step ODE solvers (Euler, Heun, midpoint) from
  noise (t = 1) to data (t = 0).
"""

from gem4d_lite.flow.losses import flow_matching_loss, geometry_forcing_losses, negative_cosine_alignment
from gem4d_lite.flow.path import interpolate, sample_times, target_velocity
from gem4d_lite.flow.samplers import sample

__all__ = [
    "flow_matching_loss",
    "geometry_forcing_losses",
    "negative_cosine_alignment",
    "interpolate",
    "sample_times",
    "target_velocity",
    "sample",
]
