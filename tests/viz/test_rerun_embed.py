"""The rerun embedding: nothing is embedded headless, and the local server serves the recording with CORS."""

import urllib.request

from gem4d_lite.viz import rerun_embed


def test_headless_embeds_nothing(tmp_path, monkeypatch, capsys):
    path = tmp_path / "x.rrd"
    path.write_bytes(b"RRF2" + bytes(100))
    monkeypatch.setenv("GEM4D_LITE_HEADLESS", "1")
    assert rerun_embed.show_recording(path) is None
    assert "open it with: rerun" in capsys.readouterr().out


def test_server_serves_the_folder_with_cors(tmp_path):
    (tmp_path / "x.rrd").write_bytes(b"abc")
    port = rerun_embed.serve_folder(str(tmp_path))
    with urllib.request.urlopen(f"http://127.0.0.1:{port}/x.rrd", timeout=5) as response:
        assert response.read() == b"abc"
        assert response.headers["Access-Control-Allow-Origin"] == "*"


class FakeVisualizer:
    def static_html(self):
        return "<html>scene</html>"

    def render_static(self):
        raise AssertionError("headless runs must not embed the scene")


def test_show_scene_writes_the_page_and_embeds_nothing_headless(tmp_path, monkeypatch):
    monkeypatch.setenv("GEM4D_LITE_HEADLESS", "1")
    path = rerun_embed.show_scene(FakeVisualizer(), tmp_path / "s" / "scene.html")
    assert path.read_text() == "<html>scene</html>"
