"""Pinned rendering: depth, instance ids, RGB and tracks of two episodes stay what they were.

The fixture `render_pinned.npz` (written by ``python tests/world/test_render_pinned.py --write``
before the renderer was optimized) holds, per episode, SHA-256 digests of the
full arrays plus frames 0, 4 and 8 in full (depth every second row and column). On the host
that wrote it (same CPU model and SIMD level, numpy and embreex versions) everything must match bit for bit;
on another host within the tolerances of tests/test_tiny_data.py: a rare off-by-one RGB
intensity, float32 depth noise below 1e-4 m, and as rare a flipped id or visibility.
"""

from __future__ import annotations

import hashlib
import importlib.metadata
import json
import platform
import sys
from pathlib import Path

import numpy as np
import pytest

from gem4d_lite.bench.host import cpu_model, simd_level
from gem4d_lite.world.episode import Episode, make_episode

FIXTURE = Path(__file__).with_name("render_pinned.npz")
EPISODES = (("pick_up_block", 0), ("put_block_in_bin", 1))  # a carried block; a carried block and a bin
FRAMES = [0, 4, 8]
DIGESTED = ("rgb", "depth", "instance", "tracks", "visible", "track_points")


def host_fingerprint() -> dict:
    """What decides float rounding here: CPU model and SIMD level, architecture, numpy and embreex versions.

    The model name alone is not enough: "AMD EPYC" names both AVX2-only and AVX-512 hosts, whose depths
    differ in the last float32 bit.
    """
    return {"cpu": cpu_model(), "simd": simd_level(), "machine": platform.machine(), "numpy": np.__version__,
            "embreex": importlib.metadata.version("embreex")}


def digest(array: np.ndarray) -> str:
    """SHA-256 of an array's dtype, shape and bytes."""
    a = np.ascontiguousarray(array)
    return hashlib.sha256(f"{a.dtype.str}{a.shape}".encode() + a.tobytes()).hexdigest()


def pinned_arrays(episode: Episode) -> dict[str, np.ndarray]:
    """The pinned excerpt of an episode: frames FRAMES, depth subsampled 2x."""
    return {"rgb": episode.rgb[FRAMES], "instance": episode.instance[FRAMES],
            "depth": episode.depth[FRAMES, ::2, ::2], "tracks": episode.tracks[FRAMES],
            "visible": episode.visible[FRAMES]}


def write_fixture() -> None:
    arrays, digests = {}, {}
    for task, seed in EPISODES:
        episode = make_episode(task, seed)
        key = f"{task}/{seed}"
        digests[key] = {name: digest(getattr(episode, name)) for name in DIGESTED}
        arrays.update({f"{key}/{name}": value for name, value in pinned_arrays(episode).items()})
    arrays["header"] = np.array(json.dumps({"host": host_fingerprint(), "digests": digests}))
    np.savez_compressed(FIXTURE, **arrays)


@pytest.fixture(scope="module")
def pinned():
    data = np.load(FIXTURE, allow_pickle=False)
    return json.loads(str(data["header"])), data


@pytest.fixture(scope="module", params=EPISODES, ids=lambda e: f"{e[0]}-{e[1]}")
def fresh(request):
    task, seed = request.param
    return f"{task}/{seed}", make_episode(task, seed)


def test_fixture_is_small():
    assert FIXTURE.stat().st_size < 100_000


def test_pinned_frames_match_within_the_cross_host_tolerances(pinned, fresh):
    _, data = pinned
    key, episode = fresh
    now = pinned_arrays(episode)
    rgb = np.abs(data[f"{key}/rgb"].astype(int) - now["rgb"])
    assert rgb.max() <= 1 or (rgb > 0).mean() < 1e-3
    assert np.abs(data[f"{key}/depth"] - now["depth"]).max() < 1e-4
    assert (data[f"{key}/instance"] != now["instance"]).mean() < 1e-3
    assert np.abs(data[f"{key}/tracks"] - now["tracks"]).max() < 1e-3  # pixels; float64 pose math, float32 stored
    assert (data[f"{key}/visible"] != now["visible"]).mean() < 1e-2  # a point exactly at the depth tolerance


def test_on_the_recording_host_every_bit_is_pinned(pinned, fresh):
    header, data = pinned
    if header["host"] != host_fingerprint():
        pytest.skip(f"fixture written on {header['host']}, this is {host_fingerprint()}")
    key, episode = fresh
    for name, value in pinned_arrays(episode).items():
        assert np.array_equal(data[f"{key}/{name}"], value), name
    assert {name: digest(getattr(episode, name)) for name in DIGESTED} == header["digests"][key]


if __name__ == "__main__":
    if "--write" in sys.argv:
        write_fixture()
        print(f"wrote {FIXTURE} ({FIXTURE.stat().st_size} bytes)")
