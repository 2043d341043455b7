"""studies/regrade.py (`gem4d-lite regrade-frame-models`): the command passes its cache and note and prints the
new numbers; an empty note or a missing cache is one error line. (The regrade itself rewrites the shipped headers,
so it is not run here.)"""

from gem4d_lite import cli
from gem4d_lite.studies import regrade


def test_the_command_passes_its_arguments_and_prints_the_numbers(tmp_path, monkeypatch, capsys):
    calls = []
    monkeypatch.setattr(regrade, "regrade_frame_models",
                        lambda cache, note: calls.append((cache, note)) or {"vae": {"val_psnr_db": 30.0}})
    assert cli.main(["regrade-frame-models", "--note", "camera path changed", "--cache", str(tmp_path)]) == 0
    assert calls == [(str(tmp_path), "camera path changed")]
    assert "vae {'val_psnr_db': 30.0}" in capsys.readouterr().out


def test_an_empty_note_or_a_missing_cache_is_refused(tmp_path, capsys):
    assert cli.main(["regrade-frame-models", "--note", " ", "--cache", str(tmp_path)]) == 2
    assert cli.main(["regrade-frame-models", "--note", "x", "--cache", str(tmp_path / "none")]) == 2
    assert "argument --cache" in capsys.readouterr().err
