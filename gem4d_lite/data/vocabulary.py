"""The instruction vocabulary of the toy world, built from its templates and palette."""

from __future__ import annotations

from gem4d_lite.data.tokenizer import WordTokenizer, words
from gem4d_lite.world.assets import PALETTE
from gem4d_lite.world.tasks import TEMPLATES

MAX_WORDS = 12


def world_vocabulary() -> list[str]:
    """Sorted words of every template with every palette color filled in."""
    vocab: set[str] = set(PALETTE)
    for templates in TEMPLATES.values():
        for template in templates:
            vocab.update(words(template.replace("{color}", "").replace("{target_color}", "")))
    return sorted(vocab)


def world_tokenizer() -> WordTokenizer:
    """The tokenizer every world model of gem4d_lite uses."""
    return WordTokenizer(world_vocabulary(), MAX_WORDS)
