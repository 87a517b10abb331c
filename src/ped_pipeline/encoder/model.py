"""The trajectory encoder: a transformer over 50-step chunks with BatchNorm, as in the paper.

Fragkedaki et al. 2024 (docs/method.md §3) after Zerveas et al. 2021: each step's features are projected
to d_model (and scaled by √d_model, ``scale_input``), a positional encoding is added, then a stack of
post-norm encoder layers (self-attention with a key-padding mask → residual → BatchNorm; FFN →
residual → BatchNorm).
ReLU of the last layer is the per-step representation; its mean over the real steps is the chunk
embedding; ReLU → dropout → Linear gives the reconstruction.

Differences from the reference code, all deliberate: BatchNorm statistics and the pooled embedding
use only non-padded steps (``MaskedBatchNorm1d``), and an optional mask indicator channel tells the
model which inputs were hidden (on by default; off gives the paper's 602,886 parameters). Without
√d_model scaling a positional encoding is not drowned by the content (docs/encoder.md, why).
"""

from __future__ import annotations

import math
from dataclasses import asdict

import torch
from torch import Tensor, nn
from torch.nn import functional as F
from torch.utils.checkpoint import checkpoint

from ped_pipeline.parameter_model import section

ACTIVATIONS = ("relu", "gelu")
POSITIONAL_ENCODINGS = ("learnable", "fixed")
# Sizes that decide the shapes of the parameters: a checkpoint must match them all.
SIZE_FIELDS = ("n_features", "max_len", "d_model", "n_heads", "n_layers", "d_ff", "mask_channel")


@section("train.model", frozen=False)
class EncoderSettings:
    """``train.model``: every size of the model; the model is built from this and nothing else.
    ``n_features`` and ``max_len`` are the data's (the chunks' features and
    ``chunking.chunk_length``): the encoder's fit sets them."""

    n_features: int = 6  # x, y, vx, vy, ax, ay
    max_len: int = 50  # chunk length d_c
    d_model: int = 128
    n_heads: int = 8
    n_layers: int = 3
    d_ff: int = 512
    dropout: float = 0.1
    activation: str = "relu"
    positional_encoding: str = "learnable"
    mask_channel: bool = True  # False = the paper (6 inputs, 602,886 parameters)
    scale_input: bool = True  # the input projection times √d_model (the paper)

    def __post_init__(self) -> None:
        if self.activation not in ACTIVATIONS:
            raise ValueError(f"model.activation={self.activation!r}: expected one of {ACTIVATIONS}")
        if self.positional_encoding not in POSITIONAL_ENCODINGS:
            raise ValueError(
                f"model.positional_encoding={self.positional_encoding!r}: "
                f"expected one of {POSITIONAL_ENCODINGS}"
            )
        if self.d_model % self.n_heads:
            raise ValueError(
                f"model.d_model={self.d_model} must be divisible by n_heads={self.n_heads}"
            )
        for name in ("n_features", "max_len", "d_model", "n_heads", "n_layers", "d_ff"):
            if int(getattr(self, name)) < 1:
                raise ValueError(f"model.{name}={getattr(self, name)} must be >= 1")

    def to_dict(self) -> dict:
        return asdict(self)

    @property
    def n_inputs(self) -> int:
        """Input channels: the features, plus one mask indicator per feature when enabled."""
        return self.n_features * (2 if self.mask_channel else 1)


EncoderConfig = EncoderSettings  # the former name (documented)


def as_padding(mask: Tensor) -> Tensor:
    """A key-padding mask as bool (True = padded), whether given as bool or as an additive float
    mask (−inf at padded steps, as ``nn.TransformerEncoder`` passes it to its layers)."""
    return mask if mask.dtype == torch.bool else mask < 0


class MaskedBatchNorm1d(nn.Module):
    """BatchNorm over the feature axis of (B, L, C) whose batch statistics use only real steps.

    ``nn.BatchNorm1d`` would count padded steps (zeros) in the mean and variance. Here the mean and
    (biased) variance are taken over positions where ``valid`` is True; the running estimates use
    the unbiased variance and the same momentum as ``nn.BatchNorm1d``, and the state_dict has the
    same keys, so without padding it computes exactly what ``nn.BatchNorm1d`` computes.
    """

    def __init__(self, num_features: int, eps: float = 1e-5, momentum: float = 0.1):
        super().__init__()
        self.eps = eps
        self.momentum = momentum
        self.weight = nn.Parameter(torch.ones(num_features))
        self.bias = nn.Parameter(torch.zeros(num_features))
        self.register_buffer("running_mean", torch.zeros(num_features))
        self.register_buffer("running_var", torch.ones(num_features))
        self.register_buffer("num_batches_tracked", torch.tensor(0, dtype=torch.long))

    def forward(self, x: Tensor, valid: Tensor) -> Tensor:
        # x: (B, L, C), valid: (B, L) bool
        if self.training:
            w = valid.unsqueeze(-1).to(x.dtype)  # (B, L, 1)
            n = w.sum()
            mean = (x * w).sum(dim=(0, 1)) / n  # (C,)
            centred = x - mean
            var = (centred.square() * w).sum(dim=(0, 1)) / n  # (C,)
            with torch.no_grad():
                unbiased = var * (n / (n - 1).clamp(min=1.0))
                self.running_mean.lerp_(mean, self.momentum)
                self.running_var.lerp_(unbiased, self.momentum)
                self.num_batches_tracked += 1
        else:
            centred, var = x - self.running_mean, self.running_var
        # one (C,) factor: autograd then keeps only `centred` of the (B, L, C) tensors
        return centred * (torch.rsqrt(var + self.eps) * self.weight) + self.bias


class LearnablePositionalEncoding(nn.Module):
    """A learned vector per position, initialised U(−0.02, 0.02), then dropout."""

    def __init__(self, d_model: int, max_len: int, dropout: float):
        super().__init__()
        self.pe = nn.Parameter(torch.empty(max_len, d_model).uniform_(-0.02, 0.02))
        self.dropout = Dropout(dropout)

    def forward(self, x: Tensor) -> Tensor:
        return self.dropout(x + self.pe[: x.size(1)])  # (B, L, D)


class FixedPositionalEncoding(nn.Module):
    """Vaswani's sinusoids (not a parameter, not saved: rebuilt from the sizes), then dropout."""

    def __init__(self, d_model: int, max_len: int, dropout: float):
        super().__init__()
        position = torch.arange(max_len).unsqueeze(1)
        div = torch.exp(torch.arange(0, d_model, 2) * (-math.log(10000.0) / d_model))
        pe = torch.zeros(max_len, d_model)
        pe[:, 0::2] = torch.sin(position * div)
        pe[:, 1::2] = torch.cos(position * div)[:, : d_model // 2]
        self.register_buffer("pe", pe, persistent=False)
        self.dropout = Dropout(dropout)

    def forward(self, x: Tensor) -> Tensor:
        return self.dropout(x + self.pe[: x.size(1)])


class _KeepAndScale(torch.autograd.Function):
    """y = x · keep · scale, whose backward keeps only the bool mask (1 byte per value, not 4)."""

    @staticmethod
    def forward(ctx, x: Tensor, keep: Tensor, scale: float) -> Tensor:
        ctx.save_for_backward(keep)
        ctx.scale = scale
        return x.mul(keep).mul_(scale)

    @staticmethod
    def backward(ctx, grad: Tensor) -> tuple[Tensor, None, None]:
        (keep,) = ctx.saved_tensors
        return grad.mul(keep).mul_(ctx.scale), None, None


class Dropout(nn.Module):
    """Inverted dropout, cheap in time and memory on CPU; ``relu=True`` applies ReLU first.

    On CPU, ``nn.Dropout``'s random draws cost about as much as the model's matrix products, and it
    keeps a float mask for the backward pass. Here each 64-bit draw of torch's generator gives four
    16-bit uniforms u; a value is kept when u ≥ p (p rounded to a multiple of 2⁻¹⁶) and scaled by
    1 / (1 − p); the backward pass keeps a bool mask, which also absorbs the ReLU (x > 0). Seeded by
    ``torch.manual_seed`` like ``nn.Dropout``; other devices use ``F.dropout``.
    """

    def __init__(self, p: float):
        super().__init__()
        if not 0.0 <= p < 1.0:
            raise ValueError(f"dropout={p} must lie in [0, 1)")
        self.p = p
        self.threshold = round(p * 65536)  # drop when the 16-bit uniform is below this

    def forward(self, x: Tensor, relu: bool = False) -> Tensor:
        if not self.training or self.threshold == 0:
            return F.relu(x) if relu else x
        if x.device.type != "cpu":
            return F.dropout(F.relu(x) if relu else x, self.p, training=True)
        draws = torch.empty((x.numel() + 3) // 4, dtype=torch.int64).random_(-(2**63), 2**63 - 1)
        uniform = draws.view(torch.int16)[: x.numel()].view(x.shape)  # uniform on [−2¹⁵, 2¹⁵)
        keep = uniform >= self.threshold - 32768
        if relu:
            keep &= x > 0
        return _KeepAndScale.apply(x, keep, 1.0 / (1.0 - self.threshold / 65536))


class SelfAttention(nn.Module):
    """Multi-head self-attention with a key-padding mask (same parameters as nn.MultiheadAttention)."""

    batch_first = True  # tensors are (B, L, D); nn.TransformerEncoder reads this

    def __init__(self, config: EncoderConfig):
        super().__init__()
        self.n_heads = config.n_heads
        self.dropout_p = config.dropout
        self.in_proj = nn.Linear(config.d_model, 3 * config.d_model)  # q, k, v
        self.out_proj = nn.Linear(config.d_model, config.d_model)
        self.attn_dropout = Dropout(config.dropout)

    def forward(
        self, x: Tensor, padding: Tensor, attn_mask: Tensor | None = None, is_causal: bool = False
    ) -> Tensor:
        B, L, D = x.shape  # noqa: N806
        q, k, v = self.in_proj(x).split(D, dim=2)
        q, k, v = (t.view(B, L, self.n_heads, D // self.n_heads).transpose(1, 2) for t in (q, k, v))
        # (B, H, L, hd); padded keys take no part, neither do masked or future pairs
        allowed = ~padding[:, None, None, :]  # (B, 1, 1, L)
        if is_causal:
            allowed = allowed & torch.ones(L, L, dtype=torch.bool, device=x.device).tril()
        if attn_mask is not None:  # nn semantics: True or −inf = may not attend (0/−inf masks only)
            allowed = allowed & (~attn_mask if attn_mask.dtype == torch.bool else attn_mask == 0)
        if self.training and self.dropout_p > 0:
            # the (B, H, L, L) weights are recomputed in the backward pass instead of kept
            # (same dropout mask: the RNG state is restored), which saves most of the memory
            y = checkpoint(self._attend, q, k, v, allowed, use_reentrant=False)
        else:
            y = F.scaled_dot_product_attention(q, k, v, attn_mask=allowed)
        y = y.transpose(1, 2).reshape(B, L, D)  # heads side by side again
        return self.out_proj(y)

    def _attend(self, q: Tensor, k: Tensor, v: Tensor, allowed: Tensor) -> Tensor:
        att = (q @ k.transpose(-2, -1)) * (1.0 / math.sqrt(k.size(-1)))  # (B, H, L, L)
        att = att.masked_fill(~allowed, float("-inf")).softmax(dim=-1)
        return self.attn_dropout(att) @ v  # (B, H, L, hd)


class EncoderLayer(nn.Module):
    """Post-norm transformer layer with BatchNorm: x = BN(x + SA(x)); x = BN(x + FFN(x)).

    Same call signature as ``nn.TransformerEncoderLayer`` (``is_causal`` included), so it also runs
    inside ``nn.TransformerEncoder``; it needs ``src_key_padding_mask`` for the BatchNorm statistics.
    """

    def __init__(self, config: EncoderConfig):
        super().__init__()
        d, p = config.d_model, config.dropout
        self.self_attn = SelfAttention(config)
        self.dropout1 = Dropout(p)
        self.norm1 = MaskedBatchNorm1d(d)
        self.linear1 = nn.Linear(d, config.d_ff)
        self.relu = config.activation == "relu"
        self.activation = nn.ReLU() if self.relu else nn.GELU()
        self.dropout = Dropout(p)
        self.linear2 = nn.Linear(config.d_ff, d)
        self.dropout2 = Dropout(p)
        self.norm2 = MaskedBatchNorm1d(d)

    def forward(
        self,
        src: Tensor,
        src_mask: Tensor | None = None,
        src_key_padding_mask: Tensor | None = None,
        is_causal: bool = False,
    ) -> Tensor:
        # src: (B, L, D); src_key_padding_mask: (B, L), True (or −inf) at padded steps
        if src_key_padding_mask is None:
            padding = torch.zeros(src.shape[:2], dtype=torch.bool, device=src.device)
        else:
            padding = as_padding(src_key_padding_mask)
        valid = ~padding
        attended = self.self_attn(src, padding, attn_mask=src_mask, is_causal=is_causal)
        x = self.norm1(src + self.dropout1(attended), valid)
        if self.relu:  # ReLU folded into the dropout's mask
            hidden = self.dropout(self.linear1(x), relu=True)
        else:
            hidden = self.dropout(self.activation(self.linear1(x)))
        ff = self.linear2(hidden)  # (B, L, D)
        return self.norm2(x + self.dropout2(ff), valid)


class TrajectoryEncoder(nn.Module):
    """Masked-value reconstruction model; ``embed`` gives the 128-d behaviour embedding."""

    def __init__(self, config: EncoderConfig):
        super().__init__()
        self.config = config
        self.project_inp = nn.Linear(config.n_inputs, config.d_model)
        encoding = (
            LearnablePositionalEncoding
            if config.positional_encoding == "learnable"
            else FixedPositionalEncoding
        )
        self.pos_enc = encoding(config.d_model, config.max_len, config.dropout)
        self.layers = nn.ModuleList(EncoderLayer(config) for _ in range(config.n_layers))
        self.dropout = Dropout(config.dropout)
        self.output_layer = nn.Linear(config.d_model, config.n_features)

    def encode(self, values: Tensor, padding: Tensor, mask: Tensor | None = None) -> Tensor:
        """ReLU of the last layer, (B, L, D). ``values`` (B, L, F) normalised, ``padding`` (B, L)
        True at padded steps, ``mask`` (B, L, F) True at hidden values (zeroed before the model)."""
        if values.shape[1] > self.config.max_len or values.shape[2] != self.config.n_features:
            raise ValueError(
                f"encoder: input shape {tuple(values.shape)} does not fit the model "
                f"(at most {self.config.max_len} steps, {self.config.n_features} features)"
            )
        if mask is None:
            mask = torch.zeros_like(values, dtype=torch.bool)
        x = values.masked_fill(mask, 0.0)
        if self.config.mask_channel:
            x = torch.cat([x, mask.to(values.dtype)], dim=-1)  # (B, L, 2F)
        x = self.project_inp(x)  # (B, L, D)
        if self.config.scale_input:
            x = x * math.sqrt(self.config.d_model)
        x = self.pos_enc(x)
        for layer in self.layers:
            x = layer(x, src_key_padding_mask=padding)
        return F.relu(x)

    def forward(self, values: Tensor, padding: Tensor, mask: Tensor | None = None) -> Tensor:
        """Reconstruction of every value, (B, L, F)."""
        return self.output_layer(self.dropout(self.encode(values, padding, mask)))

    def embed(self, values: Tensor, padding: Tensor) -> Tensor:
        """Chunk embeddings (B, D): mean of ``encode`` over the non-padded steps, nothing hidden."""
        hidden = self.encode(values, padding)  # (B, L, D)
        valid = (~padding).unsqueeze(-1).to(hidden.dtype)  # (B, L, 1)
        return (hidden * valid).sum(dim=1) / valid.sum(dim=1).clamp(min=1.0)

    def n_parameters(self) -> int:
        return sum(p.numel() for p in self.parameters())
