"""Visualization of toy-world episodes: rerun recordings, meshcat scenes and matplotlib figures.

- `viz.rerun_log.log_episode(episode, path)` writes an `.rrd` recording (open it with `rerun path.rrd`
  or `rr.notebook_show()`).
- `viz.meshcat_scene.episode_scene(episode)` / `write_scene_html(episode, path)` build an animated
  3D scene (point clouds, tracks, EE triads, the arm) and save it as a standalone HTML page.
- `viz.plots` has the colors and point clouds the other two share, and matplotlib strips of
  frames (with tracks) and depth maps for notebooks.

Nothing below viz imports it (docs/design.md §3 Layers); the CLI imports it inside the commands that
draw, so the heavy viewers (rerun, meshcat) are loaded only when something is drawn.
"""

from gem4d_lite.viz.meshcat_scene import episode_scene, write_scene_html
from gem4d_lite.viz.plots import depth_strip, frame_strip, track_colors
from gem4d_lite.viz.rerun_log import log_episode

__all__ = [
    "episode_scene",
    "write_scene_html",
    "depth_strip",
    "frame_strip",
    "track_colors",
    "log_episode",
]
