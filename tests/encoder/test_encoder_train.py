"""Training: reproducibility, early stopping with the best model kept, bad inputs, learning check."""

from __future__ import annotations

import logging
import math
from dataclasses import replace

import numpy as np
import pytest
import torch

from ped_pipeline.encoder import (
    EncoderConfig,
    TrainConfig,
    TrainSettings,
    embed_chunks,
    fit_normaliser,
    learning_check,
    reconstruct,
    train_encoder,
)
from ped_pipeline.encoder.train import (
    learning_rate_at,
    resolve_device,
    squared_error,
    validation_loss,
)
from ped_pipeline.masking import MaskingConfig, hardening_schedule, validation_masks
from ped_pipeline.trajectories import (
    DT,
    chunk_tensor,
    chunk_tracks,
    drop_stationary,
    ingest_recordings,
    split_tracks,
)

TINY = EncoderConfig(d_model=16, n_heads=2, n_layers=2, d_ff=32)
FAST = TrainConfig(max_epochs=2, batch_size=64, num_threads=1, progress=False)


@pytest.fixture(scope="module")
def sind_chunks(sind_root):
    """Normalised train / validation chunks of one real SinD recording, split by track."""
    recording = "Changchun/changchun_pudong_507_009"
    path = sind_root / recording / "Ped_smoothed_tracks.csv"
    tracks, _, _ = ingest_recordings({recording: path.read_text})
    tracks, _ = drop_stationary(tracks)
    chunks, _ = chunk_tracks(tracks)
    split = split_tracks(tracks, {"train": 0.7, "validation": 0.3, "test": 0.0}, seed=42)
    ids, values, padding = chunk_tensor(chunks)
    track_of = np.array([i.rsplit("#", 1)[0] for i in ids])
    which = split.set_index("track_id")["split"].reindex(track_of).to_numpy()
    train, val = which == "train", which == "validation"
    norm = fit_normaliser(values[train], padding[train])
    return (
        norm.transform(values[train], padding[train]),
        padding[train],
        norm.transform(values[val], padding[val]),
        padding[val],
    )


def run(
    data,
    config: TrainConfig = FAST,
    model: EncoderConfig = TINY,
    masking: MaskingConfig | None = None,
):
    masking = masking or MaskingConfig()
    x_train, p_train, x_val, p_val = data
    schedule = hardening_schedule(config.max_epochs, masking)
    masks = validation_masks(p_val, 6, schedule, masking, seed=config.seed)
    result = train_encoder(
        model,
        masking,
        config,
        schedule,
        train_values=x_train,
        train_padding=p_train,
        val_values=x_val,
        val_padding=p_val,
        val_masks=masks,
    )
    return result, masks


def test_same_seed_gives_identical_losses_weights_and_embeddings(sind_chunks):
    first, _ = run(sind_chunks)
    second, _ = run(sind_chunks)
    losses = [(h["train_loss"], h["validation_loss"]) for h in first.history]
    assert losses == [(h["train_loss"], h["validation_loss"]) for h in second.history]
    for key, value in first.model.state_dict().items():
        assert torch.equal(value, second.model.state_dict()[key]), key
    x_val, p_val = sind_chunks[2], sind_chunks[3]
    np.testing.assert_array_equal(
        embed_chunks(first.model, x_val, p_val, num_threads=1),
        embed_chunks(second.model, x_val, p_val, num_threads=1),
    )
    other, _ = run(sind_chunks, replace(FAST, seed=FAST.seed + 1))
    assert [h["train_loss"] for h in other.history] != [h["train_loss"] for h in first.history]
    assert not torch.are_deterministic_algorithms_enabled()  # restored after training


def test_history_and_progress_line(sind_chunks, caplog):
    with caplog.at_level(logging.INFO, logger="ped_pipeline.progress"):
        result, _ = run(sind_chunks, replace(FAST, progress=True))
    assert [h["epoch"] for h in result.history] == [0, 1]
    assert {"train_loss", "validation_loss", "ratio", "mean_length", "seconds"} <= set(
        result.history[0]
    )
    assert result.model.training is False
    # standard error is no terminal here: a plain progress line instead of a bar
    (line,) = [r.getMessage() for r in caplog.records if r.name == "ped_pipeline.progress"]
    assert (
        line.startswith("train encoder: 2/2 epoch (100 %)") and "train=" in line and "val=" in line
    )


def test_early_stopping_keeps_the_best_model(sind_chunks):
    # min_delta so large that no epoch after the first counts as an improvement
    config = replace(FAST, max_epochs=10, patience=2, min_delta=1e9)
    result, masks = run(sind_chunks, config)
    assert result.stopped_early and len(result.history) == 3 and result.best_epoch == 0
    x_val, p_val = (torch.from_numpy(a) for a in sind_chunks[2:])
    autocast = {"device_type": "cpu", "dtype": torch.bfloat16, "enabled": False}
    kept = validation_loss(
        result.model,
        x_val,
        p_val,
        torch.from_numpy(masks[0]),
        loss="all",
        batch_size=64,
        autocast=autocast,
    )
    assert kept == pytest.approx(result.history[0]["validation_loss"], rel=1e-6)
    assert result.best_validation_loss == result.history[0]["validation_loss"]


def test_bad_inputs_are_clear_errors(sind_chunks):
    x_train, p_train, x_val, p_val = sind_chunks
    with pytest.raises(ValueError, match="train split holds no chunk"):
        run((x_train[:0], p_train[:0], x_val, p_val))
    with pytest.raises(ValueError, match=r"expects \(50, 6\)"):
        run((x_train[:, :40], p_train[:, :40], x_val, p_val))
    masking = MaskingConfig()
    schedule = hardening_schedule(2, masking)
    wrong_masks = np.zeros((1, len(x_val) + 1, 50, 6), dtype=bool)
    with pytest.raises(ValueError, match="validation masks"):
        train_encoder(
            TINY,
            masking,
            FAST,
            schedule,
            train_values=x_train,
            train_padding=p_train,
            val_values=x_val,
            val_padding=p_val,
            val_masks=wrong_masks,
        )
    with pytest.raises(ValueError, match="loss"):
        TrainConfig(loss="huber")
    with pytest.raises(ValueError, match="unknown parameter train.learning_rat: did you mean"):
        TrainSettings.from_params({"learning_rat": 0.1, "model": {}})


def test_loss_counts_all_real_values_or_hidden_ones():
    prediction, target = torch.ones(1, 4, 2), torch.zeros(1, 4, 2)
    padding = torch.tensor([[False, False, False, True]])
    mask = torch.zeros(1, 4, 2, dtype=torch.bool)
    mask[0, 1, 0] = True
    assert squared_error(prediction, target, padding, mask, "all")[1].item() == 6
    assert squared_error(prediction, target, padding, mask, "masked")[1].item() == 1
    assert resolve_device("auto").type == ("cuda" if torch.cuda.is_available() else "cpu")


def gait_chunks(n: int, rng: np.random.Generator, length: int = 50) -> np.ndarray:
    """Walks whose speed oscillates with the gait (~2 Hz, a period of ~5 steps): x, y, v, a exact.

    Linear interpolation misses the oscillation; a model that learned the temporal and the
    cross-feature structure (a = dv/dt, v = dx/dt) does not.
    """
    t = np.arange(length) * DT
    heading = rng.uniform(-np.pi, np.pi, (n, 1))
    speed, amp = rng.uniform(0.8, 1.6, (n, 1)), rng.uniform(0.15, 0.3, (n, 1))
    w, phase = 2 * np.pi * rng.uniform(1.8, 2.2, (n, 1)), rng.uniform(0, 2 * np.pi, (n, 1))
    along = speed + amp * np.sin(w * t + phase)
    accel = amp * w * np.cos(w * t + phase)
    travelled = speed * t - amp / w * (np.cos(w * t + phase) - np.cos(phase))
    c, s = np.cos(heading), np.sin(heading)
    start = rng.uniform(-20, 20, (n, 2))
    return np.stack(
        [
            start[:, :1] + c * travelled,
            start[:, 1:] + s * travelled,
            c * along,
            s * along,
            c * accel,
            s * accel,
        ],
        axis=-1,
    )


def test_learning_check_model_beats_linear_interpolation():
    """Fixed small configuration: separate Bernoulli masks, masked-value loss, normalised inputs."""
    rng = np.random.default_rng(0)
    train, val = gait_chunks(400, rng), gait_chunks(100, rng)
    p_train, p_val = np.zeros(train.shape[:2], bool), np.zeros(val.shape[:2], bool)
    norm = fit_normaliser(train, p_train, "standard", "chunk_start")
    data = (norm.transform(train, p_train), p_train, norm.transform(val, p_val), p_val)
    masking = MaskingConfig(ratio=0.15, mode="separate", harden=False)
    config = TrainConfig(
        max_epochs=12,
        batch_size=32,
        learning_rate=2e-3,
        l2_output=0.0,
        loss="masked",
        num_threads=1,
        progress=False,
    )
    model = EncoderConfig(d_model=32, n_heads=4, n_layers=3, d_ff=64, dropout=0.0)
    result, masks = run(data, config, model, masking)
    prediction = reconstruct(result.model, data[2], p_val, masks[0], num_threads=1)
    report = learning_check(prediction, data[2], p_val, masks[0])
    assert report["model_mse"] < 0.8 * report["interpolation_mse"], report
    assert report["model_beats_chunk_mean"]


def test_cosine_schedule_warms_up_linearly_then_decays_to_the_floor():
    config = TrainConfig(
        learning_rate=1e-3, lr_schedule="cosine", warmup_steps=10, min_lr_ratio=0.1
    )
    rates = np.array([learning_rate_at(step, 110, config) for step in range(110)])
    np.testing.assert_allclose(rates[:10], 1e-4 * np.arange(1, 11))  # 1/10 … 10/10 of the peak
    assert rates[10] == pytest.approx(1e-3)  # decay starts at the peak
    assert rates[60] == pytest.approx(1e-4 + 0.5 * 0.9e-3)  # half way: floor + half the range
    assert np.all(np.diff(rates[10:]) < 0)
    assert rates[-1] == pytest.approx(1e-4, rel=1e-2)  # ends near learning_rate * min_lr_ratio
    constant = TrainConfig(learning_rate=1e-3)
    assert {learning_rate_at(step, 110, constant) for step in range(110)} == {1e-3}
    with pytest.raises(ValueError, match="lr_schedule='linear'"):
        TrainConfig(lr_schedule="linear")
    with pytest.raises(ValueError, match="min_lr_ratio=1.5"):
        TrainConfig(min_lr_ratio=1.5)


def test_training_applies_the_schedule_step_by_step(sind_chunks):
    config = replace(FAST, lr_schedule="cosine", warmup_steps=3, learning_rate=1e-3)
    result, _ = run(sind_chunks, config)
    steps_per_epoch = -(-len(sind_chunks[0]) // config.batch_size)  # ceil
    total = config.max_epochs * steps_per_epoch

    def expected(step):  # written out here: 3 warm-up steps, then a half-cosine down to 1e-4
        if step < 3:
            return 1e-3 * (step + 1) / 3
        progress = (step - 3) / (total - 3)
        return 1e-4 + 0.5 * (1 + math.cos(math.pi * progress)) * 9e-4

    epoch_ends = [steps_per_epoch - 1, total - 1]
    assert [h["learning_rate"] for h in result.history] == pytest.approx(
        [expected(step) for step in epoch_ends]
    )
