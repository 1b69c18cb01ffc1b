"""Training the score network by denoising score matching (paper, Sec. IV-B and appendix).

Adam with a linear warm-up, gradient clipping, EMA weights (used for validation, sampling and
the saved model), a seeded generator for every random draw, a validation loss on fixed noise,
a NaN guard, a wall-clock cap, atomic checkpoints and resume.

Speed: the whole training set is padded once into tensors on the device; a batch is an index
into them, cut to its largest object count (known on the host, so no step syncs with the
device). The epoch's losses are summed on the device and read once per epoch.
"""

from __future__ import annotations

import copy
import math
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Mapping, Sequence

import numpy as np
import torch
from tqdm.auto import tqdm

from lvdiffusor.diffusion.batching import PaddedScenes
from lvdiffusor.diffusion.loss import DSMLoss
from lvdiffusor.diffusion.model import GoalModel, ModelFileError, new_model, read_model_file, save_model
from lvdiffusor.errors import LvdError
from lvdiffusor.scene import Scene, Workspace


class TrainingDiverged(LvdError, FloatingPointError):
    """The training loss became NaN or infinite."""


@dataclass(frozen=True)
class TrainConfig:
    """The `train` block of params.yaml."""

    lr: float = 2e-4
    batch_size: int = 16
    epochs: int = 200
    warmup_steps: int = 200
    grad_clip: float = 1.0
    ema_decay: float = 0.999
    val_every: int = 1
    val_repeats: int = 4
    max_minutes: float = 3.0
    checkpoint_every: int = 25
    num_threads: int = 0  # 0: leave torch's default

    @classmethod
    def from_mapping(cls, cfg: Mapping[str, Any]) -> "TrainConfig":
        known = set(cls.__dataclass_fields__)
        unknown = sorted(set(cfg) - known)
        if unknown:
            raise LvdError(f"params.yaml train: unknown keys {unknown}")
        return cls(**dict(cfg))


@dataclass
class TrainResult:
    """The trained model (EMA weights loaded) and what the run measured."""

    model: GoalModel
    history: list[dict[str, float | None]] = field(default_factory=list)
    metrics: dict[str, float | int | bool | None] = field(default_factory=dict)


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


EpochCallback = Callable[[dict[str, float | None]], None]


def _val_noise(val: PaddedScenes, loss: DSMLoss, repeats: int, seed: int) -> list[tuple[torch.Tensor, torch.Tensor]]:
    # Fixed noise, so the validation loss of two epochs differs only by the weights.
    gen = torch.Generator(device=val.x.device).manual_seed(seed + 7919)
    return [loss.draw(val, gen) for _ in range(repeats)]


def _validate(net: torch.nn.Module, val: PaddedScenes, loss: DSMLoss, noise) -> float:
    with torch.no_grad():
        return float(torch.stack([loss(net, val, t, z) for t, z in noise]).mean())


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
    seed: int = 0,
    out_path: str | Path | None = None,
    resume: bool = False,
    device: torch.device | str | None = None,
    on_epoch: EpochCallback | None = None,
    max_steps: int | None = None,
) -> TrainResult:
    """Returns the trained model after DSM training on `train_scenes`, validated on `val_scenes`.

    Checkpoints go to `out_path` (atomically) every `checkpoint_every` epochs and at the end;
    `resume` continues from the train_state in `out_path`. `max_steps` stops early (tests).
    """
    cfg = train_cfg if isinstance(train_cfg, TrainConfig) else TrainConfig.from_mapping(train_cfg)
    if cfg.num_threads > 0:
        torch.set_num_threads(cfg.num_threads)
    torch.manual_seed(seed)
    model = new_model(domain, categories, workspace, max_objects, model_cfg, device)
    net, dev = model.score_net, model.device
    train = model.encode(train_scenes, require_positions=True)
    val = model.encode(val_scenes, require_positions=True) if val_scenes else None
    loss_fn = DSMLoss(model.sde, model.eps)

    params = [p for p in net.parameters()]
    # fused Adam: one kernel for all parameters; per-step overhead matters at batch 16.
    opt = torch.optim.Adam(params, lr=cfg.lr, fused=True)
    ema = EMA(net, cfg.ema_decay)
    gen = torch.Generator(device=dev).manual_seed(seed)
    perm_gen = torch.Generator().manual_seed(seed)  # host side: batch indices never touch the device
    epoch, step, elapsed, history = 0, 0, 0.0, []

    if resume:
        if out_path is None or not Path(out_path).exists():
            raise ModelFileError(f"{out_path}: nothing to resume from")
        rec = read_model_file(out_path, device=dev)
        state, rec_model = rec.get("train_state"), rec["model"]
        if state is None:
            raise ModelFileError(f"{out_path}: holds no training state to resume from")
        if dict(rec_model) != dict(model.model_cfg):
            raise ModelFileError(f"{out_path}: was trained with model config {rec_model}, not {dict(model.model_cfg)}")
        net.load_state_dict(state["net"])
        ema.load_state_dict(state["ema"])
        opt.load_state_dict(state["optimizer"])
        gen.set_state(state["generator"].cpu())
        perm_gen.set_state(state["perm_generator"].cpu())
        epoch, step, elapsed = int(state["epoch"]), int(state["step"]), float(state["elapsed"])
        history = [dict(h) for h in state["history"]]

    val_noise = _val_noise(val, loss_fn, cfg.val_repeats, seed) if val is not None else None
    n_train = len(train)
    bs = min(cfg.batch_size, n_train)

    def checkpoint(final: bool) -> None:
        if out_path is None:
            return
        state = {
            "net": {k: v.detach().cpu().clone() for k, v in net.state_dict().items()},
            "ema": ema.state_dict(),
            "optimizer": opt.state_dict(),
            "generator": gen.get_state(),
            "perm_generator": perm_gen.get_state(),
            "epoch": epoch, "step": step, "elapsed": elapsed, "history": history,
            "train_config": dict(cfg.__dict__), "seed": int(seed), "final": bool(final),
        }
        save_model(out_path, model, weights=ema.state_dict(), train_state=state)

    started = time.perf_counter() - elapsed
    bar = tqdm(total=cfg.epochs, initial=epoch, desc=f"train {domain}", unit="epoch", disable=None)
    stopped = "epochs"
    while epoch < cfg.epochs:
        net.train()
        order = torch.randperm(n_train, generator=perm_gen).numpy()
        total = torch.zeros((), device=dev)
        steps_this_epoch = 0
        for k in range(0, n_train, bs):
            batch = train.take(order[k:k + bs])
            t, z = loss_fn.draw(batch, gen)
            for group in opt.param_groups:
                group["lr"] = cfg.lr * min(1.0, (step + 1) / max(cfg.warmup_steps, 1))
            loss = loss_fn(net, batch, t, z)
            opt.zero_grad(set_to_none=True)
            loss.backward()
            torch.nn.utils.clip_grad_norm_(params, cfg.grad_clip, foreach=True)
            opt.step()
            ema.update(net)
            total += loss.detach()
            step += 1
            steps_this_epoch += 1
            if max_steps is not None and step >= max_steps:
                break
        epoch += 1
        train_loss = float(total) / max(steps_this_epoch, 1)
        if not math.isfinite(train_loss):
            raise TrainingDiverged(
                f"training of {domain} diverged: the loss is {train_loss} in epoch {epoch} (step {step}); "
                f"lower train.lr or train.grad_clip, or check the dataset for extreme values"
            )
        val_loss = None
        if val_noise is not None and (epoch % max(cfg.val_every, 1) == 0 or epoch == cfg.epochs):
            val_loss = _validate(ema.module, val, loss_fn, val_noise)
        elapsed = time.perf_counter() - started
        row = {"epoch": epoch, "train_loss": train_loss, "val_loss": val_loss, "step": step, "seconds": elapsed}
        history.append(row)
        if on_epoch is not None:
            on_epoch(row)
        bar.update(1)
        bar.set_postfix(loss=f"{train_loss:.3f}", val=f"{val_loss:.3f}" if val_loss is not None else "-")
        if max_steps is not None and step >= max_steps:
            stopped = "max_steps"
            break
        if elapsed >= cfg.max_minutes * 60.0:
            stopped = "max_minutes"
            break
        if out_path is not None and epoch % max(cfg.checkpoint_every, 1) == 0:
            checkpoint(final=False)
    bar.close()

    last_val = next((h["val_loss"] for h in reversed(history) if h["val_loss"] is not None), None)
    model.metrics = {
        "train_loss": history[-1]["train_loss"] if history else None,
        "val_loss": last_val,
        "epochs": epoch,
        "steps": step,
        "seconds": round(elapsed, 3),
        "scenes_per_s": round(step * bs / elapsed, 1) if elapsed > 0 else None,
        "parameters": sum(p.numel() for p in net.parameters()),
        "train_scenes": n_train,
        "val_scenes": len(val) if val is not None else 0,
        "stopped_by": stopped,
    }
    checkpoint(final=True)
    # From here on the network holds the EMA weights: the ones used for sampling.
    model.score_net.load_state_dict(ema.state_dict())
    model.score_net.eval()
    return TrainResult(model, history, dict(model.metrics))
