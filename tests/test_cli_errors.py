"""Every bad command-line input: exit 2, exactly one line on stderr, no traceback, nothing left behind.

`CASES` is the list of bad inputs; docs/bad_inputs.md's "## Command line" section is generated from
it (`command_line_section()`) and a test compares. After changing a case, rewrite the section with
`python tests/test_cli_errors.py`.

Placeholders in argv and messages: {file} a plain file, {dir} an existing folder, {ro} a folder
that cannot be written, {new} a path that does not exist (and must still not exist afterwards),
{episode} a valid tiny episode and {bad_crc}, {no_object_names}, {truncated}, {text}, {nan_k},
{bad_shapes} broken copies of it. The doc shows them as <file>, <episode>, ...
"""

from __future__ import annotations

import json
import math
import os
import re
import sys
import textwrap
import zipfile
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from gem4d_lite import cli
from gem4d_lite.viz.aids_meshcat import ROOT as AIDS_ROOT
from gem4d_lite.viz.meshcat_scene import shared_visualizer
from gem4d_lite.world.episode import WorldConfig, load_episode, make_episode, save_episode

ROOT = Path(__file__).resolve().parents[1]
DOC = ROOT / "docs" / "bad_inputs.md"
TINY = ["--width", "32", "--height", "32", "--frames", "5", "--tracks", "32"]
E = "gem4d-lite: error: "

# (what is wrong, argv, the one line printed)
CASES: list[tuple[str, list[str], str]] = [
    ("world: --out is an existing file", ["world", "--out", "{file}", *TINY],
     E + "argument --out: {file} exists and is not a directory"),
    ("world: --out lies under a file", ["world", "--out", "{file}/sub", *TINY],
     E + "argument --out: cannot create {file}/sub: {file} is not a directory"),
    ("world: --out in a read-only folder", ["world", "--out", "{ro}/out", *TINY],
     E + "argument --out: {ro} is not writable"),
    ("world: --width 1024 --height 1024 (a ~300 MB scene.html)",
     ["world", "--out", "{new}", "--width", "1024", "--height", "1024"],
     E + "outputs over 50 MB expected (episode.rrd about 151 MB, scene.html about 303 MB); pass --allow-large "
         "to write them, or lower --width/--height/--frames/--tracks"),
    ("world: --width below 16", ["world", "--out", "{new}", "--width", "7"],
     E + "argument --width: bad resolution: must be an integer in [16, 1024], got 7"),
    ("world: --frames 1", ["world", "--out", "{new}", "--frames", "1"],
     E + "argument --frames: must be an integer in [2, 256], got 1"),
    ("world: --tracks 0", ["world", "--out", "{new}", "--tracks", "0"],
     E + "argument --tracks: must be an integer in [1, 65536], got 0"),
    ("world: negative --seed", ["world", "--out", "{new}", "--seed", "-1"],
     E + "argument --seed: must be an integer in [0, 9223372036854775807], got -1"),
    ("world: --seed not a number", ["world", "--out", "{new}", "--seed", "x"],
     E + "argument --seed: invalid int value: 'x' (see `gem4d-lite world --help`)"),
    ("dataset: --count 0", ["dataset", "--out", "{new}", "--count", "0"],
     E + "argument --count: must be an integer in [1, 1000000], got 0"),
    ("dataset: --workers 0", ["dataset", "--out", "{new}", "--workers", "0"],
     E + "argument --workers: must be an integer in [1, 256], got 0"),
    ("dataset: --out is an existing file", ["dataset", "--out", "{file}"],
     E + "argument --out: {file} exists and is not a directory"),
    ("expert-stats: --seeds 0", ["expert-stats", "--seeds", "0"],
     E + "argument --seeds: must be an integer in [1, 1000000], got 0"),
    ("expert-stats: --json is a folder", ["expert-stats", "--seeds", "1", "--json", "{dir}"],
     E + "argument --json: {dir} is a directory, expected a file name"),
    ("aids: --episode does not exist", ["aids", "--episode", "{new}", "--out", "{new}"],
     E + "argument --episode: {new} does not exist"),
    ("aids: --episode with a bad CRC", ["aids", "--episode", "{bad_crc}", "--out", "{new}"],
     E + "argument --episode: {bad_crc}: not a readable gem4d_lite episode (BadZipFile: Bad CRC-32 for file "
         "'rgb.npy')"),
    ("aids: --episode truncated", ["aids", "--episode", "{truncated}", "--out", "{new}"],
     E + "argument --episode: {truncated}: not a gem4d_lite episode (not an .npz archive, or a truncated one)"),
    ("aids: --episode is a text file", ["aids", "--episode", "{text}", "--out", "{new}"],
     E + "argument --episode: {text}: not a gem4d_lite episode (not an .npz archive, or a truncated one)"),
    ("aids: --episode header lacks object_names", ["aids", "--episode", "{no_object_names}", "--out", "{new}"],
     E + "argument --episode: {no_object_names}: malformed episode: header lacks ['object_names']"),
    ("aids: --episode arrays of the wrong shape", ["aids", "--episode", "{bad_shapes}", "--out", "{new}"],
     E + "argument --episode: {bad_shapes}: malformed episode: shapes disagree: depth (5, 31, 32) (expected "
         "(5, 32, 32))"),
    ("aids: --episode with NaN in K", ["aids", "--episode", "{nan_k}", "--out", "{new}"],
     E + "argument --episode: {nan_k}: the intrinsics K are not finite (1 of 9 entries are NaN or inf)"),
    ("aids: --strength nan", ["aids", "--episode", "{episode}", "--out", "{new}", "--fault", "blur",
                              "--strength", "nan"],
     E + "argument --strength: must be a finite number, got nan"),
    ("aids: negative --strength", ["aids", "--episode", "{episode}", "--out", "{new}", "--fault", "blur",
                                   "--strength", "-1"],
     E + "argument --strength: must lie in [0.0, 10.0], got -1.0"),
    ("aids: unknown --fault", ["aids", "--episode", "{episode}", "--out", "{new}", "--fault", "smudge"],
     E + "argument --fault: unknown fault 'smudge'; choose one of none, blur, noise, drop, duplicate, collapse, "
         "occlusion"),
    ("aids: --out is an existing file", ["aids", "--episode", "{episode}", "--out", "{file}"],
     E + "argument --out: {file} exists and is not a directory"),
    ("aids-eval: --episodes 0", ["aids-eval", "--episodes", "0", "--out", "{new}"],
     E + "argument --episodes: must be an integer in [1, 999000], got 0"),
    ("aids-eval: more --fault-episodes than --episodes",
     ["aids-eval", "--episodes", "2", "--fault-episodes", "3", "--out", "{new}"],
     E + "argument --fault-episodes: must be an integer in [0, 2], got 3"),
    ("demo: --seed that leaves the test split (a training episode)", ["demo", "--seed", "-2900000", "--out", "{new}"],
     E + "argument --seed: must be in [0, 99999] (the demo's held-out episodes are test seeds 2900000..2999999), "
         "got -2900000"),
    ("demo: --seed past the end of the test split", ["demo", "--seed", "100000", "--out", "{new}"],
     E + "argument --seed: must be in [0, 99999] (the demo's held-out episodes are test seeds 2900000..2999999), "
         "got 100000"),
    ("demo: --out is an existing file (refused before any model is loaded)", ["demo", "--out", "{file}"],
     E + "argument --out: {file} exists and is not a directory"),
    ("demo: --variant that was not shipped", ["demo", "--variant", "huge", "--out", "{new}"],
     E + "argument --variant/--model-seed: no shipped world model world_huge_s0 (shipped: dep seeds 0; dynamic "
         "seeds 0, 1, 2; gf seeds 0; none seeds 0, 1, 2; none_eqc seeds 0; repa seeds 0; static seeds 0; "
         "tesseract seeds 0)"),
    ("demo: --model-seed that was not shipped", ["demo", "--model-seed", "7", "--out", "{new}"],
     E + "argument --variant/--model-seed: no shipped world model world_dynamic_s7 (shipped: dep seeds 0; dynamic "
         "seeds 0, 1, 2; gf seeds 0; none seeds 0, 1, 2; none_eqc seeds 0; repa seeds 0; static seeds 0; "
         "tesseract seeds 0)"),
    ("demo: negative --noise-seed", ["demo", "--noise-seed", "-1", "--out", "{new}"],
     E + "argument --noise-seed: must be an integer in [0, 4294967295], got -1"),
    ("eval: --k 0", ["eval", "--k", "0", "--cache", "{new}", "--out", "{new}"],
     E + "argument --k: must be an integer >= 1, got 0"),
    ("eval: --checkpoints is not a folder", ["eval", "--checkpoints", "{new}", "--cache", "{new}", "--out", "{new}"],
     E + "argument --checkpoints: {new} is not a directory"),
    ("eval: --out is an existing file", ["eval", "--table", "2", "--cache", "{new}", "--out", "{file}"],
     E + "argument --out: {file} exists and is not a directory"),
    ("investigate: --steps 0", ["investigate", "--steps", "0", "--cache", "{new}", "--out", "{new}"],
     E + "argument --steps: must be an integer >= 1, got 0"),
    ("train: --mask-ratio above 1", ["train", "world-model", "--mask-ratio", "1.5", "--cache", "{new}", "--out",
                                     "{new}"],
     E + "argument --mask-ratio: must lie in [0.0, 1.0], got 1.5"),
    ("train: --alpha nan", ["train", "world-model", "--alpha", "nan", "--cache", "{new}", "--out", "{new}"],
     E + "argument --alpha: must be a finite number, got nan"),
    ("train: --out under a file", ["train", "vae", "--cache", "{new}", "--out", "{file}/ckpt"],
     E + "argument --out: cannot create {file}/ckpt: {file} is not a directory"),
    ("rebuild: an unknown recipe name", ["rebuild", "no-such-recipe", "--cache", "{new}", "--folder", "{new}"],
     E + "argument name: unknown rebuild 'no-such-recipe'; known: instruction-tokens-3x, "
         "instruction-tokens-8x-4x-data"),
    ("rebuild: --only names no world model of the plan", ["rebuild", "instruction-tokens-3x", "--only", "vae",
                                                          "--cache", "{new}", "--folder", "{new}"],
     E + "argument --only: not world models of the plan: vae; the plan's: world_none_s0, world_dynamic_s0, "
         "world_none_s1, world_dynamic_s1, world_none_s2, world_dynamic_s2, world_repa_s0, world_dep_s0, "
         "world_static_s0, world_gf_s0, world_tesseract_s0, world_none_eqc_s0"),
    ("rebuild: --folder under a file", ["rebuild", "instruction-tokens-3x", "--cache", "{new}", "--folder",
                                        "{file}/r"],
     E + "argument --folder: cannot create {file}/r: {file} is not a directory"),
    ("levers: --pair with no levers result", ["levers", "--pair", "a, w 1", "b, w 1", "--out", "{new}"],
     E + "argument --pair (the levers result under OUT): {new}/levers.json does not exist"),
    ("levers: --heldout-loss of a run without snapshots", ["levers", "--heldout-loss", "no-such-run", "--cache",
                                                             "{new}", "--out", "{new}"],
     E + "argument --heldout-loss: no snapshots under {new}/runs for ['no-such-run'] (a lever title or a run folder "
         "name)"),
    ("levers: --swap-instruction of a model with no checkpoint",
     ["levers", "--swap-instruction", "no-such-model", "--checkpoints", "{new}", "--cache", "{new}", "--out", "{new}"],
     E + "argument --swap-instruction: no checkpoint for ['no-such-model'] (a trained lever's title, or a checkpoint "
         "name under {new})"),
    ("eval: --guidance nan", ["eval", "--guidance", "nan", "--cache", "{new}", "--out", "{new}"],
     E + "argument --guidance: must be a finite number, got nan"),
    ("demo: --guidance below 0", ["demo", "--guidance", "-1", "--out", "{new}"],
     E + "argument --guidance: must lie in >= 0.0, got -1.0"),
    ("eval: --split val with --table 1", ["eval", "--table", "1", "--split", "val", "--cache", "{new}",
                                          "--out", "{new}"],
     E + "argument --split: only --table 2 has a validation version (--motion and --learning-curves grade "
         "validation clips already)"),
    ("eval: --guidance-sweep with --guidance", ["eval", "--guidance-sweep", "1", "2", "--guidance", "2", "--cache",
                                                "{new}", "--out", "{new}"],
     E + "argument --guidance: not with --guidance-sweep, which sets the scale of each pass"),
    ("eval: --pair-sweeps of a missing file", ["eval", "--pair-sweeps", "{new}/a.json", "{new}/b.json"],
     E + "argument --pair-sweeps: {new}/a.json is not a file"),
    ("eval: --guidance-sweep nan", ["eval", "--guidance-sweep", "1", "nan", "--cache", "{new}", "--out", "{new}"],
     E + "argument --guidance-sweep: must be a finite number, got nan"),
    ("results-status: --results is not a folder", ["results-status", "--results", "{new}"],
     E + "argument --results: {new} is not a directory"),
    ("eval: --learning-curves of a run without snapshots", ["eval", "--learning-curves", "--runs", "world_x_s0",
                                                            "--cache", "{new}", "--out", "{new}"],
     E + "argument --runs: no snapshots at multiples of 1000 steps in {new}/runs/world_x_s0/snapshots (written by "
         "the training runs; a run trained elsewhere can be linked there)"),
    ("regrade: --results is not a folder", ["regrade", "--dry-run", "--results", "{new}"],
     E + "argument --results: {new} is not a directory"),
    ("bench: --out is a folder", ["bench", "--out", "{dir}"],
     E + "argument --out: {dir} is a directory, expected a file name"),
]

PLACEHOLDERS = ("file", "dir", "ro", "new", "episode", "bad_crc", "no_object_names", "truncated", "text", "nan_k",
                "bad_shapes")


def _display(text: str) -> str:
    return text.format(**{name: f"<{name}>" for name in PLACEHOLDERS})


def _code(text: str) -> str:
    """`text` as a markdown code span inside a table cell (double backticks when it holds one)."""
    text = text.replace("|", "\\|")
    return f"`` {text} ``" if "`" in text else f"`{text}`"


def command_line_section() -> str:
    """The "## Command line" section of docs/bad_inputs.md, generated from CASES."""
    rows = ["| bad input | command | what is printed (stderr, exit status 2) |", "|---|---|---|"]
    for what, argv, message in CASES:
        command = "gem4d-lite " + " ".join(_display(a) for a in argv)
        rows.append(f"| {what} | {_code(command)} | {_code(_display(message))} |")
    intro = ("Every command checks its arguments, its input files and its output folder before it does any "
             "work, cheap checks first. A bad one is exactly one line on stderr and exit status 2, with no "
             "traceback; the output folder is not created (an --out folder a command created itself is removed "
             "again if the command fails later, and files are written under temporary names and moved into "
             "place at the end, so nothing half-written is left). Any other OSError, damaged archive "
             "(zipfile.BadZipFile, zlib.error) or ValueError is caught in `main()` and printed the same way "
             "(`GEM4D_LITE_TRACEBACK=1` shows the traceback instead). Outputs expected over 50 MB are refused "
             "unless `--allow-large` is given (then a warning is printed and they are written). Placeholders: "
             "`<file>` a plain file, `<dir>` a folder, `<ro>` a read-only folder, `<new>` a path that does not "
             "exist, `<episode>` an episode file and the others damaged copies of it.")
    return "## Command line\n\n" + textwrap.fill(intro, 110) + "\n\n" + "\n".join(rows) + "\n"


def _section(text: str, heading: str) -> str:
    """The section that starts at `heading` and runs to the next "## " heading (or the end), without the
    blank lines around it."""
    start = text.index(heading + "\n")
    following = text.find("\n## ", start + len(heading))
    return (text[start:] if following < 0 else text[start:following]).strip("\n") + "\n"


@pytest.fixture(scope="module")
def tiny_episode():
    return make_episode("pick_up_block", 0, WorldConfig(width=32, height=32, num_frames=5, num_tracks=32))


def _stored_copy_with_bad_crc(src: Path, dst: Path) -> None:
    """A copy of the .npz with stored (uncompressed) members and one byte of rgb.npy flipped: a CRC error."""
    with zipfile.ZipFile(src) as zin, zipfile.ZipFile(dst, "w", zipfile.ZIP_STORED) as zout:
        for item in zin.infolist():
            zout.writestr(item.filename, zin.read(item.filename))
    data = bytearray(dst.read_bytes())
    with zipfile.ZipFile(dst) as z:
        info = z.getinfo("rgb.npy")
    data[info.header_offset + 30 + len(info.filename) + len(info.extra) + info.compress_size // 2] ^= 0xFF
    dst.write_bytes(bytes(data))


def _resaved(dst: Path, **changes) -> None:
    """A copy of episode.npz (beside dst) with arrays replaced and header keys dropped (drop_header=[...])."""
    arrays = dict(np.load(dst.parent / "episode.npz"))
    header = json.loads(str(arrays["header"]))
    for key in changes.pop("drop_header", []):
        del header[key]
    arrays.update(changes)
    arrays["header"] = np.array(json.dumps(header))
    np.savez_compressed(dst, **arrays)


@pytest.fixture
def inputs(tmp_path, tiny_episode, monkeypatch):
    """The files and folders the placeholders name (see the module docstring)."""
    paths = {name: tmp_path / name for name in PLACEHOLDERS}
    paths["file"] = tmp_path / "a_file.txt"
    paths["file"].write_text("not a folder")
    paths["dir"].mkdir()
    paths["ro"].mkdir()
    paths["ro"].chmod(0o555)
    real_access = os.access

    def access(path, mode, *args, **kwargs):  # root ignores the mode bits: make the folder read-only for root too
        if Path(path) == paths["ro"] and mode & os.W_OK:
            return False
        return real_access(path, mode, *args, **kwargs)

    monkeypatch.setattr(os, "access", access)
    ep = tiny_episode
    save_episode(ep, tmp_path / "episode.npz")
    paths["episode"] = tmp_path / "episode.npz"
    for name in ("bad_crc", "no_object_names", "truncated", "text", "nan_k", "bad_shapes"):
        paths[name] = tmp_path / f"{name}.npz"
    _stored_copy_with_bad_crc(paths["episode"], paths["bad_crc"])
    _resaved(paths["no_object_names"], drop_header=["object_names"])
    paths["truncated"].write_bytes(paths["episode"].read_bytes()[:9000])
    paths["text"].write_text("hello\n")
    K = ep.K.copy()
    K[0, 0] = np.nan
    _resaved(paths["nan_k"], K=K)
    _resaved(paths["bad_shapes"], depth=ep.depth[:, :-1])
    yield {k: str(v) for k, v in paths.items()}
    paths["ro"].chmod(0o755)


def _tree(root: Path) -> dict[str, int]:
    return {str(p.relative_to(root)): p.stat().st_size for p in sorted(root.rglob("*")) if p.is_file()}


def _one_error_line(capsys) -> str:
    captured = capsys.readouterr()
    lines = captured.err.splitlines()
    assert "Traceback" not in captured.err
    assert len(lines) == 1, captured.err
    return lines[0]


@pytest.mark.parametrize("what, argv, message", CASES, ids=[c[0] for c in CASES])
def test_bad_input_is_one_line_exit_2_and_leaves_nothing(what, argv, message, inputs, tmp_path, capsys):
    before = _tree(tmp_path)
    code = cli.main([a.format(**inputs) for a in argv])
    line = _one_error_line(capsys)
    assert code == 2
    assert line == message.format(**inputs)
    assert _tree(tmp_path) == before  # no output folder, no partial file
    assert not Path(inputs["new"]).exists()


def test_the_doc_has_a_row_for_every_case():
    doc = DOC.read_text()
    assert doc.startswith("# Bad inputs and what happens\n")
    assert _section(doc, "## Command line") == command_line_section(), (
        "docs/bad_inputs.md is out of date: run python tests/test_cli_errors.py")


def test_the_section_ends_where_another_engineer_s_section_begins():
    text = "# Bad inputs and what happens\n\n" + command_line_section() + "\n## Checkpoints\n\n| a | b |\n"
    assert _section(text, "## Command line") == command_line_section()
    assert _section(text, "## Checkpoints") == "## Checkpoints\n\n| a | b |\n"


# ------------------------------------------------------------------------------ failures after validation


def test_a_failure_after_validation_removes_the_out_folder_it_created(inputs, tmp_path, capsys, monkeypatch):
    import gem4d_lite.viz.meshcat_scene as meshcat_scene

    def broken(episode, path, *args, **kwargs):
        Path(path).write_text("half a page")
        raise PermissionError(13, "Permission denied", str(path))

    monkeypatch.setattr(meshcat_scene, "write_scene_html", broken)
    out = tmp_path / "made" / "here"
    before = _tree(tmp_path)
    assert cli.main(["world", "--out", str(out), *TINY]) == 2
    line = _one_error_line(capsys)
    assert line.startswith(E) and line.endswith(": Permission denied") and ".scene.partial-" in line
    assert not (tmp_path / "made").exists()
    assert _tree(tmp_path) == before


def test_a_failure_in_an_existing_out_folder_keeps_its_files_and_adds_none(inputs, tmp_path, capsys, monkeypatch):
    import gem4d_lite.viz.meshcat_scene as meshcat_scene

    out = Path(inputs["dir"])
    (out / "episode.npz").write_text("an older output")
    monkeypatch.setattr(meshcat_scene, "write_scene_html", lambda *a, **k: (_ for _ in ()).throw(OSError("disk full")))
    assert cli.main(["world", "--out", str(out), *TINY]) == 2
    assert _one_error_line(capsys) == E + "disk full"
    assert sorted(p.name for p in out.iterdir()) == ["episode.npz"]
    assert (out / "episode.npz").read_text() == "an older output"


@pytest.mark.parametrize("error, printed", [
    (zipfile.BadZipFile("File is not a zip file"), "damaged file (BadZipFile: File is not a zip file)"),
    (__import__("zlib").error("Error -3 while decompressing data"),
     "damaged file (zlib.error: Error -3 while decompressing data)"),
    (FileNotFoundError(2, "No such file or directory", "/nowhere/x.npz"), "/nowhere/x.npz: No such file or directory"),
    (ValueError("a message\nover two lines"), "a message over two lines"),
])
def test_main_turns_any_late_os_or_archive_error_into_one_line(error, printed, inputs, capsys, monkeypatch):
    import gem4d_lite.world.episode as episode_module

    def boom(*args, **kwargs):
        raise error

    monkeypatch.setattr(episode_module, "make_episode", boom)
    assert cli.main(["world", "--out", inputs["new"], *TINY]) == 2
    assert _one_error_line(capsys) == E + printed
    assert not Path(inputs["new"]).exists()


def test_large_outputs_are_written_with_allow_large_after_a_warning(capsys, monkeypatch):
    monkeypatch.setattr(cli.checks, "LARGE_OUTPUT_BYTES", 1_000)
    cli.check_sizes({"scene.html": 5_000_000}, allow_large=True)
    assert capsys.readouterr().err == "gem4d-lite: warning: writing large outputs (scene.html about 5 MB)\n"
    with pytest.raises(cli.CLIError, match="pass --allow-large"):
        cli.check_sizes({"scene.html": 5_000_000}, allow_large=False)


# ------------------------------------------------------------------------------ outputs that work


def test_world_writes_exactly_its_files_within_the_size_estimates(tmp_path, capsys):
    # scene.html holds the process's shared meshcat visualizer: drop what an `aids` run in this process drew there
    shared_visualizer()[AIDS_ROOT].delete()
    out = tmp_path / "w"
    assert cli.main(["world", "--out", str(out), *TINY]) == 0
    written = _tree(out)
    assert sorted(written) == ["episode.npz", "episode.rrd", "scene.html"]  # no .partial files
    for name, estimate in cli.world_output_bytes(32, 32, 5, 32).items():
        assert written[name] <= estimate <= 3 * written[name], name
    assert load_episode(out / "episode.npz").rgb.shape == (5, 32, 32, 3)


def _strict_json(text: str):
    def refuse(constant):
        raise AssertionError(f"not JSON: {constant}")

    return json.loads(text, parse_constant=refuse)


def test_aids_report_holds_no_nan_when_the_depth_hides_the_block(inputs, tiny_episode, tmp_path, capsys):
    ep = tiny_episode
    depth = ep.depth.copy()
    depth[ep.instance == ep.instance_names.index(ep.task_objects["block"])] = np.nan
    path = tmp_path / "nan_depth.npz"
    save_episode(replace(ep, depth=depth), path)
    out = tmp_path / "a"
    assert cli.main(["aids", "--episode", str(path), "--out", str(out)]) == 1  # AIDS failed, outputs written
    printed = capsys.readouterr().out
    assert "depth is non-finite over the" in printed and "in view" not in printed
    report = _strict_json((out / "report.json").read_text())
    assert report["status"] == "failed" and report["translation_error_m"] == [None] * 5
    assert report["reason"].startswith("depth is non-finite over the")
    assert sorted(_tree(out)) == ["aids.html", "aids.rrd", "report.json", "trajectory.npz"]


# ------------------------------------------------------------------------------ JSON without NaN


def test_json_text_writes_null_with_a_reason_for_every_non_finite_number():
    summary = {"median_ee_translation_error_m": float("nan"), "psnr_db": np.float64(np.inf), "ok": np.bool_(True),
               "errors": [0.1, float("nan"), None], "nested": {"kappa": np.array([0.5, -np.inf])}, "n": np.int64(3)}
    text = cli.json_text(summary, reasons={"median_ee_translation_error_m": "no EE pose recovered"})
    back = _strict_json(text)
    assert back == {"median_ee_translation_error_m": None,
                    "median_ee_translation_error_m_null_reason": "no EE pose recovered",
                    "psnr_db": None, "psnr_db_null_reason": "was inf", "ok": True,
                    "errors": [0.1, None, None], "errors_null_reason": "entries [1] were NaN or infinite",
                    "nested": {"kappa": [0.5, None], "kappa_null_reason": "entries [1] were NaN or infinite"},
                    "n": 3}
    assert not re.search(r"[\[,:]\s*-?(NaN|Infinity)\b", text)  # no bare NaN / Infinity token


def test_write_json_replaces_the_file_whole(tmp_path):
    path = tmp_path / "stats.json"
    path.write_text("old")
    cli.write_json(path, {"rate": math.nan})
    assert _strict_json(path.read_text()) == {"rate": None, "rate_null_reason": "was NaN"}
    assert sorted(p.name for p in tmp_path.iterdir()) == ["stats.json"]


def test_the_json_writers_of_cli_use_json_text():
    source = "".join(path.read_text() for path in sorted((ROOT / "gem4d_lite" / "cli").glob("*.py")))
    assert re.findall(r"json\.dumps\(", source) == ["json.dumps("]  # the one in json_text, with allow_nan=False
    assert "allow_nan=False" in source


def rewrite_doc(path: Path = DOC) -> None:
    """Replace the "## Command line" section of `path` by `command_line_section()`; other sections stay."""
    text = path.read_text() if path.exists() else "# Bad inputs and what happens\n\n## Command line\n"
    old = _section(text, "## Command line").rstrip("\n")
    path.write_text(text.replace(old, command_line_section().rstrip("\n"), 1))


def test_rewrite_doc_keeps_the_other_sections(tmp_path):
    doc = tmp_path / "bad_inputs.md"
    doc.write_text("# Bad inputs and what happens\n\nintro\n\n## Command line\n\nold table\n\n## Checkpoints\n\nrows\n")
    rewrite_doc(doc)
    text = doc.read_text()
    assert text.startswith("# Bad inputs and what happens\n\nintro\n\n## Command line\n")
    assert text.endswith("\n\n## Checkpoints\n\nrows\n") and "old table" not in text
    assert _section(text, "## Command line") == command_line_section()


if __name__ == "__main__":  # python tests/test_cli_errors.py: rewrite the doc's "## Command line" section
    rewrite_doc()
    print(f"wrote {DOC}", file=sys.stderr)
