"""One model for many functions (issue 32): what a joint model's file says of its functions, and
the binding that makes it a model of one domain.

A joint model is trained on the scenes of several domains at once. Its file (lvdiffusor.diffusion.model,
key `function`) holds the block that function_block() writes:

    conditioning (film or tokens: how the network reads the function), dim (the embedding's width),
    hand (token, reflection or both: how it reads the user's hand, HANDS),
    parts {part: [values]} (the token table, lvdiffusor.functions.FunctionTokens),
    scenarios {scenario: [categories]} (which categories each scenario's scenes hold),
    domains {name: {function {part: value}, workspace [w, h], max_objects, stacking}} (what it
    trained on).

A per-domain model's `function` is None. Sampling a joint model needs a function: `bind` gives the
Binding of a domain (its function's token rows, its workspace, its object limit and stacking
pairs), which GoalModel.for_domain turns into a model of that domain. The domain need not be one it
trained on: a function of known parts in a new combination (a left-handed desk, for a model that saw
left-handed dinners and right-handed desks) binds as well; a part's value it has no row for, or a
scenario it never saw, is refused in one line.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Annotated, Any, Literal, get_args

from pydantic import BaseModel, ConfigDict, Field, ValidationError

from lvdiffusor.config import first_error
from lvdiffusor.diffusion.function_conditioning import Conditioning, FunctionCondition
from lvdiffusor.errors import quote_id
from lvdiffusor.functions import FUNCTION_PARTS, Function, FunctionError, FunctionTokens, JointVocabulary
from lvdiffusor.scene import Scene, Workspace

# How a joint model reads the user's hand (params.yaml joint.hand):
# - token: as any part, a token of the function;
# - reflection: as a mirror of the frame: a left-handed scene is read mirrored in x (x -> -x, a
#   heading theta -> pi - theta; lvdiffusor.diffusion.pose.reflect_state) under the right-handed
#   function, and its score taken back, so a left-handed layout is a right-handed one mirrored by
#   construction, in every scenario, seen or not;
# - both: mirrored, and the hand's own token read as well, so that it can learn where a scenario's
#   left-handed layouts are not the mirror of its right-handed ones.
Hand = Literal["token", "reflection", "both"]
HANDS: tuple[str, ...] = get_args(Hand)
CANONICAL_HAND, MIRRORED_HAND = "right", "left"
assert set(FUNCTION_PARTS["hand"]) == {CANONICAL_HAND, MIRRORED_HAND}

JOINT = "joint"  # the domain name a joint model's file records, and the folder of its models
ALL = "all"  # the joint model of every domain (models/joint/all/); without(D) the one trained without D


def without(domain: str) -> str:
    """Returns the name of the joint model trained on every domain but `domain`."""
    return f"without_{domain}"


class JointModelError(FunctionError):
    """A joint model's function block cannot be used, or a binding of it is refused."""


_Name = Annotated[str, Field(strict=True, min_length=1)]
_Positive = Annotated[float, Field(strict=True, gt=0, allow_inf_nan=False)]


class _DomainEntry(BaseModel):
    model_config = ConfigDict(extra="forbid")
    function: dict[_Name, _Name]
    workspace: tuple[_Positive, _Positive]
    max_objects: Annotated[int, Field(strict=True, ge=1)]
    stacking: dict[_Name, _Name]


class _Block(BaseModel):
    model_config = ConfigDict(extra="forbid")
    conditioning: Conditioning
    dim: Annotated[int, Field(strict=True, ge=1, le=4096)]
    hand: Hand
    parts: dict[_Name, Annotated[list[_Name], Field(min_length=1)]]
    scenarios: dict[_Name, Annotated[list[_Name], Field(min_length=1)]]
    domains: Annotated[dict[_Name, _DomainEntry], Field(min_length=1)]


def function_block(domains: Sequence[Any], conditioning: str, dim: int, hand: str) -> dict[str, Any]:
    """Returns the function block of a joint model of `domains` (lvdiffusor.domains.Domain): the
    union vocabulary's scenarios, the token table of FUNCTION_PARTS and each domain's entry."""
    vocab = JointVocabulary.of(domains)
    block = {
        "conditioning": str(conditioning),
        "dim": int(dim),
        "hand": str(hand),
        "parts": {p: list(v) for p, v in FUNCTION_PARTS.items()},
        "scenarios": {s: sorted(c) for s, c in sorted(vocab.of_scenario.items())},
        "domains": {d.name: {"function": dict(Function.of_domain(d).parts),
                             "workspace": [float(d.ws.width), float(d.ws.height)],
                             "max_objects": int(d.max_objects), "stacking": dict(d.stacking)}
                    for d in domains},
    }
    check_block(block)
    return block


def check_block(block: Mapping[str, Any], source: str = "model") -> None:
    """Raises JointModelError naming the field of a function block that cannot be used."""
    try:
        checked = _Block.model_validate(dict(block))
    except ValidationError as err:
        where, message = first_error(err)
        raise JointModelError(f"{source}: model file field 'function.{where}': {message}") from None
    for name, entry in checked.domains.items():
        if list(entry.function) != list(checked.parts):
            raise JointModelError(f"{source}: model file field 'function.domains.{name}.function': its parts "
                                  f"{list(entry.function)} are not the table's {list(checked.parts)}")
        scenario = entry.function.get("scenario")
        if scenario not in checked.scenarios:
            raise JointModelError(f"{source}: model file field 'function.domains.{name}.function.scenario': "
                                  f"{scenario!r} is not one of its scenarios {sorted(checked.scenarios)}")


def condition_of(block: Mapping[str, Any]) -> FunctionCondition:
    """Returns how the network of a function block reads the function."""
    return FunctionCondition(str(block["conditioning"]), FunctionTokens(block["parts"]).size, int(block["dim"]))


@dataclass(frozen=True)
class Binding:
    """A joint model bound to one domain's function: the rows its network reads, the workspace its
    positions are normalised by, and the scenario's categories its scenes may hold."""

    name: str
    function: Function
    tokens: tuple[int, ...]
    workspace: Workspace
    max_objects: int
    stacking: dict[str, str]
    vocabulary: JointVocabulary
    mirror: bool | None  # whether its scenes are read mirrored (None: the model reads the hand as a token only)

    def check(self, scenes: Sequence[Scene]) -> None:
        """Raises FunctionError (one line) at the first scene with an object not of the scenario."""
        for scene in scenes:
            self.vocabulary.check(scene, self.function)


def bind(block: Mapping[str, Any], name: str, function: Function, workspace: Workspace,
         max_objects: int, stacking: Mapping[str, str]) -> Binding:
    """Returns the binding of a function block to the domain `name` of `function`; a part's value
    without a row, or a scenario the model never saw, raises JointModelError."""
    read = function
    if block["hand"] == "reflection" and function["hand"] == MIRRORED_HAND:
        read = Function.of({**dict(function.parts), "hand": CANONICAL_HAND})  # the mirrored frame is right-handed
    try:
        tokens = FunctionTokens(block["parts"]).of(read)
    except FunctionError as err:
        raise JointModelError(f"domain {quote_id(name)}: {err}") from None
    scenario = function["scenario"]
    if scenario not in block["scenarios"]:
        raise JointModelError(f"domain {quote_id(name)}: the joint model never saw a scene of the {scenario} "
                              f"scenario (it knows {', '.join(sorted(block['scenarios']))})")
    of_scenario = {s: frozenset(c) for s, c in block["scenarios"].items()}
    vocab = JointVocabulary(tuple(sorted(set().union(*of_scenario.values()))), {}, of_scenario)
    mirror = None if block["hand"] == "token" else function["hand"] == MIRRORED_HAND
    return Binding(name, function, tuple(tokens), workspace, int(max_objects), dict(stacking), vocab, mirror)


def bind_trained(block: Mapping[str, Any], name: str) -> Binding:
    """Returns the binding of one of the domains a joint model trained on, from its file alone."""
    entry = block["domains"].get(name)
    if entry is None:
        raise JointModelError(f"domain {quote_id(name)}: not one the joint model trained on "
                              f"({', '.join(block['domains'])})")
    w, h = entry["workspace"]
    return bind(block, name, Function.of(entry["function"]),
                Workspace(float(w), float(h)), int(entry["max_objects"]), entry["stacking"])


class JointConfig(BaseModel):
    """The `joint` block of params.yaml (conf/joint/default.yaml is the one home of its values)."""

    model_config = ConfigDict(extra="forbid", frozen=True)
    conditioning: Conditioning
    function_dim: Annotated[int, Field(ge=1, le=4096)]
    hand: Hand
    steps: Annotated[int, Field(ge=1)]
    held_out: list[_Name]
    held_out_seeds: Annotated[int, Field(ge=1, le=100)] | None
    mirror: dict[_Name, _Name]

    @classmethod
    def from_mapping(cls, cfg: JointConfig | Mapping[str, Any]) -> JointConfig:
        """Returns the validated block; a bad value names params.yaml's key in one line."""
        if isinstance(cfg, JointConfig):
            return cfg
        from lvdiffusor.config import validate_block

        return validate_block(cls, cfg, "joint", JointModelError)


def joint_seeds(params: Mapping[str, Any], name: str) -> list[int]:
    """Returns the seeds a joint model trains and is evaluated with: every seed of params `seeds` for
    `all`, the first joint.held_out_seeds of them for a held-out one (null: all)."""
    from lvdiffusor.config import to_dict

    seeds = [int(s) for s in params["seeds"]]
    if name == ALL:
        return seeds
    count = JointConfig.from_mapping(to_dict(params["joint"])).held_out_seeds
    return seeds if count is None else seeds[:count]


def joint_models(params: Mapping[str, Any]) -> dict[str, list[str]]:
    """Returns each joint model's name and the domains it trains on: `all`, and `without_D` for each
    held-out domain D that runs (and leaves another to train on)."""
    from lvdiffusor.config import to_dict

    cfg = JointConfig.from_mapping(to_dict(params["joint"]))
    names = [str(n) for n in params["domain_names"]]
    out = {ALL: names}
    for held in cfg.held_out:
        rest = [n for n in names if n != held]
        if held in names and rest:
            out[without(held)] = rest
    return out
