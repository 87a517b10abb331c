"""The encoder model: paper size, shapes, padding-aware BatchNorm and pooling, attention, dropout."""

from __future__ import annotations

import math

import pytest
import torch
from torch import nn

from ped_pipeline.encoder.model import (
    Dropout,
    EncoderConfig,
    EncoderLayer,
    MaskedBatchNorm1d,
    SelfAttention,
    TrajectoryEncoder,
)

TINY = EncoderConfig(d_model=16, n_heads=2, n_layers=2, d_ff=32)


def batch(n: int = 8, length: int = 50, real: int = 30, seed: int = 0):
    generator = torch.Generator().manual_seed(seed)
    values = torch.randn(n, length, 6, generator=generator)
    padding = torch.zeros(n, length, dtype=torch.bool)
    padding[: n // 2, real:] = True  # half the chunks are padded after `real` steps
    values[padding] = 0.0
    mask = (torch.rand(n, length, 6, generator=generator) < 0.2) & ~padding[:, :, None]
    return values, padding, mask


def test_paper_configuration_has_602886_parameters():
    paper = TrajectoryEncoder(EncoderConfig(mask_channel=False))
    assert paper.n_parameters() == 602_886
    # the mask indicator channel adds one input per feature: 6 × 128 weights
    assert TrajectoryEncoder(EncoderConfig()).n_parameters() == 602_886 + 6 * 128


def test_shapes_of_reconstruction_encoding_and_embedding():
    model = TrajectoryEncoder(TINY)
    values, padding, mask = batch()
    assert model(values, padding, mask).shape == (8, 50, 6)
    assert model.encode(values, padding).shape == (8, 50, 16)
    assert model.embed(values, padding).shape == (8, 16)
    fixed = TrajectoryEncoder(
        EncoderConfig(
            d_model=16,
            n_heads=2,
            n_layers=1,
            d_ff=32,
            positional_encoding="fixed",
            mask_channel=False,
        )
    )
    assert fixed(values, padding, mask).shape == (8, 50, 6)
    assert "pos_enc.pe" not in fixed.state_dict()  # sinusoids are rebuilt, not stored


def test_wrong_input_shape_and_bad_config_are_clear_errors():
    model = TrajectoryEncoder(TINY)
    with pytest.raises(ValueError, match="does not fit the model"):
        model(torch.zeros(2, 60, 6), torch.zeros(2, 60, dtype=torch.bool))
    with pytest.raises(ValueError, match="divisible"):
        EncoderConfig(d_model=30, n_heads=4)
    with pytest.raises(ValueError, match="unknown parameter train.model.width"):
        EncoderConfig.from_params({"d_model": 16, "width": 3})


def test_input_projection_is_scaled_by_sqrt_d_model():
    model = TrajectoryEncoder(TINY).eval()
    values, padding, mask = batch()
    seen = {}
    model.pos_enc.register_forward_hook(lambda m, args, out: seen.setdefault("input", args[0]))
    model.encode(values, padding, mask)
    x = torch.cat([values.masked_fill(mask, 0.0), mask.float()], dim=-1)
    torch.testing.assert_close(seen["input"], model.project_inp(x) * math.sqrt(16))

    unscaled = TrajectoryEncoder(EncoderConfig(**{**TINY.to_dict(), "scale_input": False})).eval()
    unscaled.load_state_dict(model.state_dict())  # same parameters: scale_input is no size
    unscaled.pos_enc.register_forward_hook(lambda m, args, out: seen.__setitem__("raw", args[0]))
    unscaled.encode(values, padding, mask)
    torch.testing.assert_close(seen["raw"], model.project_inp(x))


def test_masked_batchnorm_equals_batchnorm1d_without_padding():
    x = torch.randn(4, 10, 8)
    ours, theirs = MaskedBatchNorm1d(8), nn.BatchNorm1d(8)
    assert set(ours.state_dict()) == set(theirs.state_dict())
    valid = torch.ones(4, 10, dtype=torch.bool)
    for _ in range(3):  # training: batch statistics and running estimates
        torch.testing.assert_close(ours(x, valid), theirs(x.transpose(1, 2)).transpose(1, 2))
    torch.testing.assert_close(ours.running_var, theirs.running_var)
    ours.eval()
    theirs.eval()
    torch.testing.assert_close(ours(x, valid), theirs(x.transpose(1, 2)).transpose(1, 2))


def test_masked_batchnorm_statistics_ignore_padded_steps():
    x = torch.randn(4, 10, 8)
    valid = torch.ones(4, 10, dtype=torch.bool)
    valid[:2, 6:] = False
    changed = x.clone()
    changed[~valid] = 1e3  # garbage at padded steps
    norm = MaskedBatchNorm1d(8)
    out_a, out_b = norm(x, valid), norm(changed, valid)
    torch.testing.assert_close(out_a[valid], out_b[valid])
    expected_mean = x[valid].mean(dim=0)
    torch.testing.assert_close(norm.running_mean, 2 * 0.1 * expected_mean - 0.01 * expected_mean)


@pytest.mark.parametrize("training", [False, True])
def test_padded_steps_change_nothing_at_real_steps(training):
    model = TrajectoryEncoder(TINY).train(training)
    values, padding, mask = batch()
    changed = values.clone()
    changed[padding] = 50.0
    torch.manual_seed(0)
    a = model(values, padding, mask)
    emb_a = model.embed(values, padding)
    torch.manual_seed(0)
    b = model(changed, padding, mask)
    emb_b = model.embed(changed, padding)
    torch.testing.assert_close(a[~padding], b[~padding])
    if not training:
        torch.testing.assert_close(emb_a, emb_b)


def test_embedding_is_the_mean_over_real_steps_only():
    model = TrajectoryEncoder(TINY).eval()
    values, padding, _ = batch()
    hidden = model.encode(values, padding)
    expected = torch.stack([hidden[i][~padding[i]].mean(dim=0) for i in range(len(values))])
    torch.testing.assert_close(model.embed(values, padding), expected)


def test_self_attention_matches_torch_multihead_attention():
    config = EncoderConfig(d_model=16, n_heads=4, dropout=0.0)
    ours = SelfAttention(config).eval()
    theirs = nn.MultiheadAttention(16, 4, batch_first=True).eval()
    with torch.no_grad():
        theirs.in_proj_weight.copy_(ours.in_proj.weight)
        theirs.in_proj_bias.copy_(ours.in_proj.bias)
        theirs.out_proj.weight.copy_(ours.out_proj.weight)
        theirs.out_proj.bias.copy_(ours.out_proj.bias)
    x = torch.randn(3, 12, 16)
    padding = torch.zeros(3, 12, dtype=torch.bool)
    padding[0, 7:] = True
    expected = theirs(x, x, x, key_padding_mask=padding, need_weights=False)[0]
    torch.testing.assert_close(ours(x, padding), expected)
    # the explicit (training) path computes the same attention
    ours.train()
    torch.testing.assert_close(ours(x, padding), expected)


def test_encoder_layer_runs_inside_torch_transformer_encoder_with_is_causal():
    layer = EncoderLayer(EncoderConfig(d_model=16, n_heads=2, d_ff=32, dropout=0.0))
    stack = nn.TransformerEncoder(layer, num_layers=2, enable_nested_tensor=False).eval()
    x = torch.randn(2, 10, 16)
    padding = torch.zeros(2, 10, dtype=torch.bool)
    padding[1, 6:] = True
    out = stack(x, src_key_padding_mask=padding)  # passed on as a float mask: handled
    assert out.shape == (2, 10, 16) and torch.isfinite(out).all()
    causal = torch.ones(10, 10, dtype=torch.bool).triu(1)  # True = may not attend
    out_causal = stack(x, mask=causal, src_key_padding_mask=padding, is_causal=True)
    assert not torch.allclose(out, out_causal)
    # the first step sees only itself under the causal mask: later steps do not change it
    changed = x.clone()
    changed[:, 5:] += 1.0
    first = stack(changed, mask=causal, src_key_padding_mask=padding, is_causal=True)[:, 0]
    torch.testing.assert_close(first, out_causal[:, 0])


def test_dropout_keeps_expectation_and_is_seeded():
    drop = Dropout(0.1).train()
    x = torch.ones(200_000)
    torch.manual_seed(3)
    a = drop(x)
    torch.manual_seed(3)
    b = drop(x)
    assert torch.equal(a, b)
    assert (a == 0).float().mean().item() == pytest.approx(0.1, abs=0.005)
    assert a.mean().item() == pytest.approx(1.0, abs=0.01)
    assert torch.equal(drop.eval()(x), x)
    with pytest.raises(ValueError, match="dropout"):
        Dropout(1.0)
