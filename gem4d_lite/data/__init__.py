"""What the models read, built from the world's episodes: clip arrays, image tensors, instruction tokens, clip labels.

- :mod:`.clips`: a split as dense arrays in memory (:class:`Clips`, :func:`load_clips`, cached as ``clips.npz``);
- :mod:`.images`: uint8 (..., H, W, 3) frames <-> float (..., 3, H, W) tensors in [-1, 1];
- :mod:`.tokenizer`: the word tokenizer over a closed vocabulary (id 0 is padding, the null condition);
- :mod:`.vocabulary`: the toy world's instruction vocabulary and the tokenizer every world model uses;
- :mod:`.labels`: the (task, named color) class of a clip, what the FVD-lite feature extractor learns.

Layer: above ``world``, below ``models`` (docs/design.md, layers).
"""

from gem4d_lite.data.clips import Clips, clip_arrays, clips_from_episodes, load_clips, moving_mask
from gem4d_lite.data.images import to_model_images, to_uint8_images
from gem4d_lite.data.labels import NUM_CLASSES, clip_labels
from gem4d_lite.data.tokenizer import PAD, PAD_ID, WordTokenizer, words
from gem4d_lite.data.vocabulary import MAX_WORDS, world_tokenizer, world_vocabulary

__all__ = [
    "Clips",
    "clip_arrays",
    "clips_from_episodes",
    "load_clips",
    "moving_mask",
    "to_model_images",
    "to_uint8_images",
    "NUM_CLASSES",
    "clip_labels",
    "PAD",
    "PAD_ID",
    "WordTokenizer",
    "words",
    "MAX_WORDS",
    "world_tokenizer",
    "world_vocabulary",
]
