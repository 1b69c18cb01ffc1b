"""Functions as conditions (issue 32): a domain's function as named parts, one vocabulary for all.

A function is what an arrangement is for. It is built from parts: today the scenario (a dinner
table, an office desk) and the user's hand. One model for many functions reads the function as a
condition, one token per part: each part's value has a row of its own in one table
(FunctionTokens), so a further part, such as "guests: two" or "for: a child", is one more entry
in FUNCTION_PARTS and more rows of that table, not a new architecture.

The joint vocabulary (JointVocabulary) is the union of the domains' categories. A category that
two scenarios both hold must have the same sizes and symmetry in both; each scenario keeps its own
set, and a scene is drawn under a function only with its scenario's categories: a plate on an
office desk is refused with one line (FunctionError).
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Literal, get_args

from pydantic import BaseModel, ConfigDict, Field, ValidationError

from lvdiffusor.config import first_error
from lvdiffusor.domains import CategorySpec, Domain, Handedness, WorkspaceSpec
from lvdiffusor.errors import LvdError, quote_id
from lvdiffusor.names import DINNER, OFFICE
from lvdiffusor.scene import Scene, Workspace

# The parts of a function and the values each takes, in token order. A part's values come from the
# domain schema that defines them (Domain.scenario, Domain.handedness).
FUNCTION_PARTS: dict[str, tuple[str, ...]] = {
    "scenario": (DINNER, OFFICE),
    "hand": tuple(sorted(get_args(Handedness), reverse=True)),  # right, left
}


class FunctionError(LvdError, ValueError):
    """A function, or a scene under a function, that the joint model cannot take."""


@dataclass(frozen=True)
class Function:
    """A function as its parts' values, in FUNCTION_PARTS' order (every part given)."""

    parts: tuple[tuple[str, str], ...]

    @classmethod
    def of(cls, values: Mapping[str, str]) -> Function:
        """Returns the function of part -> value; every part of FUNCTION_PARTS must be given, with
        one of its values, and no other part."""
        unknown = sorted(set(values) - set(FUNCTION_PARTS))
        if unknown:
            raise FunctionError(f"function: unknown part(s) {unknown}; the parts are {list(FUNCTION_PARTS)}")
        parts = []
        for part, allowed in FUNCTION_PARTS.items():
            if part not in values:
                raise FunctionError(f"function: the part {part!r} is missing (one of {list(allowed)})")
            if values[part] not in allowed:
                raise FunctionError(f"function: {part} {quote_id(values[part])!s} is not one of {list(allowed)}")
            parts.append((part, values[part]))
        return cls(tuple(parts))

    @classmethod
    def of_domain(cls, domain: Domain) -> Function:
        """Returns the function a domain is for: its scenario and its user's hand."""
        return cls.of({"scenario": domain.scenario, "hand": domain.handedness})

    def __getitem__(self, part: str) -> str:
        return dict(self.parts)[part]

    def label(self) -> str:
        """Returns how messages name it, e.g. 'office, left hand'."""
        return ", ".join(f"{v} hand" if p == "hand" else v for p, v in self.parts)


class FunctionTokens:
    """The token table of FUNCTION_PARTS: one row per (part, value), the parts one after the other,
    so that a function is a row index per part (`of`) and the table's size is `size`."""

    def __init__(self, parts: Mapping[str, Sequence[str]] = FUNCTION_PARTS):
        self.parts = {p: tuple(v) for p, v in parts.items()}
        self.offset = {}
        start = 0
        for part, values in self.parts.items():
            self.offset[part] = start
            start += len(values)
        self.size = start

    def of(self, function: Function) -> list[int]:
        """Returns the function's row per part, in the parts' order."""
        names = [p for p, _ in function.parts]
        if names != list(self.parts):
            raise FunctionError(f"function {function.label()}: its parts {names} are not the table's {list(self.parts)}")
        missing = [f"{p} {v}" for p, v in function.parts if v not in self.parts[p]]
        if missing:
            raise FunctionError(f"function {function.label()}: the table has no row for {', '.join(missing)}")
        return [self.offset[p] + self.parts[p].index(v) for p, v in function.parts]


@dataclass(frozen=True)
class JointVocabulary:
    """The categories of several domains as one vocabulary: `categories` (sorted), each one's spec,
    and each scenario's own categories."""

    categories: tuple[str, ...]
    specs: Mapping[str, CategorySpec]
    of_scenario: Mapping[str, frozenset[str]]

    @classmethod
    def of(cls, domains: Iterable[Domain]) -> JointVocabulary:
        """Returns the union of the domains' vocabularies; a category two domains both hold must
        have the same spec in both (its sizes, symmetry and whether it contains others)."""
        specs: dict[str, CategorySpec] = {}
        where: dict[str, str] = {}
        scenario: dict[str, set[str]] = {}
        for d in domains:
            scenario.setdefault(d.scenario, set()).update(d.vocabulary)
            for name, spec in d.vocabulary.items():
                if name in specs and specs[name] != spec:
                    raise FunctionError(f"category {name!r}: domain {d.name} gives it {spec.model_dump()}, "
                                        f"domain {where[name]} {specs[name].model_dump()}; a joint vocabulary needs one")
                specs.setdefault(name, spec)
                where.setdefault(name, d.name)
        if not specs:
            raise FunctionError("a joint vocabulary needs at least one domain")
        return cls(tuple(sorted(specs)), specs, {s: frozenset(c) for s, c in scenario.items()})

    def check(self, scene: Scene, function: Function) -> None:
        """Raises FunctionError (one line) unless every object of the scene belongs to the
        function's scenario: a plate on an office desk is not a scene of the office function."""
        scenario = function["scenario"]
        own = self.of_scenario.get(scenario)
        if own is None:
            raise FunctionError(f"scene {quote_id(scene.id)}: no domain of the {scenario} scenario is in this vocabulary "
                                f"(it has {sorted(self.of_scenario)})")
        foreign = sorted({o.category for o in scene.objects} - own)
        if foreign:
            raise FunctionError(f"scene {quote_id(scene.id)}: {', '.join(map(quote_id, foreign))} "
                                f"{'is' if len(foreign) == 1 else 'are'} not of the {scenario} scenario, "
                                f"so the scene cannot be drawn under the function {function.label()}")


class FunctionDomain(BaseModel):
    """What one model for many functions needs of a domain, apart from its params: its name, its
    function's parts (scenario, hand), its categories with their specs, its workspace, object limit
    and stacking pairs. Stage dataset writes it beside the domain's share of the joint model's data
    (data/joint/D.json), so that stage `joint` reads its domains from data/joint/ alone, and reruns
    for what changes them and nothing else (a kl_pairs edit does not). It answers the Domain
    attributes the joint code reads (scenario, handedness, vocabulary, categories, symmetry, ws,
    max_objects, stacking)."""

    model_config = ConfigDict(extra="forbid", frozen=True)
    name: str
    scenario: Literal[DINNER, OFFICE]
    handedness: Handedness
    vocabulary: dict[str, CategorySpec]
    workspace: WorkspaceSpec
    max_objects: int = Field(ge=1)
    stacking: dict[str, str]

    @classmethod
    def of(cls, domain: Domain) -> FunctionDomain:
        return cls(name=domain.name, scenario=domain.scenario, handedness=domain.handedness,
                   vocabulary=dict(domain.vocabulary), workspace=domain.workspace, max_objects=domain.max_objects,
                   stacking=dict(domain.stacking))

    @classmethod
    def read(cls, path: str | Path) -> FunctionDomain:
        """Returns the record of a data/joint/D.json; FunctionError names the file and the field."""
        import json

        try:
            return cls.model_validate(json.loads(Path(path).read_text(encoding="utf-8")))
        except FileNotFoundError:
            raise FunctionError(f"{path}: not found (stage dataset writes it: `dvc repro dataset`)") from None
        except (OSError, UnicodeDecodeError, json.JSONDecodeError) as err:
            raise FunctionError(f"{path}: not valid JSON: {err}") from None
        except ValidationError as err:
            where, message = first_error(err)
            raise FunctionError(f"{path}: field {where!r}: {message}") from None

    @property
    def categories(self) -> list[str]:
        return list(self.vocabulary)

    @property
    def ws(self) -> Workspace:
        return Workspace(self.workspace.width, self.workspace.height)

    def symmetry(self, category: str) -> str:
        return self.vocabulary[category].symmetry
