"""tiny_data: the manifest matches the files, the size budget holds, samples are reproducible."""

import json

import numpy as np

from gem4d_lite.paths import tiny_data_dir
from gem4d_lite.tiny_data import SAMPLE_EPISODES, SIZE_LIMIT_BYTES, check_manifest, sample_path
from gem4d_lite.world.episode import load_episode, make_episode


def test_manifest_lists_every_file_with_its_hash():
    assert check_manifest() == []


def test_tiny_data_stays_under_its_budget():
    manifest = json.loads((tiny_data_dir() / "MANIFEST.json").read_text())
    assert manifest["total_bytes"] == sum(e["bytes"] for e in manifest["files"]) < SIZE_LIMIT_BYTES


def test_shipped_sample_episode_is_regenerated_from_its_seed():
    task, seed = SAMPLE_EPISODES[1]
    shipped, fresh = load_episode(sample_path(task)), make_episode(task, seed)
    assert shipped.seed == seed and shipped.instruction == fresh.instruction
    # the IK's float64 math may round differently on another CPU (up to 8e-16 rad on an AMD EPYC host against the
    # host that wrote the samples); on one machine the same seed gives the same bits (tests/world/test_dataset.py)
    np.testing.assert_allclose(shipped.joints, fresh.joints, rtol=0, atol=1e-12)
    # embree may round differently on another CPU: allow a rare off-by-one intensity and float32 depth noise
    diff = np.abs(shipped.rgb.astype(int) - fresh.rgb)
    assert diff.max() <= 1 or (diff > 0).mean() < 1e-3
    assert np.abs(shipped.depth - fresh.depth).max() < 1e-4
