"""``train.model.inference_precision``: every embedding of a model in float32 or bfloat16, the
caller's model left as it is, batched equal to single, the choice saved with the checkpoint."""

from __future__ import annotations

import copy
from dataclasses import replace

import numpy as np
import pytest
import torch

from ped_pipeline.datasets.torch_model import TorchModelDataset
from ped_pipeline.encoder import EncoderConfig, TrajectoryEncoder, embed_chunks
from ped_pipeline.encoder.embed import inference_model

VALUES = np.random.default_rng(0).normal(size=(40, 50, 6)).astype(np.float32)
PADDING = np.zeros(VALUES.shape[:2], dtype=bool)
PADDING[5, 30:] = True  # one chunk shorter: its padded steps stay out in both precisions


def in_bfloat16(model: TrajectoryEncoder) -> TrajectoryEncoder:
    """The same weights, configured to embed in bfloat16."""
    twin = copy.deepcopy(model)
    twin.config = replace(model.config, inference_precision="bfloat16")
    return twin


@pytest.fixture(scope="module")
def model() -> TrajectoryEncoder:
    torch.manual_seed(0)
    return TrajectoryEncoder(EncoderConfig(dropout=0.0)).eval()  # the default sizes


def test_bfloat16_embeddings_stay_within_a_few_percent_of_float32(model):
    exact = embed_chunks(model, VALUES, PADDING)
    twin = in_bfloat16(model)
    rounded = embed_chunks(twin, VALUES, PADDING)
    assert rounded.dtype == np.float32
    error = np.linalg.norm(rounded - exact, axis=1) / np.linalg.norm(exact, axis=1)
    # bfloat16 keeps 8 significant bits (relative step 2^-8 ≈ 0.4 %) through 3 layers
    assert 0 < error.max() < 0.03, error.max()
    # the caller's model is not converted; the predictor's copy is, once
    assert next(twin.parameters()).dtype == torch.float32
    assert next(inference_model(twin).parameters()).dtype == torch.bfloat16
    assert inference_model(model) is model


def test_bfloat16_batched_embeddings_equal_the_single_ones(model):
    twin = inference_model(in_bfloat16(model))
    batched = embed_chunks(twin, VALUES, PADDING)
    for i in range(len(VALUES)):
        one = embed_chunks(twin, VALUES[i : i + 1], PADDING[i : i + 1])
        np.testing.assert_allclose(batched[i], one[0], rtol=1e-5, atol=1e-5)


def test_the_precision_is_saved_with_the_checkpoint(tmp_path, model):
    path = tmp_path / "encoder_model.pt"
    TorchModelDataset(filepath=str(path)).save(in_bfloat16(model))
    raw = torch.load(path, weights_only=True)
    assert raw["config"]["inference_precision"] == "bfloat16"
    assert {t.dtype for t in raw["state_dict"].values() if t.is_floating_point()} == {
        torch.float32
    }
    loaded = TorchModelDataset(filepath=str(path)).load()
    assert loaded.config.inference_precision == "bfloat16"
    np.testing.assert_array_equal(
        embed_chunks(loaded, VALUES, PADDING), embed_chunks(in_bfloat16(model), VALUES, PADDING)
    )


def test_an_unknown_precision_names_the_parameter():
    with pytest.raises(ValueError, match="model.inference_precision='float16'"):
        EncoderConfig(inference_precision="float16")
