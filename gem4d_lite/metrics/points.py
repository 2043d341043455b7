"""Point-cloud distance: Chamfer-L1 as in Occupancy Networks.

    chamfer_l1(A, B) = 0.5 * ( mean_{a in A} min_{b in B} ||a - b||
                             + mean_{b in B} min_{a in A} ||a - b|| )

with unsquared Euclidean distances, in the units of the points (metres for metric clouds).

Not the same number as PyTorch3D's `pytorch3d.loss.chamfer_distance`, which by default SUMS the
two directions (no 0.5) and uses SQUARED distances; convert before comparing across papers.
"""

from __future__ import annotations

import numpy as np
from scipy.spatial import cKDTree


def _points(p, name: str) -> np.ndarray:
    p = np.asarray(p, dtype=np.float64)
    if p.ndim != 2 or p.shape[1] != 3:
        raise ValueError(f"{name} must have shape (N, 3), got {p.shape}")
    if p.shape[0] == 0:
        raise ValueError(f"{name} is empty: Chamfer distance needs at least one point per set")
    if np.isnan(p).any():
        raise ValueError(f"{name} contains NaN")
    if not np.isfinite(p).all():
        raise ValueError(f"{name} contains inf")
    return p


def chamfer_l1(points_a, points_b) -> float:
    """Symmetric Chamfer-L1 distance between two point sets (Occupancy Networks' definition).

    Args:
        points_a: (N, 3) points; points_b: (M, 3) points, N and M may differ; same units.
    Returns:
        0.5 * (mean nearest-neighbour distance a -> b + mean nearest-neighbour distance b -> a),
        unsquared Euclidean, in the points' units; 0 for identical sets. Nearest neighbours via
        scipy.spatial.cKDTree (exact).
    Raises:
        ValueError for a wrong shape, an empty set, or NaN / inf coordinates.
    """
    a = _points(points_a, "points_a")
    b = _points(points_b, "points_b")
    d_ab, _ = cKDTree(b).query(a, k=1)
    d_ba, _ = cKDTree(a).query(b, k=1)
    return float(0.5 * (d_ab.mean() + d_ba.mean()))
