"""Evaluation metrics (paper Tables 1-2), each matched to a named reference implementation.

tracking   TAP-Vid point-tracking metrics (delta^vis_avg, occlusion accuracy, average Jaccard),
           as google-deepmind/tapnet's `compute_tapvid_metrics`, plus the zero-motion floor;
           fractions in [0, 1] (papers print them x100).
video      PSNR (dB), SSIM with Wang et al.'s settings (as scikit-image with gaussian_weights=True,
           sigma=1.5, use_sample_covariance=False), and the Frechet distance used by FVD-lite
           (squared feature units; compare only at equal sample counts).
depth      AbsRel, delta_1, delta_2 with optional median or least-squares scale+shift alignment.
points     Chamfer-L1: half the sum of the mean unsquared nearest-neighbour distances both ways (m).
"""

from gem4d_lite.metrics.depth import align_depth, depth_metrics
from gem4d_lite.metrics.points import chamfer_l1
from gem4d_lite.metrics.tracking import (mean_over_videos, query_points_first, tapvid_metrics, tapvid_metrics_batch,
                                         zero_motion_tracks)
from gem4d_lite.metrics.video import frechet_distance, frechet_distance_from_stats, psnr, ssim

__all__ = [
    "align_depth",
    "depth_metrics",
    "chamfer_l1",
    "mean_over_videos",
    "query_points_first",
    "tapvid_metrics",
    "tapvid_metrics_batch",
    "zero_motion_tracks",
    "frechet_distance",
    "frechet_distance_from_stats",
    "psnr",
    "ssim",
]
