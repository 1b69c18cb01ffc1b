"""The paper's VLM prompts: sample each scene's objects, write the prompt, read it back.

The template is the paper's (Method, first stage):

    Realistic photo of <adjective> <setting description> with <num1> <object1>,
    <num2> <object2>, .., <functional layout>, <view point>.

`parse_prompt` reads only the text (and the vocabulary it may name), exactly as much as a
text-to-image model is told; the procedural VLM uses it, so nothing else leaks through.
"""

from __future__ import annotations

import json
import math
import re
import zlib
from dataclasses import dataclass
from typing import Literal

import numpy as np
import pandas as pd

from lvdiffusor.data import SPLITS
from lvdiffusor.domains import Domain
from lvdiffusor.errors import LvdError

NUMBER_WORDS = ("zero", "one", "two", "three", "four", "five", "six", "seven", "eight", "nine", "ten")
# English plurals that a trailing "s" gets wrong, for the nouns of our vocabularies.
_IRREGULAR_PLURALS = {"knife": "knives", "glass": "glasses", "dish": "dishes", "box": "boxes"}
_HANDED = re.compile(r"\b(left|right)[- ]handed\b", re.IGNORECASE)


class PromptError(LvdError, ValueError):
    """A prompt cannot be built or read (an unknown object, a count we cannot say)."""


@dataclass(frozen=True)
class ParsedPrompt:
    """What a prompt asks for: {category: count} in prompt order, and its functional words."""

    counts: dict[str, int]
    functional: tuple[str, ...]

    @property
    def handedness(self) -> Literal["left", "right"] | None:
        """Returns the hand the layout is asked for, or None when the prompt names none."""
        for words in self.functional:
            m = _HANDED.search(words)
            if m:
                return m.group(1).lower()  # type: ignore[return-value]
        return None


def plural(noun: str) -> str:
    """Returns the English plural of a vocabulary noun (knife -> knives, glass -> glasses)."""
    if noun in _IRREGULAR_PLURALS:
        return _IRREGULAR_PLURALS[noun]
    if noun.endswith(("s", "sh", "ch", "x")):
        return noun + "es"
    return noun + "s"


def count_phrase(count: int, noun: str) -> str:
    """Returns "one plate" / "two pens": the count as a word and the noun agreeing with it."""
    if not 1 <= count < len(NUMBER_WORDS):
        raise PromptError(f"cannot say a count of {count} {noun!r} in words")
    return f"{NUMBER_WORDS[count]} {noun if count == 1 else plural(noun)}"


def scene_seed(seed: int, domain_name: str, split: str, index: int) -> int:
    """Returns the 63-bit seed of scene `index` of a split, from params `seed` and the domain.

    crc32 (not Python's salted hash()) keeps the seed the same in every process.
    """
    entropy = [int(seed), zlib.crc32(domain_name.encode()), SPLITS.index(split), int(index)]
    return int(np.random.SeedSequence(entropy).generate_state(1, dtype=np.uint64)[0] >> np.uint64(1))


def scene_id(domain_name: str, split: str, index: int) -> str:
    """Returns the scene id, e.g. "dinner_vanilla-train-00042"."""
    return f"{domain_name}-{split}-{index:05d}"


def sample_objects(domain: Domain, rng: np.random.Generator) -> dict[str, int]:
    """Returns the {category: count} one scene asks for, in prompt order.

    The required objects at their counts, then each optional one with its probability (a
    uniform count up to max_count), each bringing its companion (a cup its saucer); optional
    objects that would pass domain.max_objects are left out.
    """
    counts: dict[str, int] = dict(domain.required)
    total = sum(counts.values())
    for category, spec in domain.optional.items():
        # Draw both numbers whether or not the object fits, so one domain change does not
        # shift every later draw of the scene.
        present = rng.random() < spec.p
        n = int(rng.integers(1, spec.max_count + 1))
        if not present:
            continue
        companion = domain.companions.get(category)
        # Fewer copies rather than none when the scene is nearly full.
        for k in range(n, 0, -1):
            need = {category: k}
            if companion:
                need[companion] = max(k - counts.get(companion, 0), 0)
            if total + sum(need.values()) <= domain.max_objects:
                for c, m in need.items():
                    if m:
                        counts[c] = counts.get(c, 0) + m
                total += sum(need.values())
                break
    return counts


def build_prompt(counts: dict[str, int], domain: Domain, rng: np.random.Generator) -> str:
    """Returns the paper's prompt for `counts`, with an adjective drawn from the domain's words."""
    if not counts:
        raise PromptError(f"domain {domain.name}: a prompt needs at least one object")
    unknown = [c for c in counts if c not in domain.vocabulary]
    if unknown:
        raise PromptError(f"domain {domain.name}: {unknown[0]!r} is not in the vocabulary")
    words = domain.prompt
    adjective = words.adjectives[int(rng.integers(len(words.adjectives)))]
    objects = ", ".join(count_phrase(n, c) for c, n in counts.items())
    return f"Realistic photo of {adjective} {words.setting} with {objects}, {words.functional_layout}, {words.view}."


def _noun_table(domain: Domain) -> dict[str, str]:
    table = {}
    for category in domain.vocabulary:
        table[category] = category
        table[plural(category)] = category
    return table


def parse_prompt(text: str, domain: Domain) -> ParsedPrompt:
    """Returns the counts and functional words that the prompt `text` asks for.

    Reads the clause after "with": each "<number word> <noun>" item is a count; the other
    items (e.g. "left-handed layout", "top-down") are kept as functional words. Nouns are
    read against the domain's vocabulary, singular or plural.
    """
    m = re.search(r"\bwith\b(.*)$", text.strip().rstrip("."), flags=re.IGNORECASE | re.DOTALL)
    if not m:
        raise PromptError(f"prompt has no 'with <objects>' clause: {text!r}")
    nouns = _noun_table(domain)
    numbers = {w: i for i, w in enumerate(NUMBER_WORDS)}
    counts: dict[str, int] = {}
    functional: list[str] = []
    for item in (part.strip() for part in m.group(1).split(",")):
        if not item:
            continue
        words = item.lower().split()
        if len(words) >= 2 and (words[0] in numbers or words[0].isdigit()):
            noun = " ".join(words[1:])
            if noun not in nouns:
                raise PromptError(f"prompt names {noun!r}, which is not in the vocabulary of {domain.name}: {text!r}")
            n = numbers[words[0]] if words[0] in numbers else int(words[0])
            counts[nouns[noun]] = counts.get(nouns[noun], 0) + n
        else:
            functional.append(item)
    if not counts:
        raise PromptError(f"prompt asks for no objects: {text!r}")
    return ParsedPrompt(counts, tuple(functional))


def split_sizes(domain: Domain) -> dict[str, int]:
    """Returns the number of prompts to draw per split: ceil(size * oversample)."""
    s = domain.sizes
    return {split: int(math.ceil(getattr(s, split) * s.oversample)) for split in SPLITS}


def make_prompts(domain: Domain, seed: int) -> pd.DataFrame:
    """Returns one row per prompt (PROMPTS_SCHEMA columns) for every split of the domain."""
    rows = []
    for split, n in split_sizes(domain).items():
        for i in range(n):
            s = scene_seed(seed, domain.name, split, i)
            rng = np.random.default_rng(s)
            counts = sample_objects(domain, rng)
            rows.append(
                {
                    "scene_id": scene_id(domain.name, split, i),
                    "domain": domain.name,
                    "split": split,
                    "seed": s,
                    "prompt": build_prompt(counts, domain, rng),
                    "requested": json.dumps(counts),
                }
            )
    return pd.DataFrame(rows, columns=["scene_id", "domain", "split", "seed", "prompt", "requested"])
