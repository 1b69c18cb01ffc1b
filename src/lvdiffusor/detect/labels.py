"""Mapping the phrases an open-vocabulary detector returns back onto the domain vocabulary.

GroundingDINO decodes the prompt tokens whose score passes the text threshold, so one box can
come back as a merged phrase ("fork knife"), a sub-word ("kn"), a word-piece ("key ##board"),
a plural, or with the article of the prompt ("a plate").
"""

from __future__ import annotations

import re
from typing import Sequence

_ARTICLES = {"a", "an", "the"}


def text_prompt(categories: Sequence[str]) -> str:
    """Returns the detector's text prompt: "a plate. a fork. ..." (lower case, dot-separated)."""
    return " ".join(f"{_article(c)} {c}." for c in categories)


def _article(word: str) -> str:
    return "an" if word[:1] in "aeiou" else "a"


def label_words(label: str) -> list[str]:
    """Returns the content words of a returned label, word-pieces joined, articles dropped."""
    text = re.sub(r"\s*##", "", label.lower())
    words = re.findall(r"[a-z]+", text)
    return [w for w in words if w not in _ARTICLES]


def _word_score(word: str, category: str) -> float:
    if word == category or word in (category + "s", category + "es"):
        return 1.0
    if len(word) >= 2 and category.startswith(word):  # a leading sub-word: "kn" of "knife"
        return 0.9 * len(word) / len(category)
    if len(word) >= 3 and word in category:  # an inner piece: "board" of "keyboard"
        return 0.5 * len(word) / len(category)
    return 0.0


def label_candidates(label: str, categories: Sequence[str]) -> list[tuple[str, float]]:
    """Returns the categories a label may name, with a score in (0, 1], best first.

    Ties keep the order in which the words appear in the label. An empty list means the label
    names nothing in the vocabulary.
    """
    best: dict[str, tuple[float, int]] = {}
    for pos, word in enumerate(label_words(label)):
        for cat in categories:
            s = _word_score(word, cat)
            if s > 0 and (cat not in best or s > best[cat][0]):
                first = best[cat][1] if cat in best else pos
                best[cat] = (s, first)
    ranked = sorted(best.items(), key=lambda kv: (-kv[1][0], kv[1][1]))
    return [(cat, score) for cat, (score, _) in ranked]
