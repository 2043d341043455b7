"""checkpoints/table.py (`gem4d-lite checkpoints`): one row per shipped checkpoint header, its numbers from the header."""

import json

from gem4d_lite import cli
from gem4d_lite.checkpoints.loaders import checkpoint_dir
from gem4d_lite.checkpoints.table import checkpoint_table


def test_one_row_per_shipped_checkpoint():
    root = checkpoint_dir()
    names = sorted(p.stem for p in root.glob("*.json") if p.stem != "training_times")
    lines = checkpoint_table().splitlines()
    assert lines[0].startswith("| checkpoint | size |") and len(lines) == 2 + len(names)
    assert [line.split("`")[1] for line in lines[2:]] == names
    vae = json.loads((root / "vae.json").read_text())["meta"]
    assert f"reconstruction PSNR {vae['val_psnr_db']:.1f} dB" in next(line for line in lines if "`vae`" in line)


def test_the_command_writes_the_table_or_refuses_a_bad_folder(tmp_path, capsys):
    assert cli.main(["checkpoints", "--out", str(tmp_path / "t.md")]) == 0
    assert (tmp_path / "t.md").read_text() == checkpoint_table()
    assert cli.main(["checkpoints", "--checkpoints", str(tmp_path / "missing")]) == 2
    assert "argument --checkpoints" in capsys.readouterr().err
