"""eval.teacher_view and viz.teacher_panel on a random teacher: shapes, a perfect readout grades perfect, figures label their scales."""

import matplotlib

matplotlib.use("Agg")

import numpy as np  # noqa: E402
import torch  # noqa: E402

from gem4d_lite.eval.teacher_view import (  # noqa: E402
    pick_moving_block_clip,
    teacher_errors,
    teacher_readout,
    token_pca,
)
from gem4d_lite.models.teacher import GeometryTeacher  # noqa: E402
from gem4d_lite.viz import teacher_panel  # noqa: E402


def test_readout_grades_and_figures():
    torch.manual_seed(0)
    teacher = GeometryTeacher(image_size=32, num_frames=3, patch=16, hidden=16, depth=2, heads=2)
    rgb = np.random.default_rng(0).integers(0, 256, (3, 32, 32, 3), dtype=np.uint8)
    out = teacher_readout(teacher, rgb)
    assert out["depth"].shape == out["motion"].shape == (3, 32, 32)
    assert out["cam0_T_cam"].shape == (3, 4, 4) and out["tokens"].shape == (3, 4, 16)
    moving = out["motion"] > 0.5
    perfect = teacher_errors(out, out["depth"], moving, out["cam0_T_cam"])
    assert perfect["depth_abs_rel"] < 1e-6 and perfect["camera_translation_cm"] < 1e-6
    assert perfect["motion_iou"] in (1.0,) or np.isnan(perfect["motion_iou"])
    worse = teacher_errors(out, 2 * out["depth"], moving, out["cam0_T_cam"])
    assert abs(worse["depth_abs_rel"] - 0.5) < 1e-5
    pca = token_pca({"a": out["tokens"]})
    assert pca["a"].shape == (3, 4, 3) and pca["a"].min() >= 0 and pca["a"].max() <= 1
    fig = teacher_panel.teacher_figure(rgb, {"depth": out["depth"], "moving": moving}, {"a": out}, frames=(0, 2))
    assert {ax.get_ylabel() for ax in fig.axes[-2:]} == {"depth (m)", "P(moving)"}
    assert teacher_panel.camera_figure(out["cam0_T_cam"], {"a": out}).axes[0].get_ylabel() == "camera x (cm)"
    teacher_panel.token_figure(pca, grid=2)


def test_pick_moving_block_clip():
    moved = np.zeros((3, 2, 4, 4), bool)
    moved[1, :, :2] = True
    assert pick_moving_block_clip(moved) == 1
