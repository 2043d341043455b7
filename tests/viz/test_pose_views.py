"""pose_views.pose_error_plot: the rotation line is not the fallback's orange, and the shading has a legend."""

import matplotlib

matplotlib.use("Agg")

from matplotlib.colors import to_rgba  # noqa: E402

from gem4d_lite.aids.config import AIDSConfig  # noqa: E402
from gem4d_lite.eval.aids_evaluate import run_on_episode  # noqa: E402
from gem4d_lite.viz import aids_views, pose_views  # noqa: E402
from gem4d_lite.world.dataset import SEED_START  # noqa: E402
from gem4d_lite.world.episode import make_episode  # noqa: E402


def test_rotation_line_and_fallback_shading_differ():
    episode = make_episode("pick_up_block", SEED_START["test"] + 501)
    report = run_on_episode(episode, AIDSConfig(), "blur", 1.0, 0, keep_result=True)
    fig = pose_views.pose_error_plot(report)
    rotation = fig.axes[1].get_lines()[0]
    assert to_rgba(rotation.get_color()) != to_rgba(aids_views.FALLBACK_COLOR)
    assert fig.axes[1].get_ylabel() == "rotation (deg)" and fig.axes[0].get_ylabel() == "translation (mm)"
    assert [t.get_text() for t in fig.axes[0].get_legend().get_texts()] == ["pose from the fallback"]
