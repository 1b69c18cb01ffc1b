"""Reading `params.yaml` (what stages see) and composing `conf/` into it (what Hydra sees)."""

from __future__ import annotations

import functools
import os
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Annotated, Any, Literal

import yaml
from omegaconf import DictConfig, OmegaConf
from pydantic import BaseModel, ConfigDict, Field, model_validator

from lvdiffusor.errors import LvdError
from lvdiffusor.names import FULL, VARIANTS


class ConfigError(LvdError, ValueError):
    """params.yaml is missing, unreadable or holds an invalid value."""


def repo_root(start: Path | None = None) -> Path:
    """Returns the project root: $LVD_ROOT, else the nearest folder above holding dvc.yaml."""
    env = os.environ.get("LVD_ROOT")
    if env:
        return Path(env).resolve()
    here = (start or Path.cwd()).resolve()
    for folder in (here, *here.parents):
        if (folder / "dvc.yaml").exists() or (folder / "conf" / "config.yaml").exists():
            return folder
    return here


@functools.cache
def _yaml_loader() -> type:
    """Returns OmegaConf's YAML loader (its float forms, no timestamps, a duplicate key an error)
    on libyaml's C parser where PyYAML has one: what `OmegaConf.load` reads, in a tenth of the time
    that every stage and `lvd` command paid for params.yaml (0.11 s against 0.008 s)."""
    from omegaconf._utils import get_yaml_loader

    rules = get_yaml_loader()
    try:
        from yaml._yaml import CParser
    except ImportError:  # PyYAML built without libyaml
        return rules

    class CLoader(CParser, rules):  # CParser's parsing methods come first; the rest is OmegaConf's
        def __init__(self, stream):
            CParser.__init__(self, stream)
            yaml.constructor.SafeConstructor.__init__(self)
            yaml.resolver.Resolver.__init__(self)

    return CLoader


def load_params(path: str | Path | None = None) -> DictConfig:
    """Returns params.yaml as a DictConfig, with one clear error when it is unusable."""
    path = Path(path) if path else repo_root() / "params.yaml"
    if not path.exists():
        raise ConfigError(f"{path}: not found; compose it with `lvd params --write`")
    try:
        with open(path, encoding="utf-8") as f:
            data = yaml.load(f, Loader=_yaml_loader())
        if data is not None and not isinstance(data, dict):
            raise ConfigError(f"{path}: expected a mapping at the top level")
        cfg = OmegaConf.create(data or {})
    except ConfigError:
        raise
    except Exception as err:  # yaml errors come in many classes
        mark = getattr(err, "problem_mark", None)
        where = f" at line {mark.line + 1}, column {mark.column + 1}" if mark is not None else ""
        problem = getattr(err, "problem", None) or str(err).strip().splitlines()[0]
        raise ConfigError(f"{path}: not valid YAML: {problem}{where}") from None
    check_top_level(cfg)
    return cfg


class StrictBlock(BaseModel):
    """The base of a params.yaml block's model: every key declared, none unknown, frozen; the
    values (defaults included) come from conf/, not from code."""

    model_config = ConfigDict(extra="forbid", frozen=True)


class _Tracking(StrictBlock):
    uri: str
    artifacts: str


class TopLevel(BaseModel):
    """The top-level keys of params.yaml that no package owns (the blocks are checked by theirs).

    Each is checked where present: a params file for one tool (`lvd ui` reads `tracking` only)
    need not hold the others; a stage that reads a missing one fails there, naming it."""

    model_config = ConfigDict(extra="ignore", frozen=True)

    seed: int | None = Field(default=None, ge=0, lt=2**63)
    seeds: list[Annotated[int, Field(ge=0, lt=2**31)]] | None = Field(default=None, min_length=1, max_length=100)
    ablation_seed_count: int | None = Field(default=None, ge=1, le=100)
    domain_names: list[str] | None = Field(default=None, min_length=1)
    variants: list[Literal[VARIANTS]] | None = Field(default=None, min_length=1)
    shard: str | None = None
    tracking: _Tracking | None = None

    @model_validator(mode="after")
    def _distinct(self) -> TopLevel:
        for name in ("seeds", "domain_names", "variants"):
            values = getattr(self, name)
            if values is not None and len(set(values)) != len(values):
                raise ValueError(f"{name} repeats a value: {values}")
        if self.seeds is not None and self.ablation_seed_count is not None and self.ablation_seed_count > len(self.seeds):
            raise ValueError(f"ablation_seed_count is {self.ablation_seed_count}, but seeds has only "
                             f"{len(self.seeds)}: {self.seeds}")
        return self


def check_top_level(cfg: Any) -> TopLevel:
    """Returns params' top-level keys validated; a bad value raises ConfigError naming the key."""
    return validate_block(TopLevel, cfg, "", ConfigError)


def variant_seeds(params: Mapping[str, Any], variant: str) -> list[int]:
    """Returns the seeds that dataset variant `variant` is trained and evaluated with.

    `full` (ours) has every seed of params `seeds`; the ablations (no_llm, no_vlm) have the first
    `ablation_seed_count` of them (all of them where the key is absent). A bad value raises
    ConfigError naming the key.
    """
    top = check_top_level({k: params[k] for k in ("seeds", "ablation_seed_count") if k in params})
    if top.seeds is None:
        raise ConfigError("params.yaml: seeds is missing")
    if variant == FULL or top.ablation_seed_count is None:
        return list(top.seeds)
    return list(top.seeds[:top.ablation_seed_count])


def compose(overrides: Sequence[str] = (), config_dir: str | Path | None = None,
            config_name: str | None = "config") -> DictConfig:
    """Returns conf/config.yaml composed by Hydra with the given overrides (with `config_name`
    None, the overrides alone: `+sampler=heun` composes that group and its defaults only)."""
    from hydra import compose as hydra_compose
    from hydra import initialize_config_dir
    from hydra.errors import HydraException
    from omegaconf.errors import OmegaConfBaseException

    config_dir = Path(config_dir) if config_dir else repo_root() / "conf"
    try:
        with initialize_config_dir(config_dir=str(config_dir.resolve()), version_base=None):
            return hydra_compose(config_name=config_name, overrides=list(overrides))
    except (HydraException, OmegaConfBaseException) as err:
        first = str(err).strip().splitlines()[0] if str(err).strip() else type(err).__name__
        raise ConfigError(f"{config_dir}: cannot compose with {list(overrides)}: {first}") from None


def to_yaml(cfg: DictConfig) -> str:
    header = "# Generated from conf/ by `lvd params --write`; edit conf/, not this file.\n"
    return header + OmegaConf.to_yaml(cfg, resolve=True)


def to_dict(cfg: Any) -> Any:
    """Returns plain Python containers for a DictConfig (or passes other values through)."""
    if isinstance(cfg, DictConfig):
        return OmegaConf.to_container(cfg, resolve=True)
    return cfg


def flatten(d: Any, prefix: str = "") -> dict[str, Any]:
    """Returns {'a.b.c': value} for nested mappings (for MLflow params)."""
    d = to_dict(d)
    out: dict[str, Any] = {}
    if isinstance(d, dict):
        for k, v in d.items():
            out.update(flatten(v, f"{prefix}{k}."))
    else:
        out[prefix[:-1]] = d
    return out


def validate_block(model: Any, block: Any, where: str, error: type[Exception]) -> Any:
    """Returns `block` (a dict or DictConfig) validated by the pydantic `model`; a bad value
    raises `error` with one line naming params.yaml's key, e.g. "params.yaml sim.time_step: ..."."""
    from pydantic import ValidationError

    block = to_dict(block)
    try:
        return model.model_validate(block)
    except ValidationError as err:
        loc, msg = first_error(err)
        loc = ".".join(p for p in (where, loc) if p)
        raise error(f"params.yaml {loc or '(top level)'}: {msg}") from None


def first_error(err: Any) -> tuple[str, str]:
    """Returns the dotted location (e.g. "errors.sloppy") and the message of a pydantic
    ValidationError's first error: what a one-line error about a config names."""
    first = err.errors()[0]
    return ".".join(str(p) for p in first["loc"]), first["msg"]


def validate_choice(models: Mapping[str, type[StrictBlock]], block: Any, where: str, error: type[Exception]) -> Any:
    """Returns `block` validated by the model that its `name` picks among `models` (a block that
    is already one of them as it is); an unknown name or a bad value raises `error` in one line."""
    if isinstance(block, tuple(models.values())):
        return block
    name = block.get("name") if hasattr(block, "get") else None
    if name not in models:
        raise error(f"params.yaml {where}.name: must be one of {list(models)}, got {name!r}")
    return validate_block(models[name], {k: v for k, v in to_dict(block).items() if k != TARGET}, where, error)


# Hydra's key for the class a config group's block builds (conf/vlm/*.yaml, conf/detector/*.yaml, ...).
TARGET = "_target_"


def instantiate(block: Any, where: str, error: type[Exception], *args: Any) -> Any:
    """Returns the object that `block`'s `_target_` names, built by Hydra's instantiate as
    target(settings, *args), where settings is the block without `_target_` (the target validates
    them). A missing or unknown target, or a failure of the target's constructor, raises `error` in
    one line naming params.yaml's key; an LvdError of the constructor is raised as it is."""
    from hydra.errors import InstantiationException
    from hydra.utils import instantiate as hydra_instantiate

    from lvdiffusor.errors import LvdError

    block = to_dict(block) if block is not None else {}
    target = block.get(TARGET) if isinstance(block, dict) else None
    if not isinstance(target, str) or not target:
        raise error(f"params.yaml {where}.{TARGET}: missing; it names the class of the backend (conf/{where}/*.yaml)")
    settings = {k: v for k, v in block.items() if k != TARGET}
    try:
        return hydra_instantiate({TARGET: target}, settings, *args)
    except InstantiationException as err:
        cause = err.__cause__
        if isinstance(cause, LvdError):
            raise cause from None
        reason = " ".join(str(cause if cause is not None else err).split())[:300]
        raise error(f"params.yaml {where}.{TARGET}: {target}: {reason or type(cause).__name__}") from None


def compose_group(group: str, name: str, config_dir: str | Path | None = None, what: str | None = None) -> dict[str, Any]:
    """Returns conf/GROUP/NAME.yaml composed alone (with its own defaults list), not the whole
    config: a tenth of the time. An unknown name, or no conf/ at all (an installed package), is
    one ConfigError, "unknown WHAT 'name'" (WHAT: `what`, else the group), naming the file."""
    conf = Path(config_dir) if config_dir else repo_root() / "conf"
    path = conf / group / f"{name}.yaml"
    if not name.isidentifier() or not path.is_file():
        known = sorted(p.stem for p in (conf / group).glob("*.yaml") if not p.stem.startswith("_"))
        raise ConfigError(f"unknown {what or group} {name!r}: no conf/{group}/{name}.yaml"
                          + (f" (known: {', '.join(known)})" if known else ""))
    return to_dict(compose([f"+{group}={name}"], conf, config_name=None)[group])


# The dvc.yaml of this code (src/lvdiffusor/config.py -> the checkout's root): a stage's declared
# params belong to the code that reads them, not to the LVD_ROOT it runs on.
CODE_DVC_YAML = Path(__file__).resolve().parents[2] / "dvc.yaml"


def declared_params(stage: str, domain: str | None = None, dvc_yaml: Path | None = None) -> list[str] | None:
    """Returns the params keys dvc.yaml declares for `stage` (a foreach stage's ${item} as `domain`),
    or None where dvc.yaml or the stage is absent (a stage run outside a checkout)."""
    import yaml

    path = dvc_yaml or CODE_DVC_YAML
    if not path.exists():
        return None
    stage_spec = (yaml.safe_load(path.read_text(encoding="utf-8")).get("stages") or {}).get(stage)
    if stage_spec is None:
        return None
    body = stage_spec.get("do", stage_spec)
    keys = [k for entry in body.get("params", []) for k in ([entry] if isinstance(entry, str) else [])]
    return [k.replace("${item}", domain or "") for k in keys]


def stage_params(params: Any, stage: str, domain: str | None = None, drop: Sequence[str] = ()) -> dict[str, Any]:
    """Returns the params that dvc.yaml declares for `stage` (less the keys `drop`), as a nested
    mapping; all of params where dvc.yaml or the stage is absent (a stage run outside a checkout)."""
    keys = declared_params(stage, domain)
    if keys is None:
        return to_dict(params)
    return select_params(params, [k for k in keys if k not in drop])


def select_params(params: Any, keys: Sequence[str]) -> dict[str, Any]:
    """Returns the nested mapping of `params` that holds exactly `keys` (dotted paths); a key that
    params lacks raises ConfigError naming it."""
    missing = object()
    out: dict[str, Any] = {}
    for key in keys:
        value = OmegaConf.select(params, key, default=missing) if OmegaConf.is_config(params) else _select(params, key, missing)
        if value is missing:
            raise ConfigError(f"params: no key {key!r} (declared in dvc.yaml)")
        node = out
        *parents, leaf = key.split(".")
        for part in parents:
            node = node.setdefault(part, {})
        node[leaf] = OmegaConf.to_container(value, resolve=True) if OmegaConf.is_config(value) else value
    return out


def _select(params: Mapping, key: str, missing: Any) -> Any:
    node: Any = params
    for part in key.split("."):
        if not isinstance(node, Mapping) or part not in node:
            return missing
        node = node[part]
    return node
