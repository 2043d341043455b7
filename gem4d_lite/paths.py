"""Where the shipped data lives: `tiny_data/` at the repository root (override with GEM4D_LITE_DATA)."""

from __future__ import annotations

import os
from pathlib import Path

REPO_ROOT = Path(__file__).resolve().parent.parent


def tiny_data_dir() -> Path:
    """The folder holding robot/, checkpoints/, sample episodes and MANIFEST.json."""
    override = os.environ.get("GEM4D_LITE_DATA")
    path = Path(override) if override else REPO_ROOT / "tiny_data"
    if not path.is_dir():
        raise FileNotFoundError(
            f"tiny_data folder not found at {path}; install the package from a checkout (pip install -e .) "
            "or point GEM4D_LITE_DATA at a copy of tiny_data/"
        )
    return path


def robot_dir() -> Path:
    """tiny_data/robot: the toy arm's URDF and the end-effector CAD mesh."""
    return tiny_data_dir() / "robot"
