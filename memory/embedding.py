"""Offline text embedding: hashed character n-grams and tokens, L2-normalised.

No model download, no randomness: the same text gives the same vector on every machine, so
vectors stored in the bank stay comparable across processes and versions (bump
`EMBEDDING_VERSION` if this function ever changes, and re-embed).
"""

from __future__ import annotations

import re
import zlib
from functools import lru_cache

import numpy as np

EMBEDDING_DIM = 256
EMBEDDING_VERSION = 1
#: Character n-gram sizes; 3-grams carry most of the signal for short lab phrases.
NGRAM_SIZES = (3, 4)
#: Whole tokens count more than any single n-gram: "HCl" vs "NaOH" should matter.
TOKEN_WEIGHT = 2.0

_TOKEN = re.compile(r"[a-z0-9]+(?:\.[0-9]+)?")


@lru_cache(maxsize=200_000)
def _slot(feature: str) -> tuple[int, float]:
    # crc32 is stable across processes (Python's hash() is salted) and fast.
    h = zlib.crc32(feature.encode("utf-8"))
    return h % EMBEDDING_DIM, (1.0 if (h >> 16) & 1 else -1.0)


@lru_cache(maxsize=50_000)
def _token_features(token: str) -> tuple[tuple[int, float], ...]:
    feats = [(*_slot("w:" + token),)]
    padded = f"#{token}#"
    for n in NGRAM_SIZES:
        for i in range(max(1, len(padded) - n + 1)):
            feats.append(_slot(f"c{n}:" + padded[i : i + n]))
    idx, sign = feats[0]
    return ((idx, sign * TOKEN_WEIGHT), *feats[1:])


def tokens(text: str) -> list[str]:
    """Lower-cased word and number tokens ("pH 5.0" -> ["ph", "5.0"])."""
    return _TOKEN.findall(text.lower())


def embed(text: str) -> np.ndarray:
    """Embed `text` as a float32 vector of `EMBEDDING_DIM`, unit length (zeros for empty text)."""
    vec = np.zeros(EMBEDDING_DIM, dtype=np.float32)
    for tok in tokens(text):
        for idx, weight in _token_features(tok):
            vec[idx] += weight
    norm = float(np.linalg.norm(vec))
    if norm > 0.0:
        vec /= norm
    return vec


def embed_many(texts: list[str]) -> np.ndarray:
    """Embed a batch: an (n, EMBEDDING_DIM) float32 matrix; rows are unit length or zero."""
    out = np.zeros((len(texts), EMBEDDING_DIM), dtype=np.float32)
    cache: dict[str, np.ndarray] = {}
    for i, text in enumerate(texts):
        if text not in cache:
            cache[text] = embed(text)
        out[i] = cache[text]
    return out
