"""The README's set-up block and CI agree, what the README and the docs show exists, and the console script works."""

import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
README = ROOT / "README.md"
DOCS = sorted((ROOT / "docs").glob("*.md"))
LINK = re.compile(r"!?\[[^\]]*\]\(([^)\s]+)\)")


def _section(text: str, title: str) -> str:
    return text.split(f"## {title}", 1)[1].split("\n## ", 1)[0]


def _readme_blocks() -> list[str]:
    """The code blocks of the README's *Set up* section: the ordered set-up block, then the test command."""
    return re.findall(r"```bash\n(.+?)\n```", _section(README.read_text(), "Set up"), flags=re.S)


def _ci_commands() -> list[str]:
    """Every command .ci/run runs, in order (lines split at `&&`, comments and blank lines dropped)."""
    commands = []
    for line in (ROOT / ".ci" / "run").read_text().splitlines():
        if line.strip() and not line.lstrip().startswith("#"):
            commands += [part.strip() for part in line.split("&&")]
    return commands


def test_readme_setup_is_one_ordered_block_then_the_test_command():
    blocks = _readme_blocks()
    assert len(blocks) == 2, blocks
    setup = [line.strip() for line in blocks[0].splitlines()]
    assert "venv" in setup[0], setup
    torch_line = next(i for i, line in enumerate(setup) if re.search(r"pip install torch==[\d.]+", line))
    assert "--index-url https://download.pytorch.org/whl/cpu" in setup[torch_line]  # the CPU build, not CUDA
    assert torch_line < setup.index('pip install -e ".[test]"')  # torch first: the kit's torch>=2.3 is satisfied
    assert setup[-1] == "gem4d-lite demo"
    assert blocks[1].strip() == "python -m pytest"


def test_ci_runs_the_readme_steps_in_the_same_order():
    ci = _ci_commands()
    readme_torch = re.search(r"torch==([\d.]+)", _readme_blocks()[0]).group(1)
    torch_at = next(i for i, command in enumerate(ci) if "install" in command and "torch==" in command)
    assert re.search(r"torch==([\d.]+)", ci[torch_at]).group(1) == readme_torch
    install_at = ci.index('pip install -e ".[test]"')
    assert torch_at < install_at < ci.index(_readme_blocks()[1].strip())  # verbatim: python -m pytest


def test_readme_is_a_short_page():
    assert len(README.read_text().splitlines()) <= 250


@pytest.mark.parametrize("page", [README, *DOCS], ids=lambda p: str(p.relative_to(ROOT)))
def test_every_relative_link_resolves(page):
    """Every relative link and image of README.md and docs/*.md points at a file, and at a heading if it names one."""
    missing = []
    for target in LINK.findall(page.read_text()):
        if re.match(r"[a-z]+:", target):
            continue
        path, _, anchor = target.partition("#")
        resolved = (page.parent / path).resolve() if path else page
        if not resolved.exists():
            missing.append(target)
        elif anchor and resolved.suffix == ".md" and anchor not in _anchors(resolved):
            missing.append(target)
    assert not missing, f"{page.name}: links that do not resolve: {missing}"


def _anchors(page: Path) -> set[str]:
    return _anchors_of(page.read_text())


def _anchors_of(text: str) -> set[str]:
    """GitHub's heading anchors: lower case, punctuation dropped, spaces to hyphens (code blocks hold no headings)."""
    headings = re.findall(r"^#+ (.+)$", re.sub(r"```.*?```", "", text, flags=re.S), flags=re.M)
    return {re.sub(r"[^\w\- ]", "", h.strip().lower()).replace(" ", "-") for h in headings}


def test_anchor_rule_matches_github():
    text = "# §5 Data contract: Episode\n```\n# not a heading\n```\n## Mini Table 2: the closed loop\n"
    assert _anchors_of(text) == {"5-data-contract-episode", "mini-table-2-the-closed-loop"}


UNITS = "geometry|metrics|flow|world|data|models|checkpoints|aids|train|eval|viz|studies|bench|exercises|solutions"


@pytest.mark.parametrize("page", ["README.md", "docs/design.md", "docs/results.md"])
def test_the_paths_a_page_names_exist(page):
    """Paths in backticks (`scripts/x.py`, `gem4d_lite/eval`, `models/vae.py` for gem4d_lite/models/vae.py) exist."""
    text = (ROOT / page).read_text()
    named = re.findall(r"`((?:gem4d_lite|scripts|docs|notebooks|tiny_data|results|tests)/[\w./-]*)`", text)
    named += [f"gem4d_lite/{name}" for name in re.findall(rf"`((?:{UNITS})/[\w/]+\.py)`", text)]
    named = [name for name in named if not re.search(r"NAME|NN_", name)]  # placeholders
    assert named
    assert [name for name in named if not (ROOT / name).exists()] == []


def test_the_readme_notebooks_exist():
    for notebook in re.findall(r"^\| `(\d\d\w*)` \|", _section(README.read_text(), "Notebooks"), flags=re.M):
        assert (ROOT / "notebooks" / f"{notebook}.py").exists(), notebook


@pytest.mark.slow
def test_the_readme_python_snippet_runs():
    snippets = re.findall(r"```python\n(.+?)\n```", README.read_text(), flags=re.S)
    assert snippets
    for snippet in snippets:
        result = subprocess.run([sys.executable, "-c", snippet], capture_output=True, text=True, cwd=ROOT)
        assert result.returncode == 0, result.stderr


_HELPS = """
import contextlib, io, json, runpy, sys
out = {}
for sub in sys.argv[1:]:
    buffer = io.StringIO()
    sys.argv = ["gem4d-lite"] + ([sub] if sub else []) + ["--help"]
    with contextlib.redirect_stdout(buffer), contextlib.suppress(SystemExit):
        runpy.run_module("gem4d_lite.cli", run_name="__main__", alter_sys=True)
    out[sub] = buffer.getvalue()
print(json.dumps(out))
"""


def _helps(*subcommands: str) -> dict[str, str]:
    """`gem4d-lite SUB --help` for each SUB ("" for the top level), in one process (the CLI's imports load once)."""
    import json

    result = subprocess.run([sys.executable, "-c", _HELPS, *subcommands], capture_output=True, text=True, check=True)
    return json.loads(result.stdout.splitlines()[-1])


@pytest.mark.slow
def test_every_command_the_readme_shows_exists_with_its_options():
    """Each `gem4d-lite SUB --opt ...` in the README: SUB is a command and each --opt one of its options; in a row
    of the *Commands* table, every --opt the row names belongs to one of the row's commands."""
    text = README.read_text()
    shown = re.findall(r"`gem4d-lite ([a-z][\w-]*)([^`]*)`", text)
    commands = sorted({sub for sub, _ in shown} | set(re.findall(r"/ `([a-z][\w-]*)", text)))
    helps = _helps("", *commands)
    assert [sub for sub in commands if not re.search(rf"\b{re.escape(sub)}\b", helps[""])] == []
    for sub in commands:
        assert f"usage: gem4d-lite {sub}" in " ".join(helps[sub].split()), f"gem4d-lite {sub} --help printed no usage"
    for sub, rest in shown:
        for option in re.findall(r"(--[a-z][\w-]*)", rest):
            assert option in helps[sub], f"gem4d-lite {sub} has no {option}"
    for row in re.findall(r"^\| `gem4d-lite .*$", _section(text, "Commands"), flags=re.M):
        subs = re.findall(r"`gem4d-lite ([a-z][\w-]*)", row) + re.findall(r"/ `([a-z][\w-]*)", row)
        for option in re.findall(r"`[^`]*?(--[a-z][\w-]*)", row) + re.findall(r"`(--[a-z][\w-]*)`", row):
            assert any(option in helps[sub] for sub in subs), f"{option} is an option of none of {subs}"
    for option in re.findall(r"`(--[a-z][\w-]*)`", _section(text, "What the demo writes")):
        assert option in helps["demo"], option


@pytest.mark.slow
def test_console_script_help_lists_the_commands():
    out = subprocess.run([sys.executable, "-m", "gem4d_lite.cli", "--help"], capture_output=True, text=True,
                         check=True).stdout
    for command in ("world", "dataset", "expert-stats", "demo"):
        assert command in out


def test_no_file_points_outside_the_repository():
    """The design is docs/design.md: nothing cites the brief outside the repository or its old name."""
    outside, old_name = "../" + "shared", "DESIGN" + ".md"
    found = []
    for folder, dirs, files in os.walk(ROOT):
        dirs[:] = [d for d in dirs if not d.startswith(".") and d not in ("cache", "build", "rebuild", "__pycache__")
                   and not d.endswith(".egg-info")]
        for name in files:
            if Path(name).suffix in (".py", ".md", ".toml", ".ipynb", ".cfg", ".txt", ".sh"):
                path = Path(folder) / name
                text = path.read_text(errors="replace")
                found += [f"{path.relative_to(ROOT)}: {word}" for word in (outside, old_name) if word in text]
    assert found == []


def test_design_citations_name_existing_sections():
    sections = set(re.findall(r"^## §(\d+) ", (ROOT / "docs" / "design.md").read_text(), flags=re.M))
    cited = set()
    for folder in ("gem4d_lite", "tests", "scripts", "notebooks"):
        for path in (ROOT / folder).rglob("*.py"):
            cited |= {(str(path.relative_to(ROOT)), n) for n in re.findall(r"design\.md §(\d+)", path.read_text())}
    assert cited, "no citation of docs/design.md found"
    assert [(path, n) for path, n in cited if n not in sections] == []


@pytest.mark.slow
def test_cli_reports_bad_input_without_a_traceback(tmp_path):
    result = subprocess.run([sys.executable, "-m", "gem4d_lite.cli", "world", "--width", "7", "--out",
                             str(tmp_path)], capture_output=True, text=True)
    assert result.returncode == 2
    assert "bad resolution" in result.stderr and "Traceback" not in result.stderr


@pytest.mark.slow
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


def _sync():
    from gem4d_lite import docs_sync

    return docs_sync


def test_the_result_tables_are_the_result_files():
    sync = _sync()
    results = (ROOT / "docs" / "results.md").read_text()
    names = {name for name, _ in sync.MARKER.findall(results)}
    assert {"results/table1.md", "results/table2.md", "results/table3.md", "results/checkpoints.md",
            "results/motion_by_part.md"} <= names
    for target in sync.TARGETS:
        text = (ROOT / target).read_text()
        assert sync.synced(text, ROOT) == text, f"{target} differs from results/: run python -m gem4d_lite.docs_sync"


def test_sync_replaces_only_what_is_between_markers(tmp_path):
    synced = _sync().synced
    (tmp_path / "results" / "sub").mkdir(parents=True)
    (tmp_path / "results" / "t.md").write_text("# T\n| a |\n|---|\n| 2 |\n")
    (tmp_path / "results" / "sub" / "u.md").write_text("x\n")
    text = ("intro\n<!-- results/t.md -->\n| a |\n|---|\n| 1 |\n<!-- /results/t.md -->\nafter\n"
            "<!-- results/sub/u.md -->\nold\n<!-- /results/sub/u.md -->\n")
    assert synced(text, tmp_path) == ("intro\n<!-- results/t.md -->\n### T\n| a |\n|---|\n| 2 |\n<!-- /results/t.md -->\n"
                                      "after\n<!-- results/sub/u.md -->\nx\n<!-- /results/sub/u.md -->\n")
    with pytest.raises(FileNotFoundError, match="results/v.md"):
        synced(text.replace("t.md", "v.md"), tmp_path)
