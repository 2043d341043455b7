"""WordTokenizer and the world vocabulary: coverage of every instruction, errors, padding, word order."""

from __future__ import annotations

import itertools

import pytest
import torch

from gem4d_lite.data.tokenizer import PAD, WordTokenizer, words
from gem4d_lite.data.vocabulary import MAX_WORDS, world_tokenizer, world_vocabulary
from gem4d_lite.models.video_dit import VideoDiT
from gem4d_lite.world.assets import PALETTE
from gem4d_lite.world.tasks import TEMPLATES

torch.set_num_threads(1)


def _all_instructions() -> list[str]:
    """Every instruction the world's templates can produce with every palette color."""
    out = []
    for templates in TEMPLATES.values():
        for template in templates:
            for color, target_color in itertools.product(PALETTE, PALETTE):
                out.append(template.format(color=color, target_color=target_color))
    return sorted(set(out))


def test_words_lowercases_and_drops_punctuation():
    assert words("Pick up the RED block.") == ["pick", "up", "the", "red", "block"]
    assert words("  slide,the  blue_block!") == ["slide", "the", "blue_block"]
    assert words("") == []


def test_world_vocabulary_covers_every_instruction_exactly():
    vocabulary = world_vocabulary()
    assert vocabulary == sorted(set(vocabulary))  # sorted, no repeats
    assert set(PALETTE) <= set(vocabulary)
    instructions = _all_instructions()
    assert len(instructions) > 40
    used = {w for text in instructions for w in words(text)}
    assert used == set(vocabulary)  # every instruction is covered, and no word is unused
    tokenizer = world_tokenizer()
    ids = tokenizer.encode(instructions)
    assert ids.shape == (len(instructions), MAX_WORDS) and ids.dtype == torch.long
    for text, row in zip(instructions, ids):
        n = len(words(text))
        assert [tokenizer.vocabulary[i] for i in row[:n].tolist()] == words(text)
        assert (row[:n] > 0).all() and (row[n:] == 0).all()
    assert int(ids.max()) < len(tokenizer) == len(vocabulary) + 1


def test_every_template_instruction_is_distinct_as_ids():
    tokenizer = world_tokenizer()
    instructions = _all_instructions()
    ids = tokenizer.encode(instructions)
    assert len({tuple(row) for row in ids.tolist()}) == len(instructions)


def test_padding_is_id_zero_and_ids_follow_the_vocabulary_order():
    tokenizer = WordTokenizer(["block", "red", "the"], max_length=5)
    assert tokenizer.vocabulary[0] == PAD and len(tokenizer) == 4
    ids = tokenizer.encode(["the red block", "Red", ""])
    assert ids.tolist() == [[3, 2, 1, 0, 0], [2, 0, 0, 0, 0], [0, 0, 0, 0, 0]]


def test_unknown_word_raises_naming_it():
    tokenizer = world_tokenizer()
    with pytest.raises(ValueError, match="purple"):
        tokenizer.encode(["pick up the purple block"])
    with pytest.raises(ValueError, match=r"'lift the purple banana'.*\['banana', 'purple'\]"):
        tokenizer.encode(["pick up the red block", "lift the purple banana"])


def test_too_many_words_raise():
    tokenizer = WordTokenizer(["a", "b"], max_length=3)
    assert tokenizer.encode(["a b a"]).tolist() == [[1, 2, 1]]  # exactly max_length fits
    with pytest.raises(ValueError, match="4 words"):
        tokenizer.encode(["a b a b"])


def test_bad_vocabularies_raise():
    with pytest.raises(ValueError, match="reserved"):
        WordTokenizer(["a", PAD], max_length=3)
    with pytest.raises(ValueError, match="repeated"):
        WordTokenizer(["a", "b", "a"], max_length=3)


def test_word_order_changes_the_video_dit_condition():
    tokenizer = world_tokenizer()
    ids = tokenizer.encode(["slide the red block to the blue target", "slide the blue block to the red target"])
    assert sorted(ids[0].tolist()) == sorted(ids[1].tolist())  # the same bag of words ...
    assert not torch.equal(ids[0], ids[1])  # ... in a different order
    torch.manual_seed(0)
    video = VideoDiT(4, 4, 2, patch=2, hidden=32, depth=1, heads=4, vocab_size=len(tokenizer), mid_block=1,
                     instruction_length=MAX_WORDS)
    with torch.no_grad():
        for p in video.parameters():
            p.add_(torch.randn_like(p) * 0.05)
        t = torch.full((2,), 0.5)
        condition = video.condition(t, ids)
        # a mean of the word embeddings could not tell them apart
        embedded = video.instruction_embedder(ids)
        assert torch.allclose(embedded[0].mean(0), embedded[1].mean(0), atol=1e-6)
    assert condition.shape == (2, 32)
    assert (condition[0] - condition[1]).abs().max() > 1e-3
    # and the same instruction gives the same condition
    with torch.no_grad():
        assert torch.allclose(video.condition(t[:1], ids[:1]), condition[:1], atol=1e-6)
