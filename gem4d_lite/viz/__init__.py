"""Visualization of toy-world episodes: rerun recordings, meshcat scenes and matplotlib figures.

- `viz.rerun_log.log_episode(episode, path)` writes an `.rrd` recording (open it with `rerun path.rrd`
  or `rr.notebook_show()`).
- `viz.meshcat_scene.episode_scene(episode)` / `write_scene_html(episode, path)` build an animated
  3D scene (point clouds, tracks, EE triads, the arm) and save it as a standalone HTML page.
- `viz.plots` has the colors and point clouds the other two share, and matplotlib strips of
  frames (with tracks) and depth maps for notebooks.

The package never imports viz (docs/design.md §3 Layers); only the CLI and notebooks do, so the
heavy viewers (rerun, meshcat) are loaded only when something is drawn.
"""
