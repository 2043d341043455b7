"""A word tokenizer over a closed vocabulary (the instruction encoder's front end).

The toy world's instructions use a few dozen words, so a lookup table is the honest
stand-in for a text encoder: ``encode(["pick up the red block"])`` -> (1, L) token ids,
padded with id 0 (``<pad>``) to a fixed length L. Unknown words raise ValueError naming
them, so an instruction the model was never trained on cannot pass silently.
"""

from __future__ import annotations

import re

import torch

PAD = "<pad>"
PAD_ID = 0  # the id of PAD; an instruction of PAD_ID only is the null condition of guidance


def words(text: str) -> list[str]:
    """Lower-case words of ``text`` (letters, digits and underscores)."""
    return re.findall(r"[a-z0-9_]+", text.lower())


class WordTokenizer:
    """Maps instructions to (B, max_length) long ids over ``vocabulary`` (id 0 is padding)."""

    def __init__(self, vocabulary: list[str], max_length: int) -> None:
        if PAD in vocabulary:
            raise ValueError(f"{PAD!r} is reserved for padding")
        if len(set(vocabulary)) != len(vocabulary):
            raise ValueError("vocabulary has repeated words")
        self.vocabulary = [PAD, *vocabulary]
        self.max_length = int(max_length)
        self.ids = {word: i for i, word in enumerate(self.vocabulary)}

    def __len__(self) -> int:
        return len(self.vocabulary)

    def encode(self, texts: list[str]) -> torch.Tensor:
        """(B,) strings -> (B, max_length) long ids."""
        out = torch.zeros(len(texts), self.max_length, dtype=torch.long)
        for row, text in enumerate(texts):
            tokens = words(text)
            unknown = sorted({w for w in tokens if w not in self.ids})
            if unknown:
                raise ValueError(f"instruction {text!r} has words outside the vocabulary: {unknown}")
            if len(tokens) > self.max_length:
                raise ValueError(f"instruction {text!r} has {len(tokens)} words, more than {self.max_length}")
            out[row, : len(tokens)] = torch.tensor([self.ids[w] for w in tokens], dtype=torch.long)
        return out
