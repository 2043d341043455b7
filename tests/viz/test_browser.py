"""The static meshcat page really draws in a browser: headless chromium screenshots of the episode page show
the magenta gripper and the table-brown point cloud, which an empty meshcat page does not, and the gripper is
elsewhere on the last frame (animation played) than on frame 0 (paused page)."""

import shutil
import subprocess

import cv2
import numpy as np
import pytest

from gem4d_lite.viz import meshcat_scene
from gem4d_lite.viz.meshcat_scene import write_scene_html
from gem4d_lite.world.episode import WorldConfig, make_episode

pytestmark = [pytest.mark.browser, pytest.mark.xdist_group("browser")]  # one worker takes the screenshots once

CHROMIUM = shutil.which("chromium")
WIDTH, HEIGHT = 800, 600
TIMEOUT_S = 90


def chromium_command(page, png, profile) -> list[str]:
    """Headless screenshot flags of STACK.md (swiftshader WebGL; `--use-gl=swiftshader` gives a blank page)."""
    return [CHROMIUM, "--headless", "--no-sandbox", "--enable-unsafe-swiftshader", "--disable-gpu",
            "--disable-background-networking", "--disable-component-update", "--disable-sync", "--no-first-run",
            f"--user-data-dir={profile}", "--virtual-time-budget=5000", f"--window-size={WIDTH},{HEIGHT}",
            f"--screenshot={png}", page.resolve().as_uri()]


def magenta_mask(image: np.ndarray) -> np.ndarray:
    """Pixels of the gripper's magenta (0.85, 0.15, 0.75) under meshcat's lighting: red and blue high, green low."""
    r, g, b = (image[..., i].astype(int) for i in range(3))
    return (r > 110) & (b > 90) & (g < 0.6 * np.minimum(r, b))


def brown_mask(image: np.ndarray) -> np.ndarray:
    """Table-brown pixels (0.74, 0.58, 0.40): red > green > blue with clear steps (meshcat's background is blue)."""
    r, g, b = (image[..., i].astype(int) for i in range(3))
    return (r > 100) & (r > g + 15) & (g > b + 15)


@pytest.fixture(scope="module")
def screenshots(tmp_path_factory):
    if CHROMIUM is None:
        pytest.skip("headless chromium not found on PATH (apt-get install -y chromium) - browser rendering untested")
    tmp = tmp_path_factory.mktemp("browser")
    episode = make_episode("reach_target", 0, WorldConfig(num_frames=5))
    pages = {
        "last": write_scene_html(episode, tmp / "last.html", play=True),
        "first": write_scene_html(episode, tmp / "first.html", play=False),
        "empty": tmp / "empty.html",
    }
    pages["empty"].write_text(meshcat_scene.meshcat.Visualizer().static_html(), encoding="utf-8")
    procs = {name: subprocess.Popen(chromium_command(page, tmp / f"{name}.png", tmp / f"profile_{name}"),
                                    stdout=subprocess.PIPE, stderr=subprocess.STDOUT)
             for name, page in pages.items()}  # in parallel: each render is mostly waiting on virtual time
    images = {}
    for name, proc in procs.items():
        try:
            log, _ = proc.communicate(timeout=TIMEOUT_S)
        except subprocess.TimeoutExpired:
            proc.kill()
            pytest.fail(f"chromium did not finish the {name} screenshot in {TIMEOUT_S} s")
        image = cv2.imread(str(tmp / f"{name}.png"), cv2.IMREAD_COLOR)
        assert proc.returncode == 0 and image is not None, f"chromium failed on {name}: {log.decode()[-2000:]}"
        images[name] = image[..., ::-1]  # BGR -> RGB
    return images


@pytest.mark.slow
def test_screenshots_have_the_window_size(screenshots):
    for image in screenshots.values():
        assert image.shape == (HEIGHT, WIDTH, 3)


def test_empty_page_has_no_scene_colors(screenshots):
    """Control for the color tests below: meshcat's own background and grid are neither magenta nor brown."""
    assert magenta_mask(screenshots["empty"]).sum() == 0
    assert brown_mask(screenshots["empty"]).sum() < 50


@pytest.mark.parametrize("name", ["first", "last"])
def test_scene_is_drawn(screenshots, name):
    """Not blank: the gradient background alone has a large pixel std, so compare with the empty page instead."""
    image, empty = screenshots[name].astype(float), screenshots["empty"].astype(float)
    changed = np.abs(image - empty).max(-1) > 40
    assert changed.mean() > 0.05, f"only {changed.mean():.1%} of the pixels differ from an empty meshcat page"
    assert magenta_mask(screenshots[name]).sum() > 150, "no magenta gripper in the screenshot"
    assert brown_mask(screenshots[name]).sum() > 2000, "no table-brown point cloud in the screenshot"


def test_animation_moves_the_gripper(screenshots):
    centers = {name: np.argwhere(magenta_mask(screenshots[name])).mean(0) for name in ("first", "last")}
    shift = np.linalg.norm(centers["last"] - centers["first"])
    assert shift > 15, f"gripper moved only {shift:.1f} px between frame 0 and the last frame"
