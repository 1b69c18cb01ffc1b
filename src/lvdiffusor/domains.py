"""Domains: a scenario (dinner table, office desk) set up for a user's handedness.

A domain is read from its block of `params.yaml` (`domains.<name>`, composed from
`conf/domain/<name>.yaml`) and validated here, so a bad value is named once, at the edge.
"""

from __future__ import annotations

import math
from typing import Literal, Mapping

from pydantic import Field, model_validator

from lvdiffusor.config import StrictBlock, validate_block
from lvdiffusor.errors import LvdError
from lvdiffusor.names import DINNER, OFFICE
from lvdiffusor.geometry import Symmetry, angular_distance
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


POSITION_KINDS = ("side", "behind", "in_front", "stacked")
ORIENTATION_KINDS = ("aligned", "parallel_to", "faces")


class Rule(StrictBlock):
    """A functional relation of `object` to `anchor` (or to the user): the one home of what each
    kind means.

    Position kinds (a domain's `rules`): side: the object lies to the `side` of the anchor
    (dominant = the user's writing hand); behind: +y of the anchor (far side); in_front: -y;
    stacked: its centre inside the anchor's box.
    Orientation kinds (a domain's `orientation_rules`), each kept within `tolerance_deg` and
    compared modulo the object's symmetry (lvdiffusor.geometry.angular_distance): aligned: square
    to the user, its width axis along the table's x (yaw 0: cutlery and a mouse point away from
    the user, a keyboard or a screen faces them); parallel_to: the object's yaw is the anchor's
    (a knife beside its fork); faces: its heading (a cup's handle: the +width side) points to the
    `side` hand's side of the table (yaw 0 for the right, pi for the left).
    The checker, the placement optimiser, the reasoner's prose and the synthetic layouts all
    read a rule through the methods below; the procedural VLM reads none (it has its photos).
    """

    kind: Literal["side", "behind", "in_front", "stacked", "aligned", "parallel_to", "faces"]
    object: str
    anchor: str | None = None
    side: Literal["dominant", "non_dominant"] | None = None
    tolerance_deg: float | None = Field(default=None, gt=0.0, le=90.0)

    @model_validator(mode="after")
    def _fields(self) -> "Rule":
        if (self.kind in ("side", "faces")) != (self.side is not None):
            raise ValueError("`side` is required for kinds side and faces, and only for them")
        if (self.kind in ("aligned", "faces")) == (self.anchor is not None):
            raise ValueError(f"kind {self.kind}: " + ("takes no `anchor` (it relates the object to the user)"
                                                      if self.anchor is not None else "needs an `anchor`"))
        if (self.kind in ORIENTATION_KINDS) != (self.tolerance_deg is not None):
            raise ValueError("`tolerance_deg` is required for the orientation kinds "
                             f"({', '.join(ORIENTATION_KINDS)}) and only for them")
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

    @property
    def is_orientation(self) -> bool:
        """Whether the rule turns the object (aligned, parallel_to, faces) rather than placing it."""
        return self.kind in ORIENTATION_KINDS

    def label(self) -> str:
        if self.kind == "aligned":
            return f"{self.object}_aligned"
        if self.kind == "faces":
            return f"{self.object}_faces_{self.side}"
        what = f"{self.side}_of" if self.kind == "side" else self.kind
        return f"{self.object}_{what}_{self.anchor}"

    def table_side(self, handedness: Handedness) -> Handedness | None:
        """Returns the table side ('left'/'right') of a side or faces rule for a user of this
        handedness; None for the other kinds."""
        if self.kind not in ("side", "faces"):
            return None
        other: Handedness = "left" if handedness == "right" else "right"
        return handedness if self.side == "dominant" else other

    def direction(self, handedness: Handedness) -> tuple[int, float] | None:
        """Returns (axis, sign): the object lies at the `sign` side of the anchor along `axis`
        (0: x, 1: y) for a user of this handedness; None for stacked and the orientation kinds."""
        if self.kind == "side":
            return 0, 1.0 if self.table_side(handedness) == "right" else -1.0
        if self.kind in ("behind", "in_front"):
            return 1, 1.0 if self.kind == "behind" else -1.0
        return None

    def target_yaw(self, handedness: Handedness, anchor: SceneObject | None = None) -> float:
        """Returns the yaw (radians) an orientation rule asks of its object: 0 for aligned, the
        anchor's for parallel_to, 0 or pi (the right or the left side) for faces."""
        if self.kind == "aligned":
            return 0.0
        if self.kind == "parallel_to":
            if anchor is None:
                raise ValueError(f"{self.label()}: parallel_to needs its anchor's yaw")
            return float(anchor.yaw)
        if self.kind == "faces":
            return 0.0 if self.table_side(handedness) == "right" else math.pi
        raise ValueError(f"{self.label()}: a {self.kind} rule places the object, it does not turn it")

    def yaw_error(self, obj: SceneObject, anchor: SceneObject | None, handedness: Handedness, symmetry: str) -> float:
        """Returns the turn (radians) between the object's yaw and the rule's target, modulo the
        object's symmetry."""
        return float(angular_distance(obj.yaw, self.target_yaw(handedness, anchor), symmetry))

    def holds(self, obj: SceneObject, anchor: SceneObject | None, handedness: Handedness,
              symmetry: str = "none") -> bool:
        """Returns whether `obj` keeps the rule relative to `anchor` (centre comparisons for the
        position kinds; the yaw within tolerance_deg, modulo `symmetry`, for the orientation kinds)."""
        if self.is_orientation:
            assert self.tolerance_deg is not None
            return self.yaw_error(obj, anchor, handedness, symmetry) <= math.radians(self.tolerance_deg) + 1e-12
        assert anchor is not None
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
        if self.kind == "aligned":
            return f"The {self.object} lies square to the user (yaw 0, within {self.tolerance_deg:g} degrees)."
        if self.kind == "parallel_to":
            return f"The {self.object} lies parallel to the {self.anchor} (within {self.tolerance_deg:g} degrees)."
        if self.kind == "faces":
            where = self.table_side(handedness)
            return (f"The {self.object}'s handle points to the {where} (yaw {0 if where == 'right' else 180}, "
                    f"within {self.tolerance_deg:g} degrees).")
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
    rules: list[Rule]  # where objects lie (the position kinds): the functional accuracy's rules
    orientation_rules: list[Rule] = []  # how they are turned (the orientation kinds)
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
            "rules": [c for r in self.rules for c in (r.object, r.anchor) if c is not None],
            "orientation_rules": [c for r in self.orientation_rules for c in (r.object, r.anchor) if c is not None],
            "kl_pairs": [c for p in self.kl_pairs for c in p],
        }
        for field_name, cats in used.items():
            unknown = sorted(set(cats) - vocab)
            if unknown:
                raise ValueError(f"{field_name} names categories outside the vocabulary: {unknown}")
        for field_name, rules, kinds in (("rules", self.rules, POSITION_KINDS),
                                         ("orientation_rules", self.orientation_rules, ORIENTATION_KINDS)):
            wrong = [r.label() for r in rules if r.kind not in kinds]
            if wrong:
                raise ValueError(f"{field_name} takes the kinds {', '.join(kinds)}; {wrong} belong in the other list")
        for r in self.orientation_rules:
            sym = self.vocabulary[r.object].symmetry
            if sym == "full":
                raise ValueError(f"orientation_rules: {r.label()}: a {r.object} looks the same at every yaw "
                                 "(symmetry full), so no rule can turn it")
            if r.kind == "faces" and sym != "none":
                raise ValueError(f"orientation_rules: {r.label()}: faces needs a heading (symmetry none), "
                                 f"the {r.object}'s symmetry is {sym}")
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
