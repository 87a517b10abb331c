"""How a model embeds (``encoder.embed.inference_model``): on CPU a copy whose linear layers are
oneDNN's packed products, equal to ``nn.Linear`` to float32 round-off, each row independent of
the batch, the caller's model left as it is, copies and pickles that reorder again."""

from __future__ import annotations

import copy
import pickle

import numpy as np
import pytest
import torch

from ped_pipeline.encoder import EncoderConfig, TrajectoryEncoder, embed_chunks
from ped_pipeline.encoder.embed import PACKED_LINEAR, PackedLinear, inference_model, is_packed

pytestmark = pytest.mark.skipif(not PACKED_LINEAR, reason="torch built without oneDNN")

VALUES = np.random.default_rng(0).normal(size=(40, 50, 6)).astype(np.float32)
PADDING = np.zeros(VALUES.shape[:2], dtype=bool)
PADDING[5, 30:] = True  # one chunk shorter: its padded steps stay out


@pytest.fixture(scope="module")
def model() -> TrajectoryEncoder:
    torch.manual_seed(0)
    return TrajectoryEncoder(EncoderConfig(dropout=0.0)).eval()  # the default sizes


def test_the_inference_copy_has_packed_layers_and_equals_the_model(model):
    ready = inference_model(model)
    assert ready is not model and inference_model(ready) is ready
    assert not any(type(m) is torch.nn.Linear for m in ready.modules())
    assert all(type(m) is torch.nn.Linear for m in (model.project_inp, model.output_layer))
    x, pad = torch.from_numpy(VALUES), torch.from_numpy(PADDING)
    with torch.no_grad():
        plain = model.embed(x, pad).numpy()
        # the same sums in another order: float32 round-off of the largest value
        atol = 1e-5 * abs(plain).max()
        np.testing.assert_allclose(ready.embed(x, pad).numpy(), plain, rtol=0, atol=atol)
    np.testing.assert_allclose(embed_chunks(model, VALUES, PADDING), plain, rtol=0, atol=atol)


def test_a_packed_layer_equals_nn_linear_row_by_row():
    torch.manual_seed(1)
    layer = torch.nn.Linear(512, 128)
    packed = PackedLinear(layer)
    rows = torch.randn(300, 512)
    with torch.no_grad():
        np.testing.assert_allclose(packed(rows).numpy(), layer(rows).numpy(), rtol=1e-5, atol=1e-5)
        # a row's product does not depend on the rows beside it (a frame's window as one alone)
        np.testing.assert_allclose(
            packed(rows[:7]).numpy(), packed(rows).numpy()[:7], rtol=1e-6, atol=1e-6
        )
        np.testing.assert_allclose(
            packed(rows.reshape(3, 100, 512)).numpy(),
            packed(rows).numpy().reshape(3, 100, 128),
            rtol=1e-6,
            atol=1e-6,
        )


def test_batched_embeddings_equal_the_single_ones(model):
    batched = embed_chunks(model, VALUES, PADDING)
    for i in range(len(VALUES)):
        one = embed_chunks(model, VALUES[i : i + 1], PADDING[i : i + 1])
        np.testing.assert_allclose(batched[i], one[0], rtol=1e-5, atol=1e-5)


def test_a_packed_model_is_refused_off_the_cpu(model):
    with pytest.raises(ValueError, match="runs on CPU only"):
        inference_model(inference_model(model), torch.device("cuda"))
    assert inference_model(model, torch.device("cuda")) is model  # left to torch there


def test_copies_and_pickles_reorder_the_weights_again(model):
    ready = inference_model(model)
    expected = embed_chunks(ready, VALUES, PADDING)  # the reordered weights now exist
    for twin in (copy.deepcopy(ready), pickle.loads(pickle.dumps(ready))):
        assert is_packed(twin)
        np.testing.assert_array_equal(embed_chunks(twin, VALUES, PADDING), expected)
