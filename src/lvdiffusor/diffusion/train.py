"""Training the score network by denoising score matching (paper, Sec. IV-B and appendix).

Adam with a linear warm-up, gradient clipping, EMA weights (used for validation, sampling and
the saved model), a seeded generator for every random draw, a validation loss on fixed noise,
a NaN guard, atomic checkpoints and resume. A `TrainingRun` holds the state; `train_model` runs
one to its end.

Training is a pure function of its inputs: on one machine (its CPU and torch build), the data,
the `model` and `train` blocks and the seed give the same model file, byte for byte, at any load
and with any number of worker processes. The promise is per machine because torch picks its
kernels by the CPU, and kernels of another CPU round differently, so the trajectories part.
Nothing in the file or in the decision to stop depends on the wall clock; the seconds a run took
are reported beside it (`TrainResult.seconds`, the stage's metrics JSON).

Speed: the whole training set is padded once into tensors on the device; a batch is an index
into them, cut to its largest object count (known on the host, so no step syncs with the
device). A round's losses are summed on the device and read once per round.
"""

from __future__ import annotations

import copy
import math
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal

import numpy as np
import torch
from pydantic import BaseModel, ConfigDict, Field
from tqdm.auto import tqdm

from lvdiffusor.diffusion.batching import PaddedScenes
from lvdiffusor.diffusion.loss import DSMLoss
from lvdiffusor.diffusion.model import GoalModel, ModelFileError, interned, new_model, read_model_file, save_model
from lvdiffusor.errors import LvdError
from lvdiffusor.scene import Scene, Workspace


class TrainingDiverged(LvdError, FloatingPointError):
    """The training loss became NaN or infinite."""


class TrainConfigError(LvdError, ValueError):
    """The `train` block of params.yaml holds an unusable value."""


class TrainConfig(BaseModel):
    """The `train` block of params.yaml (conf/train/default.yaml is the one home of its values)."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    lr: float = Field(gt=0.0, le=1.0)
    batch_size: int = Field(ge=1, le=1 << 16)
    # random: each epoch a random permutation cut into batches; by_size: the permutation sorted by
    # object count, so a batch holds scenes of (nearly) one size and pads little (see _epoch_order)
    batching: Literal["random", "by_size"]
    steps: int = Field(ge=1)  # optimizer steps: the budget
    epochs: int = Field(ge=1)
    patience_steps: int = Field(ge=0)  # the plateau: no better val loss for this many steps (0: never)
    warmup_steps: int = Field(ge=0)
    lr_schedule: Literal["constant", "cosine"]  # after the warm-up; cosine decays to 0 at `steps`
    grad_clip: float = Field(gt=0.0)
    # the noise levels of the training steps: log_uniform (t ~ U(eps, 1)) or log_normal (log sigma ~
    # N(log_sigma_mean, log_sigma_std^2), truncated to the SDE's range); validation always log_uniform
    sigma_sampling: Literal["log_uniform", "log_normal"]
    log_sigma_mean: float = Field(ge=-20.0, le=20.0)
    log_sigma_std: float = Field(gt=0.0, le=20.0)
    ema_decay: float = Field(ge=0.0, lt=1.0)
    val_every_steps: int = Field(ge=1)  # one round: this many steps, then one validation
    val_repeats: int = Field(ge=1, le=1000)
    keep_best: bool
    checkpoint_every_s: float = Field(gt=0.0)
    num_threads: int = Field(ge=0, le=1024)  # 0: leave torch's default
    workers: int = Field(ge=0, le=1024)  # stage train's processes, each training one model (0: one per core)

    @classmethod
    def from_mapping(cls, cfg: TrainConfig | Mapping[str, Any]) -> TrainConfig:
        """Returns the validated block; a bad value names params.yaml's key in one line."""
        if isinstance(cfg, TrainConfig):
            return cfg
        from lvdiffusor.config import validate_block

        return validate_block(cls, cfg, "train", TrainConfigError)


@dataclass
class TrainResult:
    """The trained model (EMA weights loaded), its loss curve, and what the run measured."""

    model: GoalModel
    history: list[dict[str, float | None]] = field(default_factory=list)  # one row per round
    metrics: dict[str, float | int | bool | None] = field(default_factory=dict)  # as in the model file
    seconds: float = 0.0  # wall clock of this call (not of earlier runs resumed from)
    round_seconds: list[float] = field(default_factory=list)  # wall clock at the end of each round of this call

    @property
    def timing(self) -> dict[str, float | None]:
        """Returns the wall-clock figures of this call, for the metrics files only."""
        done = self.metrics["steps_this_run"]  # train_model records both
        bs = self.metrics["batch_size"]
        return {"seconds": round(self.seconds, 3),
                "scenes_per_s": round(done * bs / self.seconds, 1) if self.seconds > 0 else None}


class EMA:
    """An exponential moving average of a network's weights (its copy is `module`)."""

    def __init__(self, net: torch.nn.Module, decay: float):
        self.module = copy.deepcopy(net).eval().requires_grad_(False)
        self.decay = float(decay)
        self._ema = list(self.module.parameters())

    def update(self, net: torch.nn.Module) -> None:
        # One foreach kernel: ema <- ema + (1 - decay) (w - ema)
        with torch.no_grad():
            torch._foreach_lerp_(self._ema, [p.detach() for p in net.parameters()], 1.0 - self.decay)

    def state_dict(self) -> dict[str, torch.Tensor]:
        return {k: v.detach().cpu().clone() for k, v in self.module.state_dict().items()}

    def load_state_dict(self, state: Mapping[str, torch.Tensor]) -> None:
        self.module.load_state_dict(state)


RoundCallback = Callable[[dict[str, float | None]], None]


def _encoded(model: GoalModel, scenes: Sequence[Scene] | PaddedScenes) -> PaddedScenes:
    """Returns scenes as the model's padded tensors (on its device), encoding them unless they are."""
    if isinstance(scenes, PaddedScenes):
        return scenes.to(model.device)
    return model.encode(scenes, require_positions=True)


class TrainingRun:
    """The state of one model's training: weights, Adam, EMA, generators, position in the data,
    the loss curve and the best validation so far; `run_round` advances it, `stop_reason` says
    when it is done, `state` / `load_state` make a checkpoint and resume from one."""

    def __init__(self, model: GoalModel, train_scenes: Sequence[Scene] | PaddedScenes,
                 val_scenes: Sequence[Scene] | PaddedScenes, cfg: TrainConfig, seed: int, max_steps: int | None = None):
        """The scenes may come encoded already (a joint model's, each domain by its own binding)."""
        self.model, self.cfg, self.seed = model, cfg, int(seed)
        net, dev = model.score_net, model.device
        self.train = _encoded(model, train_scenes)
        self.val = _encoded(model, val_scenes) if len(val_scenes) else None
        self.loss = DSMLoss(model.sde, eps=model.eps)
        self.train_sigma = ((cfg.log_sigma_mean, cfg.log_sigma_std) if cfg.sigma_sampling == "log_normal"
                            else None)
        self.params = list(net.parameters())
        # fused Adam: one kernel for all parameters; per-step overhead matters at small batches.
        self.opt = torch.optim.Adam(self.params, lr=cfg.lr, fused=True)
        self.ema = EMA(net, cfg.ema_decay)
        self.gen = torch.Generator(device=dev).manual_seed(self.seed)
        self.perm_gen = torch.Generator().manual_seed(self.seed)  # host side: batch indices never touch the device
        self.batch_size = min(cfg.batch_size, len(self.train))
        self.budget = min(cfg.steps, max_steps) if max_steps is not None else cfg.steps
        self.max_steps = max_steps
        self.step = self.epoch = 0
        self.order: np.ndarray | None = None  # this epoch's permutation, and where the next batch starts
        self.cursor = 0
        self.history: list[dict[str, float | None]] = []
        self.best_val, self.best_step, self.best_weights = math.inf, 0, None
        self.val_noise = self._val_noise() if self.val is not None else None

    def _val_noise(self) -> list[tuple[torch.Tensor, torch.Tensor]]:
        # Fixed noise, so the validation loss of two rounds differs only by the weights.
        gen = torch.Generator(device=self.val.x.device).manual_seed(self.seed + 7919)
        return [self.loss.draw(self.val, gen) for _ in range(self.cfg.val_repeats)]

    def _epoch_order(self) -> np.ndarray:
        """Returns the scene indices of a new epoch in batch order: batch k is order[kB:(k+1)B].

        `random`: a random permutation. `by_size`: the permutation stably sorted by object count
        (random within a count), rotated by a random offset, cut into full batches whose order is
        shuffled, and the remainder last. Every scene is seen once per epoch either way, so the
        expected gradient is the same; a batch of one size pads to its own count rather than to the
        largest in the batch, which costs about 1.5x fewer FLOPs per step (the messages are O(N^2)).
        The rotation puts a random window of sizes into the short batch, not always the largest.
        """
        n = len(self.train)
        perm = torch.randperm(n, generator=self.perm_gen).numpy()
        if self.cfg.batching == "random":
            return perm
        order = perm[np.argsort(self.train.counts[perm], kind="stable")]
        order = np.roll(order, -int(torch.randint(n, (1,), generator=self.perm_gen)))
        b = self.batch_size
        full = n // b * b
        batches = order[:full].reshape(-1, b)[torch.randperm(full // b, generator=self.perm_gen).numpy()]
        return np.concatenate([batches.reshape(-1), order[full:]])

    def _next_batch(self) -> PaddedScenes:
        """Returns the next batch of this epoch's order (the last one may be short)."""
        n = len(self.train)
        if self.order is None:
            self.order = self._epoch_order()
            self.cursor = 0
        idx = self.order[self.cursor:self.cursor + self.batch_size]
        self.cursor += self.batch_size
        if self.cursor >= n:  # this batch ends the epoch
            self.epoch += 1
            self.order = None
        return self.train.take(idx)

    def _optimizer_step(self, batch: PaddedScenes) -> torch.Tensor:
        net = self.model.score_net
        t, z = self.loss.draw(batch, self.gen, self.train_sigma)
        for group in self.opt.param_groups:
            group["lr"] = self.learning_rate()
        loss = self.loss(net, batch, t, z)
        self.opt.zero_grad(set_to_none=True)
        loss.backward()
        torch.nn.utils.clip_grad_norm_(self.params, self.cfg.grad_clip, foreach=True)
        self.opt.step()
        self.ema.update(net)
        self.step += 1
        return loss.detach()

    def learning_rate(self) -> float:
        """Returns the learning rate of the next step: linear warm-up, then constant or a cosine to 0 at `steps`."""
        cfg = self.cfg
        warm = min(1.0, (self.step + 1) / max(cfg.warmup_steps, 1))
        if cfg.lr_schedule == "constant" or self.step < cfg.warmup_steps:
            return cfg.lr * warm
        done = (self.step - cfg.warmup_steps) / max(cfg.steps - cfg.warmup_steps, 1)
        return cfg.lr * 0.5 * (1.0 + math.cos(math.pi * min(done, 1.0)))

    def validate(self) -> float | None:
        """Returns the validation loss of the EMA weights on the fixed noise (None without val scenes)."""
        if self.val_noise is None:
            return None
        with torch.no_grad():
            return float(torch.stack([self.loss(self.ema.module, self.val, t, z) for t, z in self.val_noise]).mean())

    def run_round(self) -> dict[str, float | None]:
        """Returns the loss-curve row after `val_every_steps` steps (fewer at the budget) and a validation."""
        self.model.score_net.train()
        total = torch.zeros((), device=self.model.device)  # summed on the device: one read per round
        n = 0
        while n < self.cfg.val_every_steps and self.step < self.budget and self.epoch < self.cfg.epochs:
            total += self._optimizer_step(self._next_batch())
            n += 1
        train_loss = float(total) / max(n, 1)
        if not math.isfinite(train_loss):
            raise TrainingDiverged(
                f"training of {self.model.domain} diverged: the loss is {train_loss} at step {self.step}; "
                f"lower train.lr or train.grad_clip, or check the dataset for extreme values")
        val_loss = self.validate()
        if val_loss is not None and val_loss < self.best_val:
            self.best_val, self.best_step, self.best_weights = val_loss, self.step, self.ema.state_dict()
        row = {"step": self.step, "epoch": self.epoch, "train_loss": train_loss, "val_loss": val_loss}
        self.history.append(row)
        return row

    def stop_reason(self) -> str | None:
        """Returns why training is over (steps, max_steps, epochs, plateau), or None."""
        if self.step >= self.budget:
            return "max_steps" if self.max_steps is not None and self.step >= self.max_steps else "steps"
        if self.epoch >= self.cfg.epochs:
            return "epochs"
        if self.cfg.patience_steps and self.val is not None and self.step - self.best_step >= self.cfg.patience_steps:
            return "plateau"
        return None

    def saved_weights(self) -> dict[str, torch.Tensor]:
        """Returns the EMA weights of the best validation loss (keep_best), else the latest EMA weights."""
        return self.best_weights if (self.cfg.keep_best and self.best_weights is not None) else self.ema.state_dict()

    def metrics(self, stopped: str | None) -> dict[str, float | int | bool | str | None]:
        """Returns what the model file records of this training (no wall-clock figures)."""
        keep = self.cfg.keep_best and self.best_weights is not None
        last = self.history[-1] if self.history else {}
        return {
            "train_loss": last.get("train_loss"),
            "val_loss": self.best_val if keep else last.get("val_loss"),
            "final_val_loss": last.get("val_loss"),
            "best_step": self.best_step if keep else self.step,
            "epochs": self.epoch,
            "steps": self.step,
            "batch_size": self.batch_size,
            "parameters": sum(p.numel() for p in self.params),
            "train_scenes": len(self.train),
            "val_scenes": len(self.val) if self.val is not None else 0,
            "stopped_by": stopped,
        }

    def state(self) -> dict[str, Any]:
        """Returns the training state a checkpoint holds (plain values and tensors)."""
        return {
            "net": {k: v.detach().cpu().clone() for k, v in self.model.score_net.state_dict().items()},
            "ema": self.ema.state_dict(),
            "optimizer": self.opt.state_dict(),
            "generator": self.gen.get_state(),
            "perm_generator": self.perm_gen.get_state(),
            "order": torch.from_numpy(self.order.copy()) if self.order is not None else None,
            "cursor": self.cursor, "epoch": self.epoch, "step": self.step, "history": self.history,
            "best_val": self.best_val, "best_step": self.best_step, "best_weights": self.best_weights,
            "train_config": self.cfg.model_dump(exclude={"workers"}), "seed": self.seed,
        }

    def load_state(self, state: Mapping[str, Any], source: str) -> None:
        """Continues from a checkpoint's training state; ModelFileError names `source` when it does not fit."""
        saved = state.get("train_config", {})
        if (saved.get("batch_size") != self.cfg.batch_size or saved.get("batching") != self.cfg.batching
                or int(state.get("seed", -1)) != self.seed):
            raise ModelFileError(f"{source}: was trained with another batch size, batching or seed; resume needs the same")
        self.model.score_net.load_state_dict(state["net"])
        self.ema.load_state_dict(state["ema"])
        self.opt.load_state_dict(interned(state["optimizer"]))
        self.gen.set_state(state["generator"].cpu())
        self.perm_gen.set_state(state["perm_generator"].cpu())
        self.order = state["order"].numpy() if state.get("order") is not None else None
        self.cursor, self.epoch, self.step = int(state["cursor"]), int(state["epoch"]), int(state["step"])
        self.history = interned([dict(h) for h in state["history"]])
        self.best_val, self.best_step = float(state["best_val"]), int(state["best_step"])
        self.best_weights = state.get("best_weights")

    def checkpoint(self, path: str | Path, stopped: str | None) -> None:
        """Writes the model file atomically: the weights to sample with, the metrics, the training
        state, and, before the end (`stopped` None), the unfinished {step, steps} that makes
        load_model refuse it; the file of the end has no such key."""
        self.model.metrics = self.metrics(stopped)
        self.model.unfinished = {"step": self.step, "steps": self.budget} if stopped is None else None
        save_model(path, self.model, weights=self.saved_weights(), train_state=self.state())


def train_model(
    train_scenes: Sequence[Scene],
    val_scenes: Sequence[Scene],
    *,
    domain: str,
    categories: Sequence[str],
    workspace: Workspace,
    max_objects: int,
    model_cfg: Mapping[str, Any],
    train_cfg: TrainConfig | Mapping[str, Any],
    seed: int,
    out_path: str | Path | None = None,
    resume: bool = False,
    device: torch.device | str | None = None,
    on_round: RoundCallback | None = None,
    max_steps: int | None = None,
    stacking: Mapping[str, str] | None = None,
    symmetries: Mapping[str, str] | None = None,
) -> TrainResult:
    """Returns the trained model after DSM training on `train_scenes`, validated on `val_scenes`.

    Rounds of `val_every_steps` steps, each ending in one validation of the EMA weights on fixed
    noise and one row of the loss curve, run until `steps` optimizer steps, `epochs` epochs, or
    the plateau (no better validation loss for `patience_steps` steps), whichever comes first.
    With `keep_best` the model keeps the EMA weights of the best validation loss. Checkpoints go
    to `out_path` (atomically) every `checkpoint_every_s` seconds and at the end; `resume`
    continues from the training state there. `max_steps` stops early (tests, benchmarks).
    `stacking` and `symmetries` are the domain's, which the model file records (a model with an
    orientation needs every category's symmetry).
    """
    cfg = TrainConfig.from_mapping(train_cfg)
    if cfg.num_threads > 0:
        torch.set_num_threads(cfg.num_threads)
    torch.manual_seed(seed)
    model = new_model(domain, categories, workspace, max_objects, model_cfg, device, stacking, symmetries)
    return fit(model, train_scenes, val_scenes, cfg, seed, out_path, resume, on_round, max_steps)


def train_joint(
    splits: Mapping[str, tuple[Sequence[Scene], Sequence[Scene]]],
    domains: Sequence[Any],
    *,
    conditioning: str,
    function_dim: int,
    hand: str,
    model_cfg: Mapping[str, Any],
    train_cfg: TrainConfig | Mapping[str, Any],
    seed: int,
    out_path: str | Path | None = None,
    resume: bool = False,
    device: torch.device | str | None = None,
    on_round: RoundCallback | None = None,
    max_steps: int | None = None,
) -> TrainResult:
    """Returns one model of many functions (issue 32), trained like train_model on the (train, val)
    scenes of every domain of `domains` (lvdiffusor.domains.Domain) in `splits`.

    The vocabulary is the union of the domains' (lvdiffusor.functions.JointVocabulary); each
    scene is normalised by its own domain's workspace and carries its domain's function (the
    scenario and the user's hand) and workspace size, which the network reads by `conditioning`
    (film or tokens, embedded in `function_dim` values), the hand as `hand` says
    (lvdiffusor.diffusion.joint.HANDS: a token, a mirror of the frame, or both). The model file's workspace and object
    limit are the largest of the domains'; a sample draws under a domain's own (GoalModel.for_domain).
    """
    from lvdiffusor.diffusion.batching import concat_padded
    from lvdiffusor.diffusion.joint import JOINT, function_block
    from lvdiffusor.diffusion.pose import symmetries_of
    from lvdiffusor.functions import JointVocabulary

    cfg = TrainConfig.from_mapping(train_cfg)
    if cfg.num_threads > 0:
        torch.set_num_threads(cfg.num_threads)
    missing = [d.name for d in domains if d.name not in splits]
    if missing:
        raise ValueError(f"the joint model's domains {missing} have no scenes")
    vocab = JointVocabulary.of(domains)
    symmetries = {c: s for d in domains for c, s in symmetries_of(d).items()}
    envelope = Workspace(max(float(d.ws.width) for d in domains), max(float(d.ws.height) for d in domains))
    torch.manual_seed(seed)
    model = new_model(JOINT, vocab.categories, envelope, max(int(d.max_objects) for d in domains), model_cfg, device,
                      {}, symmetries, function_block(domains, conditioning, function_dim, hand))
    train = concat_padded([model.for_trained(d.name).encode(splits[d.name][0], require_positions=True)
                           for d in domains])
    val = [model.for_trained(d.name).encode(splits[d.name][1], require_positions=True)
           for d in domains if splits[d.name][1]]
    return fit(model, train, concat_padded(val) if val else [], cfg, seed, out_path, resume, on_round, max_steps)


def fit(model: GoalModel, train_scenes: Sequence[Scene] | PaddedScenes, val_scenes: Sequence[Scene] | PaddedScenes,
        cfg: TrainConfig, seed: int, out_path: str | Path | None = None, resume: bool = False,
        on_round: RoundCallback | None = None, max_steps: int | None = None) -> TrainResult:
    """Returns the result of training a new model (train_model, train_joint) to its end."""
    domain = model.domain
    run = TrainingRun(model, train_scenes, val_scenes, cfg, seed, max_steps)
    if resume:
        if out_path is None or not Path(out_path).exists():
            raise ModelFileError(f"{out_path}: nothing to resume from")
        rec = read_model_file(out_path, device=model.device)
        if rec.get("train_state") is None:
            raise ModelFileError(f"{out_path}: holds no training state to resume from")
        if dict(rec["model"]) != dict(model.model_cfg):
            raise ModelFileError(f"{out_path}: was trained with model config {rec['model']}, not {dict(model.model_cfg)}")
        if rec.get("function") != model.function:
            raise ModelFileError(f"{out_path}: was trained for other functions (its `function` block differs); "
                                 f"resume needs the same")
        run.load_state(rec["train_state"], str(out_path))
    start_step = run.step
    started = last_checkpoint = time.perf_counter()
    round_seconds = []
    bar = tqdm(total=run.budget, initial=run.step, desc=f"train {domain}", unit="step", disable=None)
    stopped = run.stop_reason()
    while stopped is None:
        before = run.step
        row = run.run_round()
        round_seconds.append(time.perf_counter() - started)
        stopped = run.stop_reason()
        bar.update(run.step - before)
        val = row["val_loss"]
        bar.set_postfix(loss=f"{row['train_loss']:.3f}", val=f"{val:.3f}" if val is not None else "-")
        if on_round is not None:
            on_round(row)
        if stopped is None and out_path is not None and time.perf_counter() - last_checkpoint >= cfg.checkpoint_every_s:
            run.checkpoint(out_path, None)
            last_checkpoint = time.perf_counter()
    bar.close()
    seconds = time.perf_counter() - started
    if out_path is not None:
        run.checkpoint(out_path, stopped)
    model.metrics = run.metrics(stopped)
    # From here on the network holds the weights used for sampling (EMA; the best if keep_best).
    model.score_net.load_state_dict(run.saved_weights())
    model.score_net.eval()
    metrics = {**model.metrics, "steps_this_run": run.step - start_step}
    return TrainResult(model, run.history, metrics, seconds, round_seconds)
