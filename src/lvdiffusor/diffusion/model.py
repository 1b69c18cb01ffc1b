"""The model file: a self-describing checkpoint of a trained goal model.

One `torch.save`d dict of plain values and tensors, so that `torch.load(weights_only=True)`
reads it without unpickling code:

    format, version, domain, categories (the vocabulary; index = embedding row),
    workspace [width, height], max_objects, stacking {object: support} (the pairs that may
    overlap, which collision guidance exempts), symmetries {category: full | pi | none} (the
    symmetry order of each category's yaw), normalisation {half_extent},
    model (the model config: network sizes, orientation, sigma_min, sigma_max, eps),
    function (None for a model of one domain; a joint model's functions, lvdiffusor.diffusion.joint),
    weights (the EMA weights, used for sampling), metrics, and, while training or for
    `--resume`, train_state (raw weights, optimizer, EMA, generator, epoch, step, history).

A checkpoint written before its training ended also holds unfinished {step, steps} (where the
training stood, and the step it runs to); the file of a finished training has no such key (it is
the bytes it was before there was one). `load_model` refuses an unfinished file, in one line
naming the `lvd train --resume` that finishes it, unless `allow_unfinished`; so does it a
checkpoint of the code before the key (metrics.stopped_by None beside a train_state).

Written atomically (temp file, then rename).
"""

from __future__ import annotations

import pickle
import re
import sys
import zipfile
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from io import BytesIO
from pathlib import Path
from typing import Annotated, Any, Literal

import torch
from pydantic import BaseModel, ConfigDict, Field, ValidationError

from lvdiffusor.config import first_error
from lvdiffusor.diffusion.batching import PaddedScenes, pad_scenes
from lvdiffusor.diffusion.config import DiffusionConfigError
from lvdiffusor.diffusion.joint import Binding, JointModelError, bind, bind_trained, check_block, condition_of
from lvdiffusor.diffusion.pose import ORDERS, ORIENTATIONS, symmetry_orders
from lvdiffusor.diffusion.score_net import GraphScoreNet
from lvdiffusor.diffusion.sde import VESDE
from lvdiffusor.errors import LvdError
from lvdiffusor.io import write_bytes
from lvdiffusor.names import VARIANTS
from lvdiffusor.scene import Scene, Workspace

FORMAT = "lvdiffusor.goal_model"
# 2: the domain's stacking pairs, for collision guidance; 3: the orientation (the yaw in the state)
# and each category's symmetry; 4: the function block (a joint model's functions, None otherwise)
VERSION = 4
NET_KEYS = ("hidden", "category_embedding", "time_embedding", "fourier_scale", "sigma_data", "layers",
            "attention_heads", "orientation")
# The keys of the `model` block that building and sampling a model read: every one required (the
# values live in conf/model/ and in the model file, not here).
MODEL_KEYS = ("sigma_min", "sigma_max", "eps", *NET_KEYS)


UNFINISHED = "unfinished"  # the key of a checkpoint written before its training ended: {step, steps}


class ModelFileError(LvdError, ValueError):
    """A model file is missing, truncated or not a goal model."""


class UnfinishedModelError(ModelFileError):
    """A model file is the checkpoint of a training that has not ended (killed, or still running)."""


def default_device() -> torch.device:
    """Returns CUDA when there is one, else the CPU."""
    return torch.device("cuda" if torch.cuda.is_available() else "cpu")


def model_value(model_cfg: Mapping[str, Any], key: str) -> Any:
    """Returns `key` of a model config; DiffusionConfigError names params.yaml's key where it is missing."""
    try:
        return model_cfg[key]
    except KeyError:
        raise DiffusionConfigError(f"params.yaml model.{key}: Field required (conf/model/ sets it)") from None


def build_sde(model_cfg: Mapping[str, Any]) -> VESDE:
    """Returns the VE SDE of a model config."""
    return VESDE(sigma_min=float(model_value(model_cfg, "sigma_min")),
                 sigma_max=float(model_value(model_cfg, "sigma_max")))


def build_score_net(model_cfg: Mapping[str, Any], num_categories: int, sde: VESDE,
                    orders: torch.Tensor | None = None, function: Mapping[str, Any] | None = None) -> GraphScoreNet:
    """Returns a freshly initialised score network of a model config (`orders`: each category's
    symmetry order, which a model with an orientation needs; `function`: a joint model's block)."""
    return GraphScoreNet(num_categories, sde.sigma, orders=orders,
                         function=condition_of(function) if function is not None else None,
                         **{k: model_value(model_cfg, k) for k in NET_KEYS})


@dataclass
class GoalModel:
    """A trained score network with everything needed to sample goals for its domain."""

    score_net: GraphScoreNet
    sde: VESDE
    domain: str
    categories: list[str]
    workspace: Workspace
    max_objects: int
    model_cfg: dict
    stacking: dict[str, str] = field(default_factory=dict)
    device: torch.device = field(default_factory=default_device)
    metrics: dict = field(default_factory=dict)
    # {step, steps} while this is a checkpoint written before its training ended; None: finished
    unfinished: dict | None = None
    symmetries: dict[str, str] = field(default_factory=dict)  # category -> full | pi | none
    # A joint model's function block (lvdiffusor.diffusion.joint), None for a model of one domain,
    # and, once bound to a domain (for_domain), that domain's Binding.
    function: dict | None = None
    binding: Binding | None = None

    @property
    def joint(self) -> bool:
        """Whether this is a model of many functions (it samples once bound to one)."""
        return self.function is not None

    def for_domain(self, domain: Any) -> GoalModel:
        """Returns this joint model as a model of `domain` (lvdiffusor.domains.Domain): conditioned
        on its function, with its workspace, object limit and stacking pairs. Its categories must be
        the model's, with the same symmetries; JointModelError names what does not fit."""
        from lvdiffusor.diffusion.pose import symmetries_of
        from lvdiffusor.functions import Function

        if self.function is None:
            raise JointModelError(f"model of domain {self.domain!r}: not a joint model, so it cannot be bound to "
                                  f"{domain.name!r}")
        for category, symmetry in symmetries_of(domain).items():
            if category not in self.categories:
                raise JointModelError(f"domain {domain.name!r}: the joint model has no category {category!r}")
            if self.symmetries.get(category) != symmetry and self.orientation != "none":
                raise JointModelError(f"domain {domain.name!r}: category {category!r} has symmetry {symmetry}, "
                                      f"the joint model's {self.symmetries.get(category)}")
        binding = bind(self.function, domain.name, Function.of_domain(domain), domain.ws, domain.max_objects,
                       domain.stacking)
        return self.bound(binding)

    def for_trained(self, name: str) -> GoalModel:
        """Returns this joint model as a model of one of the domains it trained on (from its file alone)."""
        if self.function is None:
            raise JointModelError(f"model of domain {self.domain!r}: not a joint model")
        return self.bound(bind_trained(self.function, name))

    def bound(self, binding: Binding) -> GoalModel:
        """Returns a view of this joint model that samples under `binding` (the network is shared)."""
        from dataclasses import replace

        return replace(self, domain=binding.name, workspace=binding.workspace, max_objects=binding.max_objects,
                       stacking=dict(binding.stacking), binding=binding)

    @property
    def eps(self) -> float:
        """The SDE's smallest time (model.eps): the loss draws t from [eps, 1], the ODE ends there."""
        return float(model_value(self.model_cfg, "eps"))

    @property
    def half_extent(self) -> list[float]:
        return [float(v) for v in self.workspace.half_extent]

    @property
    def orientation(self) -> str:
        """How the state holds the yaw (model.orientation; none: positions only)."""
        return str(model_value(self.model_cfg, "orientation"))

    @property
    def orders(self) -> list[int]:
        """The symmetry order of each category (lvdiffusor.diffusion.pose.ORDERS; `none` where the
        file names no symmetry, as a position-only model's may not)."""
        return [ORDERS[self.symmetries.get(c, "none")] for c in self.categories]

    def encode(self, scenes: Sequence[Scene], require_positions: bool = False) -> PaddedScenes:
        """Returns the scenes checked, normalised and padded, on the model's device; a joint model's
        with its binding's function (an unbound one refuses: it does not know which function)."""
        if self.function is not None:
            if self.binding is None:
                raise JointModelError(f"{self.domain} model: a joint model draws goals under a function; "
                                      f"bind it to a domain first (GoalModel.for_domain)")
            self.binding.check(scenes)
        padded = pad_scenes(scenes, self.categories, self.half_extent, self.max_objects,
                            require_positions, orientation=self.orientation, orders=self.orders)
        if self.binding is not None:
            ws = [float(self.workspace.width), float(self.workspace.height)]
            flips = None if self.binding.mirror is None else [self.binding.mirror] * len(padded)
            padded = padded.with_function([self.binding.tokens] * len(padded), [ws] * len(padded), flips)
        return padded.to(self.device)

    def record(self, weights: Mapping[str, torch.Tensor] | None = None,
               train_state: Mapping[str, Any] | None = None) -> dict[str, Any]:
        """Returns the dict that the model file holds."""
        state = weights if weights is not None else self.score_net.state_dict()
        # Names interned: pickle writes a string once per object, so whether two equal names (a
        # category in `categories` and in `symmetries`, "none" as a symmetry and an orientation)
        # are one object or two would show in the bytes, and a model trained in a worker process
        # would differ from the same model trained in this one.
        rec = {
            "format": FORMAT,
            "version": VERSION,
            "domain": self.domain,
            "categories": interned(list(self.categories)),
            "workspace": [float(self.workspace.width), float(self.workspace.height)],
            "max_objects": int(self.max_objects),
            "stacking": interned(dict(self.stacking)),
            "symmetries": interned(dict(self.symmetries)),
            "normalisation": {"half_extent": self.half_extent},
            "model": interned(dict(self.model_cfg)),
            "function": interned(self.function) if self.function is not None else None,
            "weights": {k: v.detach().cpu().clone() for k, v in state.items()},
            "metrics": dict(self.metrics),
        }
        if self.unfinished is not None:  # only then: a finished file holds no such key
            rec[UNFINISHED] = {"step": int(self.unfinished["step"]), "steps": int(self.unfinished["steps"])}
        if train_state is not None:
            rec["train_state"] = train_state
        return rec


def interned(value: Any) -> Any:
    """Returns `value` with the strings of its dicts, lists and tuples interned (tensors as they are).

    So that equal bytes come of equal models: pickle writes a string once per object and refers
    back to it after, so two equal strings that are one object or two pickle differently.
    """
    if isinstance(value, str):
        return sys.intern(value)
    if type(value) is dict:
        return {interned(k): interned(v) for k, v in value.items()}
    if type(value) in (list, tuple):
        return type(value)(interned(v) for v in value)
    return value


def new_model(domain: str, categories: Sequence[str], workspace: Workspace, max_objects: int,
              model_cfg: Mapping[str, Any], device: torch.device | str | None = None,
              stacking: Mapping[str, str] | None = None,
              symmetries: Mapping[str, str] | None = None,
              function: Mapping[str, Any] | None = None) -> GoalModel:
    """Returns an untrained GoalModel (initialised by the current torch seed); a `model_cfg` that
    lacks one of MODEL_KEYS raises DiffusionConfigError naming it. `symmetries` (category -> full,
    pi or none, the domain's) is required of a model with an orientation, for every category.
    `function` is a joint model's block (lvdiffusor.diffusion.joint.function_block)."""
    cfg = {k: v for k, v in dict(model_cfg).items()}
    for key in MODEL_KEYS:
        model_value(cfg, key)
    if cfg["orientation"] not in ORIENTATIONS:
        raise DiffusionConfigError(f"params.yaml model.orientation: {cfg['orientation']!r} is not one of "
                                   f"{', '.join(ORIENTATIONS)}")
    sym = dict(symmetries or {})
    orders = None
    if cfg["orientation"] != "none":
        missing = [c for c in categories if c not in sym]
        if missing:
            raise DiffusionConfigError(f"model.orientation {cfg['orientation']}: no symmetry for {missing[0]!r} "
                                       f"(the domain's vocabulary names each category's)")
        orders = symmetry_orders(categories, sym.__getitem__)
    sde = build_sde(cfg)
    dev = torch.device(device) if device is not None else default_device()
    if function is not None:
        check_block(function)
    net = build_score_net(cfg, len(categories), sde, orders, function).to(dev)
    return GoalModel(net, sde, domain, list(categories), workspace, int(max_objects), cfg,
                     dict(stacking or {}), dev, symmetries=sym,
                     function=copy_block(function) if function is not None else None)


def copy_block(block: Mapping[str, Any]) -> dict[str, Any]:
    """Returns a deep copy of a function block of plain dicts, lists and values."""
    import copy

    return copy.deepcopy(dict(block))


def save_model(path: str | Path, model: GoalModel, weights: Mapping[str, torch.Tensor] | None = None,
               train_state: Mapping[str, Any] | None = None) -> None:
    """Writes the model file atomically (EMA `weights` if given, else the network's own).

    Serialised in memory, then written: torch.save names the zip's root folder after the file it
    writes (the temp file's random name would make two equal models differ in their bytes), and
    its file writer reports a full disk as a RuntimeError naming no file.
    """
    buffer = BytesIO()
    torch.save(model.record(weights, train_state), buffer)
    write_bytes(path, buffer.getvalue())


def read_model_file(path: str | Path, device: torch.device | str = "cpu") -> dict[str, Any]:
    """Returns the dict of a model file, checked; ModelFileError names the file and what is wrong."""
    path = Path(path)
    if not path.exists():
        raise ModelFileError(f"{path}: model file not found (train it with `lvd train` or `dvc repro`)")
    import warnings

    try:
        with warnings.catch_warnings():  # torch's note on a foreign pickle protocol is for its developers
            warnings.simplefilter("ignore", UserWarning)
            rec = torch.load(path, map_location=device, weights_only=True)
    except Exception as err:  # on a file that is not ours torch fails in many classes (a KeyError, ...)
        text = str(err).strip()
        if isinstance(err, pickle.UnpicklingError) or "weights_only" in text:
            # Not torch's text: it advises `weights_only=False`, which runs whatever code the file holds.
            why = "its pickle holds what no model file does, so the safe loader refused it"
        elif isinstance(err, (RuntimeError, EOFError, zipfile.BadZipFile, OSError, ValueError)) and text:
            why = text.splitlines()[0]
        else:
            why = type(err).__name__
        raise ModelFileError(f"{path}: not a readable model file (truncated or corrupt?): {why}") from None
    if not isinstance(rec, dict) or rec.get("format") != FORMAT:
        raise ModelFileError(f"{path}: not an LVDiffusor goal model file")
    if rec.get("version") != VERSION:
        old = (" (a model of positions only, from before the yaw was in the state: retrain it with "
               "`dvc repro` or `lvd train`)" if rec.get("version") in (1, 2) else
               " (from before model files said which functions they condition on: retrain it with `dvc repro` "
               "or `lvd train`)" if rec.get("version") == 3 else "")
        raise ModelFileError(f"{path}: model file version {rec.get('version')!r}, this code reads {VERSION}{old}")
    for key in ("domain", "categories", "workspace", "max_objects", "stacking", "symmetries", "model", "function",
                "weights"):
        if key not in rec:
            raise ModelFileError(f"{path}: model file lacks {key!r}")
    check_record(rec, path)
    return rec


_Positive = Annotated[float, Field(strict=True, gt=0, allow_inf_nan=False)]
_Count = Annotated[int, Field(strict=True, ge=1)]
# A network this wide would already weigh hundreds of MB (ours is 128): a larger size in a model
# file is damage, and building it first would exhaust the memory before the weights are compared.
_Width = Annotated[int, Field(strict=True, ge=1, le=4096)]
# The time embedding's frequencies are standard normals times this scale, in float32: past about
# 3e38 they overflow (a Python int of 10**300 cannot even be multiplied in), and long before that
# sin and cos of them are noise. Ours is 16; a scale above this in a model file is damage.
MAX_FOURIER_SCALE = 1e4


class _ModelConfig(BaseModel):
    """What the model file's `model` config must hold for an SDE and a network to be built: every
    key of MODEL_KEYS (train writes the whole validated `model` block)."""

    model_config = ConfigDict(extra="allow")
    sigma_min: _Positive
    sigma_max: _Positive
    eps: Annotated[float, Field(strict=True, gt=0, lt=1)]
    hidden: _Width
    category_embedding: _Width
    time_embedding: _Width
    fourier_scale: Annotated[float, Field(strict=True, gt=0, le=MAX_FOURIER_SCALE, allow_inf_nan=False)]
    sigma_data: _Positive
    layers: Annotated[int, Field(strict=True, ge=2, le=16)]
    attention_heads: Annotated[int, Field(strict=True, ge=0, le=64)]
    orientation: Literal["none", "embedded", "wrapped"]


class _Header(BaseModel):
    """The plain fields of a model file, checked before anything is built from them."""

    model_config = ConfigDict(extra="allow")
    domain: Annotated[str, Field(strict=True, min_length=1)]
    categories: Annotated[list[Annotated[str, Field(strict=True, min_length=1)]], Field(min_length=1)]
    workspace: tuple[_Positive, _Positive]
    max_objects: _Count
    symmetries: dict[Annotated[str, Field(strict=True)], Literal["full", "pi", "none"]]
    model: _ModelConfig


def check_record(rec: Mapping[str, Any], source: str | Path = "model") -> None:
    """Raises ModelFileError naming the file and the field of a model-file dict that cannot be used.

    A file can load and still be unusable: a workspace that is not two positive sizes, an SDE
    without sigma_min, weights with NaN or inf (a diverged training run) that would give NaN goals.
    """
    try:
        header = _Header.model_validate(dict(rec))
    except ValidationError as err:
        field_name, message = first_error(err)
        raise ModelFileError(f"{source}: model file field {field_name!r}: {message}") from None
    if not header.model.sigma_min < header.model.sigma_max:
        raise ModelFileError(f"{source}: model file field 'model.sigma_min': {header.model.sigma_min} "
                             f"must be below sigma_max {header.model.sigma_max}")
    if len(set(header.categories)) != len(header.categories):
        raise ModelFileError(f"{source}: model file field 'categories': a category appears twice")
    if header.model.orientation != "none":
        missing = [c for c in header.categories if c not in header.symmetries]
        if missing:
            raise ModelFileError(f"{source}: model file field 'symmetries': no symmetry for {missing[0]!r}, "
                                 f"which a model of orientation {header.model.orientation} needs")
    if rec.get("function") is not None:
        try:
            check_block(rec["function"], source)
        except JointModelError as err:
            raise ModelFileError(str(err)) from None
        unknown = sorted({c for cats in rec["function"]["scenarios"].values() for c in cats} - set(header.categories))
        if unknown:
            raise ModelFileError(f"{source}: model file field 'function.scenarios': {unknown[0]!r} is not in "
                                 f"its categories")
    weights = rec["weights"]
    if not isinstance(weights, Mapping) or not weights:
        raise ModelFileError(f"{source}: model file field 'weights': expected the network's tensors by name")
    for name, value in weights.items():
        # repr: a tensor's name is the file's text, and may hold a newline or a quote
        field_name = f"weights.{name}"
        if not isinstance(value, torch.Tensor):
            raise ModelFileError(f"{source}: model file field {field_name!r}: not a tensor")
        if value.is_floating_point() and not bool(torch.isfinite(value).all()):
            raise ModelFileError(f"{source}: model file field {field_name!r}: holds NaN or infinite values")


def unfinished_of(rec: Mapping[str, Any]) -> dict[str, int] | None:
    """Returns {step, steps} of a model-file dict that is an unfinished checkpoint, None of a finished one.

    A file with the UNFINISHED key is unfinished. So is one written while training by the code
    before that key: a train_state beside metrics whose stopped_by is None (the final save of a
    training always records why it stopped); its step and steps come from the train_state.
    """
    marker = rec.get(UNFINISHED)
    if marker is None:
        state, metrics = rec.get("train_state"), rec.get("metrics")
        if not (isinstance(state, Mapping) and isinstance(metrics, Mapping)
                and "stopped_by" in metrics and metrics["stopped_by"] is None):
            return None
        train_cfg = state.get("train_config")
        marker = {"step": state.get("step"), "steps": train_cfg.get("steps") if isinstance(train_cfg, Mapping) else None}
    if not isinstance(marker, Mapping):
        marker = {}
    return {k: marker[k] if isinstance(marker.get(k), int) else None for k in ("step", "steps")}


def unfinished_note(marker: Mapping[str, Any]) -> str:
    """Returns "an unfinished checkpoint (step S of N)" of an unfinished_of() answer."""
    step, steps = marker.get("step"), marker.get("steps")
    where = f" (step {step} of {steps})" if step is not None and steps is not None else ""
    return f"an unfinished checkpoint{where}"


def resume_hint(rec: Mapping[str, Any], path: str | Path) -> str:
    """Returns how to finish the training of an unfinished model file: the `lvd train --resume` of
    its variant and seed when it lies where that writes (models/D/V/seedS.pt), else the command and
    the file it resumes."""
    path = Path(path)
    domain = rec.get("domain")
    if rec.get("function") is not None:  # a joint model's training starts again from its data
        seed = rec.get("train_state", {}).get("seed") if isinstance(rec.get("train_state"), Mapping) else None
        flag = f" --seed {int(seed)}" if isinstance(seed, int) else ""
        return f"train it again with `dvc repro joint` (or `python stages/joint.py{flag}`)"
    state = rec.get("train_state")
    seed = state.get("seed") if isinstance(state, Mapping) else None
    named = re.fullmatch(r"seed(\d+)\.pt", path.name)
    if named and path.parent.name in VARIANTS and path.parent.parent.name == domain:
        seed_flag = f" --seed {int(named[1])}" if int(named[1]) != 0 else ""
        return f"resume it with `lvd train --domain {domain} --variant {path.parent.name}{seed_flag} --resume`"
    seed_text = str(int(seed)) if isinstance(seed, int) else "S"
    return (f"resume its training with `lvd train --domain {domain} --variant V --seed {seed_text} --resume` "
            f"(it resumes models/{domain}/V/seed{seed_text}.pt)")


def check_finished(rec: Mapping[str, Any], path: str | Path) -> None:
    """Raises UnfinishedModelError when a model-file dict is an unfinished checkpoint: one line,
    "PATH: an unfinished checkpoint (step S of N); resume it with `lvd train ... --resume`"."""
    marker = unfinished_of(rec)
    if marker is not None:
        raise UnfinishedModelError(f"{path}: {unfinished_note(marker)}; {resume_hint(rec, path)}")


def model_from_record(rec: Mapping[str, Any], device: torch.device | str | None = None,
                      source: str = "model") -> GoalModel:
    """Returns the GoalModel of a model-file dict, with its EMA weights loaded, in eval mode."""
    dev = torch.device(device) if device is not None else default_device()
    w, h = rec["workspace"]
    model = new_model(rec["domain"], rec["categories"], Workspace(float(w), float(h)),
                      int(rec["max_objects"]), rec["model"], dev, rec["stacking"], rec["symmetries"],
                      rec.get("function"))
    try:
        model.score_net.load_state_dict(rec["weights"])
    except RuntimeError as err:
        raise ModelFileError(f"{source}: weights do not fit the network its config describes: "
                             f"{str(err).splitlines()[0]}") from None
    orders = getattr(model.score_net, "orders", None)
    if orders is not None and orders.tolist() != model.orders:
        raise ModelFileError(f"{source}: model file field 'weights.orders': the symmetry orders "
                             f"{orders.tolist()} are not those of its symmetries ({model.orders})")
    model.score_net.eval()
    model.metrics = dict(rec.get("metrics", {}))
    model.unfinished = unfinished_of(rec)
    return model


def load_model(path: str | Path, device: torch.device | str | None = None,
               allow_unfinished: bool = False) -> GoalModel:
    """Returns the trained GoalModel stored at `path` (EMA weights), on `device` (default: CUDA if any).

    The checkpoint of a training that has not ended raises UnfinishedModelError naming how to
    resume it, unless `allow_unfinished` (then the model's `unfinished` says where it stood).
    """
    rec = read_model_file(path)
    if not allow_unfinished:
        check_finished(rec, path)
    return model_from_record(rec, device, source=str(path))


