"""AIDS's per-frame pose errors, drawn so that each colour means one thing.

`aids_plots.pose_error_plot` draws the rotation error in the fallback's orange, the same colour as
the shading of the frames whose pose came from the fallback; `pose_error_plot` here redraws it in
purple and adds a legend for the shading. Everything else (axes in mm, deg and kappa) is the same.
"""

from __future__ import annotations

from matplotlib.figure import Figure
from matplotlib.patches import Patch

from gem4d_lite.viz import aids_plots, aids_views

ROTATION_COLOR = "tab:purple"


def pose_error_plot(report, kappa_star: float | None = None, kappa_floor: float | None = None) -> Figure:
    """Translation error (mm), rotation error (deg, purple) and kappa_t per frame; fallback frames shaded orange."""
    fig = aids_plots.pose_error_plot(report, kappa_star=kappa_star, kappa_floor=kappa_floor)
    translation_ax, rotation_ax = fig.axes[:2]
    rotation_ax.get_lines()[0].set_color(ROTATION_COLOR)
    shading = Patch(color=aids_views.FALLBACK_COLOR, alpha=0.2, label="pose from the fallback")
    translation_ax.legend(handles=[shading], fontsize=7, loc="upper right")
    title = translation_ax.get_title().replace(" (orange = fallback frames)", "")
    translation_ax.set_title(title, fontsize=9)
    return fig
