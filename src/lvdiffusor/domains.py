"""Domains: a scenario (dinner table, office desk) set up for a user's handedness.

A domain is read from its block of `params.yaml` (`domains.<name>`, composed from
`conf/domain/<name>.yaml`) and validated here, so a bad value is named once, at the edge.
"""

from __future__ import annotations

from typing import Literal, Mapping

from pydantic import Field, model_validator

from lvdiffusor.config import StrictBlock, validate_block
from lvdiffusor.errors import LvdError
from lvdiffusor.names import DINNER, OFFICE
from lvdiffusor.geometry import Symmetry
from lvdiffusor.scene import SceneObject, Workspace

Handedness = Literal["left", "right"]

class CategorySpec(StrictBlock):
    width: tuple[float, float]
    height: tuple[float, float]
    symmetry: Symmetry  # the turns that leave the object the same (lvdiffusor.geometry)
    container: bool = False

    @model_validator(mode="after")
    def _ranges(self) -> "CategorySpec":
        for name in ("width", "height"):
            lo, hi = getattr(self, name)
            if not 0 < lo <= hi:
                raise ValueError(f"{name} range must satisfy 0 < min <= max, got {lo}, {hi}")
        return self


class OptionalSpec(StrictBlock):
    p: float = Field(ge=0.0, le=1.0)
    max_count: int = Field(default=1, ge=1)


class PromptWords(StrictBlock):
    adjectives: list[str]
    setting: str
    view: str
    functional_layout: str


class Rule(StrictBlock):
    """A functional relation of `object` to `anchor`: the one home of what each kind means.

    side: the object lies to the `side` of the anchor (dominant = the user's writing hand);
    behind: +y of the anchor (far side); in_front: -y; stacked: its centre inside the anchor's box.
    The checker, the placement optimiser, the reasoner's prose and the synthetic layouts all
    read a rule through the methods below; the procedural VLM reads none (it has its photos).
    """

    kind: Literal["side", "behind", "in_front", "stacked"]
    object: str
    anchor: str
    side: Literal["dominant", "non_dominant"] | None = None

    @model_validator(mode="after")
    def _side(self) -> "Rule":
        if (self.kind == "side") != (self.side is not None):
            raise ValueError("`side` is required for kind=side and only for it")
        return self

    @property
    def is_side(self) -> bool:
        """Whether the rule places the object to a side (left or right) of its anchor."""
        return self.kind == "side"

    @property
    def is_behind(self) -> bool:
        """Whether the rule places the object behind (+y of) its anchor."""
        return self.kind == "behind"

    @property
    def is_stacked(self) -> bool:
        """Whether the rule stands the object on its anchor."""
        return self.kind == "stacked"

    def label(self) -> str:
        what = f"{self.side}_of" if self.kind == "side" else self.kind
        return f"{self.object}_{what}_{self.anchor}"

    def table_side(self, handedness: Handedness) -> Handedness | None:
        """Returns the table side ('left'/'right') of a side rule for a user of this
        handedness; None for the other kinds."""
        if self.kind != "side":
            return None
        other: Handedness = "left" if handedness == "right" else "right"
        return handedness if self.side == "dominant" else other

    def direction(self, handedness: Handedness) -> tuple[int, float] | None:
        """Returns (axis, sign): the object lies at the `sign` side of the anchor along `axis`
        (0: x, 1: y) for a user of this handedness; None for stacked."""
        if self.kind == "side":
            return 0, 1.0 if self.table_side(handedness) == "right" else -1.0
        if self.kind == "stacked":
            return None
        return 1, 1.0 if self.kind == "behind" else -1.0

    def holds(self, obj: SceneObject, anchor: SceneObject, handedness: Handedness) -> bool:
        """Returns whether `obj` keeps the rule relative to `anchor` (centre comparisons)."""
        d = self.direction(handedness)
        if d is None:  # stacked
            x0, y0, x1, y1 = anchor.bounds()
            return x0 <= obj.x <= x1 and y0 <= obj.y <= y1
        axis, sign = d
        o, a = (obj.x, anchor.x) if axis == 0 else (obj.y, anchor.y)
        return o > a if sign > 0 else o < a

    def sentence(self, handedness: Handedness) -> str:
        """Returns the rule as one English sentence for a user of this handedness."""
        if self.kind == "side":
            where = self.table_side(handedness)
            hand = "dominant" if self.side == "dominant" else "non-dominant"
            return f"The {self.object} lies to the {where} of the {self.anchor} (the {hand} hand)."
        if self.kind == "behind":
            return f"The {self.object} lies behind the {self.anchor}, on the far side."
        if self.kind == "in_front":
            return f"The {self.object} lies in front of the {self.anchor}, nearer the user."
        return f"The {self.object} stands on the {self.anchor}."


class Sizes(StrictBlock):
    train: int = Field(ge=1)
    val: int = Field(ge=1)
    test: int = Field(ge=1)
    oversample: float = Field(default=1.25, ge=1.0)


class WorkspaceSpec(StrictBlock):
    width: float = Field(gt=0)
    height: float = Field(gt=0)


class Domain(StrictBlock):
    name: str
    title: str  # how figures and the report name the domain
    scenario: Literal[DINNER, OFFICE]
    handedness: Handedness
    workspace: WorkspaceSpec
    vocabulary: dict[str, CategorySpec]
    required: dict[str, int]
    optional: dict[str, OptionalSpec]
    companions: dict[str, str] = {}
    stacking: dict[str, str] = {}
    max_objects: int = Field(ge=1)
    prompt: PromptWords
    rules: list[Rule]
    kl_pairs: list[tuple[str, str]]
    sizes: Sizes

    @model_validator(mode="after")
    def _names_in_vocabulary(self) -> "Domain":
        vocab = set(self.vocabulary)
        used = {
            "required": list(self.required),
            "optional": list(self.optional),
            "companions": list(self.companions) + list(self.companions.values()),
            "stacking": list(self.stacking) + list(self.stacking.values()),
            "rules": [c for r in self.rules for c in (r.object, r.anchor)],
            "kl_pairs": [c for p in self.kl_pairs for c in p],
        }
        for field_name, cats in used.items():
            unknown = sorted(set(cats) - vocab)
            if unknown:
                raise ValueError(f"{field_name} names categories outside the vocabulary: {unknown}")
        return self

    # The index of a category is its position in the vocabulary: the model's embedding row.
    @property
    def categories(self) -> list[str]:
        return list(self.vocabulary)

    def category_index(self, category: str) -> int:
        try:
            return self.categories.index(category)
        except ValueError:
            raise KeyError(f"category {category!r} is not in the vocabulary of {self.name}") from None

    @property
    def ws(self) -> Workspace:
        return Workspace(self.workspace.width, self.workspace.height)

    @property
    def containers(self) -> list[str]:
        return [c for c, spec in self.vocabulary.items() if spec.container]

    def symmetry(self, category: str) -> str:
        """Returns the category's rotational symmetry (full, pi or none)."""
        return self.vocabulary[category].symmetry


class DomainError(LvdError, ValueError):
    """A domain block of params.yaml is missing or invalid."""


def load_domain(params: Mapping, name: str) -> Domain:
    """Returns the validated Domain `name` from composed params (a dict or DictConfig)."""
    domains = params.get("domains") or {}
    if name not in domains:
        raise DomainError(f"unknown domain {name!r}; params.yaml has: {sorted(domains)}")
    return validate_block(Domain, domains[name], f"domains.{name}", DomainError)
