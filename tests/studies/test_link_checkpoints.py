"""link_checkpoints: a recipe's output folder links the shipped checkpoints it reads, and mends dangling links."""

from __future__ import annotations

from gem4d_lite.checkpoints.links import link_checkpoints


def test_links_are_made_kept_and_remade_when_they_dangle(tmp_path):
    shipped, out = tmp_path / "shipped", tmp_path / "out"
    shipped.mkdir()
    out.mkdir()
    for suffix in (".json", ".safetensors"):
        (shipped / f"vae{suffix}").write_text(suffix)
    (out / "vae.json").symlink_to(tmp_path / "a_removed_checkout" / "vae.json")  # dangling
    link_checkpoints(shipped, out, ("vae",))
    for suffix in (".json", ".safetensors"):
        link = out / f"vae{suffix}"
        assert link.is_symlink() and link.resolve() == (shipped / f"vae{suffix}").resolve()
        assert link.read_text() == suffix
    link_checkpoints(shipped, out, ("vae",))  # a second call keeps them
    assert (out / "vae.json").read_text() == ".json"
