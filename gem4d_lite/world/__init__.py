"""The toy world (docs/design.md §5 for the Episode contract): scenes, the arm, the expert, the renderer and
the episodes they make.

``make_episode(task, seed)`` runs the expert on one task and renders it into an :class:`Episode`
(rgb, depth, instance masks, camera poses, EE poses, joints, tracks); ``save_episode`` /
``load_episode`` write and read one episode; ``build_dataset`` / ``open_dataset`` build and read a
split of them (seeds from ``SEED_START[split]``).
"""

from gem4d_lite.world.camera_motion import CameraMotion
from gem4d_lite.world.dataset import SEED_START, SPLIT_SIZE, EpisodeDataset, build_dataset, open_dataset
from gem4d_lite.world.episode import Episode, EpisodeFileError, WorldConfig, load_episode, make_episode, save_episode
from gem4d_lite.world.tasks import TASKS, TaskSpec, get_task

__all__ = [
    "CameraMotion",
    "SEED_START",
    "SPLIT_SIZE",
    "EpisodeDataset",
    "build_dataset",
    "open_dataset",
    "Episode",
    "EpisodeFileError",
    "WorldConfig",
    "load_episode",
    "make_episode",
    "save_episode",
    "TASKS",
    "TaskSpec",
    "get_task",
]
