"""scripts/motion_by_part.py: an --extra row is one checkpoint or the seeds of one model."""

from __future__ import annotations

import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "scripts"))
from motion_by_part import parse_extra  # noqa: E402


def test_an_extra_row_takes_one_stem_or_several_seeds(tmp_path):
    for name in ("a_s0", "a_s1"):
        (tmp_path / f"{name}.json").write_text("{}")
    assert parse_extra(f"one={tmp_path / 'a_s0'}") == ("one", [tmp_path / "a_s0"])
    assert parse_extra(f"a (2 seeds)={tmp_path / 'a_s0'},{tmp_path / 'a_s1'}") == (
        "a (2 seeds)", [tmp_path / "a_s0", tmp_path / "a_s1"])


@pytest.mark.parametrize("extra", ["no-stem", "name=", "=stem", "name=missing_s0"])
def test_a_malformed_or_missing_extra_is_refused(tmp_path, extra, monkeypatch):
    monkeypatch.chdir(tmp_path)
    with pytest.raises(SystemExit, match="NAME=STEM"):
        parse_extra(extra)
