"""The README's two set-up commands and CI agree, and the console script is wired up."""

import re
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent


def _readme_commands() -> list[str]:
    text = (ROOT / "README.md").read_text()
    setup = text.split("## Set up", 1)[1].split("\n## ", 1)[0]
    return re.findall(r"```bash\n(.+?)\n```", setup, flags=re.S)


def test_readme_opens_with_exactly_two_setup_commands():
    commands = _readme_commands()
    assert len(commands) == 2, commands
    assert commands[0].strip().endswith("gem4d-lite demo") and "pytest" in commands[1]  # the demo comes first


def test_ci_runs_the_readme_test_command_verbatim():
    ci = (ROOT / ".ci" / "run").read_text().splitlines()
    assert _readme_commands()[1].strip() in [line.strip() for line in ci]
    assert "torch==" in (ROOT / ".ci" / "run").read_text()  # CPU torch before the project


def test_console_script_help_lists_the_commands():
    out = subprocess.run([sys.executable, "-m", "gem4d_lite.cli", "--help"], capture_output=True, text=True,
                         check=True).stdout
    for command in ("world", "dataset", "expert-stats"):
        assert command in out


def test_cli_reports_bad_input_without_a_traceback(tmp_path):
    result = subprocess.run([sys.executable, "-m", "gem4d_lite.cli", "world", "--width", "7", "--out",
                             str(tmp_path)], capture_output=True, text=True)
    assert result.returncode == 2
    assert "bad resolution" in result.stderr and "Traceback" not in result.stderr


def test_cli_world_then_aids_writes_every_output(tmp_path):
    """`gem4d-lite world`, then AIDS on its episode: files exist and the report says success."""
    import json

    run = [sys.executable, "-m", "gem4d_lite.cli"]
    subprocess.run(run + ["world", "--task", "pick_up_block", "--seed", "0", "--out", str(tmp_path / "w")],
                   check=True, capture_output=True)
    for name in ("episode.npz", "episode.rrd", "scene.html"):
        assert (tmp_path / "w" / name).stat().st_size > 10_000, name
    result = subprocess.run(run + ["aids", "--episode", str(tmp_path / "w" / "episode.npz"), "--out",
                                   str(tmp_path / "a")], capture_output=True, text=True)
    assert result.returncode == 0, result.stderr
    report = json.loads((tmp_path / "a" / "report.json").read_text())
    assert report["success"] is True and report["status"] == "ok"
    assert max(e for e in report["translation_error_m"] if e is not None) < 0.02
    for name in ("trajectory.npz", "aids.rrd", "aids.html"):
        assert (tmp_path / "a" / name).exists(), name


def test_the_readme_tables_are_the_result_files():
    sys.path.insert(0, str(ROOT / "scripts"))
    from sync_readme import MARKER, synced

    readme = (ROOT / "README.md").read_text()
    names = [name for name, _ in MARKER.findall(readme)]
    assert {"results/table1.md", "results/table2.md", "results/table3.md", "results/checkpoints.md"} <= set(names)
    assert synced(readme, ROOT) == readme, "README.md differs from results/: run python scripts/sync_readme.py"


def test_sync_readme_replaces_only_what_is_between_markers(tmp_path):
    sys.path.insert(0, str(ROOT / "scripts"))
    from sync_readme import synced

    (tmp_path / "results").mkdir()
    (tmp_path / "results" / "t.md").write_text("| a |\n|---|\n| 2 |\n")
    text = "intro\n<!-- results/t.md -->\n| a |\n|---|\n| 1 |\n<!-- /results/t.md -->\nafter\n"
    assert synced(text, tmp_path) == "intro\n<!-- results/t.md -->\n| a |\n|---|\n| 2 |\n<!-- /results/t.md -->\nafter\n"
    with pytest.raises(FileNotFoundError, match="results/u.md"):
        synced(text.replace("t.md", "u.md"), tmp_path)
