"""The FVD-lite video encoder: labels, shapes, and that it learns to tell clips apart."""

import numpy as np
import pytest
import torch

from gem4d_lite.models.video_encoder import NUM_CLASSES, VideoEncoder, clip_labels

torch.set_num_threads(1)


def test_clip_labels_combine_task_and_the_first_named_color():
    labels = clip_labels(np.array(["reach_target", "slide_block_to_target", "put_block_in_bin"]),
                         np.array(["touch the blue target", "push the red block onto the green target",
                                   "drop the yellow block into the bin"]))
    assert labels.tolist() == [0 * 4 + 2, 2 * 4 + 0, 3 * 4 + 3]  # palette order red, green, blue, yellow
    assert NUM_CLASSES == 16
    with pytest.raises(ValueError, match="cannot label"):
        clip_labels(np.array(["reach_target"]), np.array(["touch the target"]))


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
