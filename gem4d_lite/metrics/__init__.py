"""Evaluation metrics (paper Tables 1-2), each matched to a named reference implementation.

tracking   TAP-Vid point-tracking metrics (delta^vis_avg, occlusion accuracy, average Jaccard),
           as google-deepmind/tapnet's `compute_tapvid_metrics`, plus the zero-motion floor.

Every metric returns plain floats in [0, 1]; papers (and GEM-4D's tables) print them x100.
"""
