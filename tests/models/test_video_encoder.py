"""The FVD-lite video encoder: shapes, and that it learns to tell clips apart (its labels: tests/data/test_labels.py)."""

import pytest
import torch

from gem4d_lite.data.labels import NUM_CLASSES
from gem4d_lite.models.video_encoder import VideoEncoder

torch.set_num_threads(1)


def test_features_and_logits_have_the_documented_shapes():
    encoder = VideoEncoder(feature_dim=8)
    clips = torch.zeros(3, 9, 3, 64, 64)
    assert encoder.features(clips).shape == (3, 8)
    assert encoder(clips).shape == (3, NUM_CLASSES)
    with pytest.raises(ValueError, match="B, F, 3, H, W"):
        encoder.features(torch.zeros(3, 3, 64, 64))


def test_features_see_motion_not_only_appearance():
    """Two clips with the same frame 0 and different later frames get different features."""
    torch.manual_seed(0)
    encoder = VideoEncoder()
    first = torch.rand(1, 1, 3, 32, 32) * 2 - 1
    still = first.repeat(1, 5, 1, 1, 1)
    moving = torch.cat([first, torch.roll(first.repeat(1, 4, 1, 1, 1), 3, dims=-1)], 1)
    assert (encoder.features(still) - encoder.features(moving)).abs().max() > 1e-3


def test_a_few_steps_learn_two_separable_classes():
    torch.manual_seed(0)
    encoder = VideoEncoder(widths=(8, 16, 16), hidden=32, feature_dim=8, num_classes=2)
    bright = torch.full((8, 4, 3, 32, 32), 0.5)
    dark = torch.full((8, 4, 3, 32, 32), -0.5)
    clips, labels = torch.cat([bright, dark]), torch.tensor([0] * 8 + [1] * 8)
    optimizer = torch.optim.Adam(encoder.parameters(), 1e-2)
    for _ in range(30):
        loss = torch.nn.functional.cross_entropy(encoder(clips), labels)
        optimizer.zero_grad()
        loss.backward()
        optimizer.step()
    assert (encoder(clips).argmax(-1) == labels).all()
