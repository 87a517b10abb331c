"""Training of the trajectory encoder: one straight loop (nanoGPT's train.py is the model).

Per epoch: draw fresh training masks with the epoch's hardening settings, shuffle, and for every
batch forward → loss → backward → clip → Adam step; then the validation loss on fixed masks, early
stopping on it, and the best weights kept. Everything random comes from the seed: Python, NumPy and
torch are seeded, the data order and masks come from one seeded NumPy generator, and torch runs with
deterministic algorithms, so two CPU runs with the same seed give the same losses and weights.
"""

from __future__ import annotations

import copy
import logging
import math
import random
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import asdict, dataclass, field

import numpy as np
import torch

from ped_pipeline.encoder.model import EncoderConfig, EncoderSettings, TrajectoryEncoder
from ped_pipeline.encoder.normalisation import NormalisationSettings
from ped_pipeline.masking import MaskingConfig, MaskingSettings, noise_mask
from ped_pipeline.parameter_model import section
from ped_pipeline.progress import progress

logger = logging.getLogger(__name__)

LOSSES = ("all", "masked")
PRECISIONS = ("float32", "bfloat16")
LR_SCHEDULES = ("constant", "cosine")


@section("train", frozen=False)
class TrainConfig:
    """The optimisation settings of ``train``; defaults are the paper's (docs/method.md §3)."""

    max_epochs: int = 37
    batch_size: int = 256
    learning_rate: float = 5.011e-4
    lr_schedule: str = "constant"  # the paper; "cosine": linear warm-up, then cosine decay
    warmup_steps: int = 0  # optimiser steps of linear warm-up (cosine only)
    min_lr_ratio: float = 0.1  # the cosine ends at learning_rate * min_lr_ratio
    l2_output: float = 0.05  # L2 on the output layer's weight (Zerveas' l2_reg)
    grad_clip: float = 4.0  # max gradient norm; 0 = no clipping
    patience: int = 10  # early stopping on the validation loss; 0 = never stop early
    min_delta: float = 0.0  # a smaller improvement does not count
    loss: str = "all"  # "all" non-padded values (the paper) or "masked" values only (Zerveas)
    seed: int = 1337
    device: str = "auto"  # "auto" = CUDA when present, else CPU
    num_threads: int | None = None  # torch CPU threads; None = torch's default (torch_settings)
    deterministic: bool = True
    precision: str = "float32"  # or "bfloat16" autocast (fast on CPUs with AMX, and on GPUs)
    progress: bool = True

    def __post_init__(self) -> None:
        if self.loss not in LOSSES:
            raise ValueError(f"train.loss={self.loss!r}: expected one of {LOSSES}")
        if self.lr_schedule not in LR_SCHEDULES:
            raise ValueError(
                f"train.lr_schedule={self.lr_schedule!r}: expected one of {LR_SCHEDULES}"
            )
        if self.warmup_steps < 0 or not 0.0 <= self.min_lr_ratio <= 1.0:
            raise ValueError(
                f"train.warmup_steps={self.warmup_steps} must be >= 0 and "
                f"train.min_lr_ratio={self.min_lr_ratio} within [0, 1]"
            )
        if self.precision not in PRECISIONS:
            raise ValueError(f"train.precision={self.precision!r}: expected one of {PRECISIONS}")
        if self.max_epochs < 1 or self.batch_size < 1:
            raise ValueError(
                f"train.max_epochs={self.max_epochs} and batch_size={self.batch_size} must be >= 1"
            )

    def to_dict(self) -> dict:
        return asdict(self)


@section("train", frozen=False)
class TrainSettings(TrainConfig):
    """The whole ``train:`` section: the optimisation settings with the ``masking``,
    ``normalisation`` and ``model`` groups."""

    masking: MaskingSettings = field(default_factory=MaskingSettings)
    normalisation: NormalisationSettings = field(default_factory=NormalisationSettings)
    model: EncoderSettings = field(default_factory=EncoderSettings)


@dataclass
class TrainResult:
    model: TrajectoryEncoder  # the best weights, in eval mode, on the CPU
    history: list[dict]  # one entry per epoch: losses, masking settings, seconds
    best_epoch: int
    best_validation_loss: float
    stopped_early: bool


def resolve_device(device: str) -> torch.device:
    """``auto`` → CUDA when available, else CPU; anything else as torch spells it."""
    if device == "auto":
        return torch.device("cuda" if torch.cuda.is_available() else "cpu")
    return torch.device(device)


@contextmanager
def torch_settings(
    num_threads: int | None, deterministic: bool, device: torch.device
) -> Iterator[None]:
    """Set torch's CPU threads and deterministic mode for the block, then restore them.

    ``num_threads`` None leaves torch's own count: ``OMP_NUM_THREADS`` when set, else the physical
    cores this process may run on (not every core of the machine, which oversubscribes them when
    several processes train at once, e.g. test workers)."""
    threads = torch.get_num_threads()
    was_deterministic = torch.are_deterministic_algorithms_enabled()
    was_warn_only = torch.is_deterministic_algorithms_warn_only_enabled()
    if num_threads:
        torch.set_num_threads(int(num_threads))
    # CUDA's cuBLAS is deterministic only with CUBLAS_WORKSPACE_CONFIG set: warn instead of fail.
    torch.use_deterministic_algorithms(deterministic, warn_only=device.type != "cpu")
    try:
        yield
    finally:
        torch.set_num_threads(threads)
        torch.use_deterministic_algorithms(was_deterministic, warn_only=was_warn_only)


def seed_everything(seed: int) -> np.random.Generator:
    """Seed Python, NumPy's global state and torch; return the generator for order and masks."""
    random.seed(seed)
    np.random.seed(seed % 2**32)
    torch.manual_seed(seed)
    return np.random.default_rng(seed)


def learning_rate_at(step: int, total_steps: int, config: TrainConfig) -> float:
    """The learning rate of optimiser step ``step`` (0-based) of ``total_steps`` (nanoGPT's get_lr)."""
    if config.lr_schedule == "constant":
        return config.learning_rate
    if step < config.warmup_steps:
        return config.learning_rate * (step + 1) / config.warmup_steps
    decay_steps = max(total_steps - config.warmup_steps, 1)
    progress = min((step - config.warmup_steps) / decay_steps, 1.0)
    floor = config.learning_rate * config.min_lr_ratio
    return floor + 0.5 * (1.0 + math.cos(math.pi * progress)) * (config.learning_rate - floor)


def squared_error(
    prediction: torch.Tensor,
    target: torch.Tensor,
    padding: torch.Tensor,
    mask: torch.Tensor,
    loss: str,
) -> tuple[torch.Tensor, torch.Tensor]:
    """Sum of squared errors and number of values counted: every non-padded value (``all``) or
    only the hidden ones (``masked``)."""
    counted = mask if loss == "masked" else (~padding).unsqueeze(-1).expand_as(target)
    weight = counted.to(prediction.dtype)
    return ((prediction - target).square() * weight).sum(), weight.sum()


def _check_inputs(values: np.ndarray, padding: np.ndarray, name: str, model: EncoderConfig) -> None:
    if len(values) == 0:
        raise ValueError(f"the {name} split holds no chunk: cannot train the encoder")
    if values.ndim != 3 or values.shape[1:] != (model.max_len, model.n_features):
        raise ValueError(
            f"{name} chunks have shape {values.shape[1:]} (steps, features); the model "
            f"expects ({model.max_len}, {model.n_features}) (model.max_len, n_features)"
        )
    if padding.shape != values.shape[:2]:
        raise ValueError(
            f"{name} padding shape {padding.shape} does not match values {values.shape}"
        )
    if padding.all(axis=1).any():
        raise ValueError(f"{name} split holds a chunk with no real step")


def validation_loss(
    model: TrajectoryEncoder,
    values: torch.Tensor,
    padding: torch.Tensor,
    masks: torch.Tensor,
    *,
    loss: str,
    batch_size: int,
    autocast: dict,
) -> float:
    """Mean squared error on fixed masks, eval mode, no gradients."""
    model.eval()
    total, count = 0.0, 0.0
    with torch.no_grad():
        for start in range(0, len(values), batch_size):
            x, pad, m = (t[start : start + batch_size] for t in (values, padding, masks))
            with torch.autocast(**autocast):
                prediction = model(x, pad, m)
            sq, n = squared_error(prediction.float(), x, pad, m, loss)
            total, count = total + sq.item(), count + n.item()
    return total / count if count else float("nan")


def train_encoder(
    model_config: EncoderConfig,
    masking: MaskingConfig,
    config: TrainConfig,
    schedule: list[dict],
    *,
    train_values: np.ndarray,
    train_padding: np.ndarray,
    val_values: np.ndarray,
    val_padding: np.ndarray,
    val_masks: np.ndarray,
    on_epoch: Callable[[dict], None] | None = None,
) -> TrainResult:
    """Train from normalised chunks (values (N, L, F), padding (N, L)); ``val_masks`` (S, N_val, L, F)
    holds one mask per hardening stage (S = 1 unless the validation task hardens too). Returns the
    best model and the loss history. ``on_epoch`` receives each epoch's history entry (a
    hyperparameter search reports it to its scheduler)."""
    _check_inputs(train_values, train_padding, "train", model_config)
    _check_inputs(val_values, val_padding, "validation", model_config)
    if val_masks.ndim != 4 or val_masks.shape[1:] != val_values.shape:
        raise ValueError(
            f"validation masks {val_masks.shape} do not match validation chunks {val_values.shape}"
        )
    if len(schedule) < config.max_epochs:
        raise ValueError(
            f"the masking schedule covers {len(schedule)} epochs, max_epochs={config.max_epochs}"
        )
    if config.loss == "masked" and masking.ratio <= 0:
        raise ValueError("train.loss='masked' needs masking.ratio > 0: nothing would be scored")
    device = resolve_device(config.device)
    autocast = {
        "device_type": device.type,
        "dtype": torch.bfloat16,
        "enabled": config.precision == "bfloat16",
    }

    with torch_settings(config.num_threads, config.deterministic, device):
        rng = seed_everything(config.seed)
        model = TrajectoryEncoder(model_config).to(device)
        optimizer = torch.optim.Adam(model.parameters(), lr=config.learning_rate)
        x_train = torch.from_numpy(np.array(train_values, dtype=np.float32)).to(device)
        p_train = torch.from_numpy(np.array(train_padding, dtype=bool)).to(device)
        x_val = torch.from_numpy(np.array(val_values, dtype=np.float32)).to(device)
        p_val = torch.from_numpy(np.array(val_padding, dtype=bool)).to(device)
        m_val = torch.from_numpy(np.array(val_masks, dtype=bool)).to(device)
        n_train, n_features = len(train_values), model_config.n_features
        total_steps = config.max_epochs * math.ceil(n_train / config.batch_size)
        step = 0

        history: list[dict] = []
        best_loss, best_state, best_epoch, bad_epochs, stopped_early = math.inf, None, -1, 0, False
        bar = progress(
            schedule[: config.max_epochs],
            desc="train encoder",
            unit="epoch",
            enabled=config.progress,
        )
        for entry in bar:
            started = time.perf_counter()
            # fresh training masks for this epoch, padding never hidden
            masks = noise_mask(
                train_padding,
                n_features,
                entry["ratio"],
                rng,
                distribution=masking.distribution,
                mode=masking.mode,
                mean_length=entry["mean_length"],
            )
            m_train = torch.from_numpy(masks).to(device)
            order = torch.from_numpy(rng.permutation(n_train)).to(device)

            model.train()
            total, count = 0.0, 0.0
            for start in range(0, n_train, config.batch_size):
                batch = order[start : start + config.batch_size]
                x, pad, m = x_train[batch], p_train[batch], m_train[batch]
                with torch.autocast(**autocast):
                    prediction = model(x, pad, m)
                sq, n = squared_error(prediction.float(), x, pad, m, config.loss)
                loss = (
                    sq / n.clamp(min=1.0)
                    + config.l2_output * model.output_layer.weight.square().sum()
                )
                optimizer.zero_grad(set_to_none=True)
                loss.backward()
                if config.grad_clip > 0:
                    torch.nn.utils.clip_grad_norm_(model.parameters(), config.grad_clip)
                for group in optimizer.param_groups:
                    group["lr"] = learning_rate_at(step, total_steps, config)
                optimizer.step()
                step += 1
                total, count = total + sq.item(), count + n.item()
            train_loss = total / count if count else float("nan")

            stage_masks = m_val[min(entry["stage"], len(m_val) - 1)]
            val_loss = validation_loss(
                model,
                x_val,
                p_val,
                stage_masks,
                loss=config.loss,
                batch_size=config.batch_size,
                autocast=autocast,
            )
            history.append(
                {
                    **entry,
                    "learning_rate": optimizer.param_groups[0]["lr"],
                    "train_loss": train_loss,
                    "validation_loss": val_loss,
                    "seconds": time.perf_counter() - started,
                }
            )
            bar.set_postfix(train=f"{train_loss:.4g}", val=f"{val_loss:.4g}")
            if on_epoch is not None:
                on_epoch(history[-1])

            if val_loss < best_loss - config.min_delta:
                best_loss, best_epoch, bad_epochs = val_loss, entry["epoch"], 0
                best_state = copy.deepcopy(model.state_dict())
            else:
                bad_epochs += 1
                if config.patience and bad_epochs >= config.patience:
                    stopped_early = True
                    logger.info(
                        "early stop after epoch %d: no better validation loss for %d epochs",
                        entry["epoch"],
                        bad_epochs,
                    )
                    break
        bar.close()

    if best_state is not None:
        model.load_state_dict(best_state)
    else:  # every validation loss was NaN
        logger.warning("no finite validation loss: keeping the last weights")
        best_epoch = history[-1]["epoch"]
    model = model.cpu().eval()
    logger.info(
        "encoder trained: %d epochs, best validation loss %.6g at epoch %d",
        len(history),
        best_loss,
        best_epoch,
    )
    return TrainResult(
        model=model,
        history=history,
        best_epoch=best_epoch,
        best_validation_loss=best_loss,
        stopped_early=stopped_early,
    )
