"""Links to checkpoints in another folder: a study or a rebuild trains and grades against the shipped VAE,
teachers and graders without copying them (a checkpoint is its stem's .json and .safetensors, see :mod:`.io`)."""

from __future__ import annotations

from pathlib import Path


def link_checkpoints(checkpoints: Path, out: Path, names: tuple[str, ...]) -> None:
    """Symlink the checkpoints ``names`` (stems under ``checkpoints``) into ``out``, where a recipe reads them
    beside its own output (a study trains against the shipped VAE and teachers); existing links are kept, and
    links left dangling (their checkout moved or was removed) are made again."""
    for name in names:
        for suffix in (".json", ".safetensors"):
            link = out / f"{name}{suffix}"
            if link.is_symlink() and not link.exists():
                link.unlink()
            if not link.exists():
                link.symlink_to((checkpoints / f"{name}{suffix}").resolve())
