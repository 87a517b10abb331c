"""Data-driven reachability with matrix zonotopes (Alanwar et al.; docs/method.md §4).

From the transitions of K history chunks, D = [X₋; U₋] ∈ R^{4×T} and X₊ ∈ R^{2×T}, the set of linear
models x₊ = [A B][x; u] + w, w ∈ W, consistent with the data is the matrix zonotope

    M_Σ = (X₊ − M_w)·D^†,   centre C = (X₊ − c_w 1ᵀ)D^†,   generators −w_l p_iᵀ (rank one),

with p_iᵀ the i-th row of P = D^† (T × 4). Reachable sets follow the recursion

    R₀ = X₀,   R_{k+1} = reduce(M_Σ · (R_k × U_k) ⊕ W).

Every generator of M_Σ is a multiple of some w_l, so the product collapses exactly (docs/method.md §4):

    M_Σ · ⟨z, H⟩ = ⟨Cz, [CH, s·w₁, …, s·w_r]⟩,   s = h_{Z_P}(z) + Σ_j h_{Z_P}(h_j),   Z_P = ⟨0, Pᵀ⟩.

Each generator of R_k × U_k is zero in its position block or in its input block, so each h_{Z_P}(h_j)
is the support function of the 2-D zonotope ⟨0, P[:, :2]ᵀ⟩ or ⟨0, P[:, 2:]ᵀ⟩ and costs O(log T)
after one sort (:class:`~ped_pipeline.reachability.zonotope.SortedSupport2D`); the centre term
h_{Z_P}(z) stays an exact O(T) sum. Memory is linear in T: no T × T or T × 2 × T array exists.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from functools import cached_property
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ped_pipeline.constants import DT  # SinD sample period

from .compiled import centre_path, generator_path, support_sums
from .zonotope import (
    SortedSupport2D,
    SortedSupports2D,
    Zonotope,
    area_2d,
    gauge_2d,
    reduce_girard,
    sorted_supports,
)

FloatArray = NDArray[np.float64]

PAPER_NOISE = ((0.005,), (0.005,))  # W = ⟨0, [0.005; 0.005]⟩ of the paper
PAPER_X0 = ((0.5, 0.0, 0.25), (0.0, 0.5, 0.15))  # X₀ = ⟨p₀, G₀⟩ of the paper

_CHOICES = {
    "input_set": ("deviation", "signed_max"),
    "input_definition": ("finite_difference", "measured"),
    "frame": ("relative", "absolute"),
}


# ---------------------------------------------------------------------------------- options
def _matrix_option(name: str, value: Any, rows: int = 2) -> tuple[tuple[float, ...], ...]:
    """A (rows, q) real matrix option as a tuple of row tuples (hashable, YAML-friendly)."""
    try:
        m = np.array(value, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{name} must be a real ({rows}, q) matrix, got {value!r}") from exc
    if m.ndim == 1 and m.size == 0:
        m = m.reshape(rows, 0)
    if m.ndim != 2 or m.shape[0] != rows or not np.all(np.isfinite(m)):
        raise ValueError(
            f"{name} must be a finite ({rows}, q) matrix with generators as columns, "
            f"got shape {m.shape}"
        )
    return tuple(tuple(float(v) for v in row) for row in m)


@dataclass(frozen=True)
class ReachabilityOptions:
    """Every choice of the data-driven reachability, with sound defaults (docs/method.md §4, §8).

    Build it from a parameters dict with ``ReachabilityOptions(**params)``; invalid values raise a
    ``ValueError`` that names the option.

    Attributes:
        order: Girard reduction order of every R_k (paper 50).
        x0_generators: generators (2, q) of X₀ = ⟨p₀, G₀⟩ (paper [[0.5, 0, 0.25], [0, 0.5, 0.15]]).
        noise: ``"fitted"`` (default): the box ⟨0, diag(h)⟩ whose half-widths h are the
            ``noise_quantile`` of |x_{k+1} − C[x_k; u_k]| per axis over the history;
            ``"paper"``: ⟨0, [0.005; 0.005]⟩; or an explicit generator matrix (2, r), centre 0.
        noise_quantile: quantile in (0, 1] of the absolute residuals that the fitted W covers
            (1.0 = all of them: the data-driven guarantee holds).
        input_set: ``"deviation"`` (default): U_k = ⟨mean_k, diag(max_i |u_i[k] − mean_k|)⟩;
            ``"signed_max"`` (reference code): half-widths diag(max_i u_i[k]).
        input_definition: ``"finite_difference"`` (default): u_k = (x_{k+1} − x_k)/dt, the data
            then satisfy x₊ = x + dt·u exactly; ``"measured"`` (paper): the measured velocity v_k.
        frame: ``"relative"`` (default): each history chunk translated so that its row 0 is at
            p₀; ``"absolute"`` (paper): the chunks as given.
        dt: sample period in s, used by the finite-difference input.
        zp_reduction: ``None`` (default, exact s) or a Girard order for a sound outer
            approximation Ẑ_P ⊇ Z_P (ŝ ≥ s, cost per step independent of T).
    """

    order: int = 50
    x0_generators: tuple[tuple[float, ...], ...] = PAPER_X0
    noise: str | tuple[tuple[float, ...], ...] = "fitted"
    noise_quantile: float = 1.0
    input_set: str = "deviation"
    input_definition: str = "finite_difference"
    frame: str = "relative"
    dt: float = DT
    zp_reduction: int | None = None

    def __post_init__(self) -> None:
        def fix(name: str, value: Any) -> None:
            object.__setattr__(self, name, value)

        if isinstance(self.order, bool) or not isinstance(self.order, int | np.integer):
            raise ValueError(f"order must be an integer ≥ 1, got {self.order!r}")
        if self.order < 1:
            raise ValueError(f"order must be an integer ≥ 1, got {self.order!r}")
        fix("order", int(self.order))
        fix("x0_generators", _matrix_option("x0_generators", self.x0_generators))
        if isinstance(self.noise, str):
            if self.noise not in ("fitted", "paper"):
                raise ValueError(
                    f"noise must be 'fitted', 'paper' or a (2, r) generator matrix, "
                    f"got {self.noise!r}"
                )
        else:
            fix("noise", _matrix_option("noise", self.noise))
        q = self.noise_quantile
        if isinstance(q, bool) or not isinstance(q, int | float | np.floating) or not 0 < q <= 1:
            raise ValueError(f"noise_quantile must be a number in (0, 1], got {q!r}")
        fix("noise_quantile", float(q))
        for name, choices in _CHOICES.items():
            value = getattr(self, name)
            if not isinstance(value, str) or value not in choices:
                raise ValueError(f"{name} must be one of {choices}, got {value!r}")
        dt = self.dt
        if isinstance(dt, bool) or not isinstance(dt, int | float | np.floating):
            raise ValueError(f"dt must be a positive number of seconds, got {dt!r}")
        if not (math.isfinite(dt) and dt > 0):
            raise ValueError(f"dt must be a positive number of seconds, got {dt!r}")
        fix("dt", float(dt))
        zr = self.zp_reduction
        if zr is not None:
            if isinstance(zr, bool) or not isinstance(zr, int | np.integer) or zr < 1:
                raise ValueError(f"zp_reduction must be None or an integer ≥ 1, got {zr!r}")
            fix("zp_reduction", int(zr))


_DEFAULT_OPTIONS = ReachabilityOptions()


class DataDrivenModel:
    """The matrix zonotope M_Σ = (X₊ − M_w)·D^† kept in factored form (C, Pᵀ, W) (docs/method.md §4).

    Use :meth:`from_data`. :func:`reachable_sets` takes the collapsed product M_Σ·(R × U) from
    its terms (the centre terms h_{Z_P}(z) and :meth:`position_term`); the explicit M_Σ and the
    product on zonotope objects are reference implementations in
    ``benchmarks/reference_reachability.py``.

    Attributes:
        C: centre of M_Σ, (2, 4) = [A B] of the least-squares model when c_w = 0.
        Pt: Pᵀ = (D^†)ᵀ, (4, T).
        W: the noise zonotope ⟨c_w, [w_1 … w_r]⟩.
        residual_share: share of the residuals X₊ − C·D that lie in W − c_w (1.0: the data are
            consistent with M_Σ, and the true model, if linear with noise in W, lies in M_Σ).
        zp_reduced: generators (4, q̂) of the sound outer approximation Ẑ_P, or None.
    """

    def __init__(
        self,
        C: FloatArray,
        Pt: FloatArray,
        W: Zonotope,
        residual_share: float,
        zp_reduction: int | None = None,
    ) -> None:
        self.C = C
        self.Pt = Pt
        self.W = W
        self.residual_share = residual_share
        self.zp_reduced = None if zp_reduction is None else reduce_girard(Pt, zp_reduction)
        if self.zp_reduced is None:
            self._support_x = SortedSupport2D(Pt[:2])  # ⟨0, P[:, :2]ᵀ⟩, sorted once
        zp = Pt if self.zp_reduced is None else self.zp_reduced
        # h_{Z_P}([0; e_a]) = Σ_i |p_i,2+a|: the input term of an axis-aligned (box) U_k.
        self._u_axes = np.abs(zp[2:]).sum(axis=1)

    @property
    def T(self) -> int:
        """Number of data columns (transitions)."""
        return int(self.Pt.shape[1])

    @classmethod
    def from_data(
        cls,
        d: FloatArray,
        x_plus: FloatArray,
        noise: str | ArrayLike | Zonotope = "fitted",
        noise_quantile: float = 1.0,
        zp_reduction: int | None = None,
    ) -> DataDrivenModel:
        """M_Σ from the data D = [X₋; U₋] (4, T) and X₊ (2, T) (views are fine).

        P = D^† = Dᵀ(DDᵀ)⁺ through the 4 × 4 Gram matrix (O(T); the identity holds for any rank).
        ``noise``: ``"fitted"`` (box, centre 0, half-widths = the ``noise_quantile`` of the
        absolute least-squares residuals per axis), ``"paper"``, a (2, r) generator matrix
        (centre 0) or a :class:`Zonotope`.
        """
        if isinstance(noise, str) and noise not in ("fitted", "paper"):
            raise ValueError(f"noise must be 'fitted', 'paper' or generators, got {noise!r}")
        t = np.array([d.shape[1]])
        fit = _fit_models(d[None], x_plus[None], t, noise, noise_quantile)
        w = Zonotope(fit.w_center, fit.w_generators[0])
        return cls(fit.C[0], fit.Pt[0], w, float(fit.share[0]), zp_reduction)

    def position_term(self, g: FloatArray) -> float:
        """Σ_j h_{Z_P}([g_j; 0]) for position generators g (2, q): O(q log T) exact, or with Ẑ_P."""
        if self.zp_reduced is not None:
            return float(np.abs(g.T @ self.zp_reduced[:2]).sum())
        return self._support_x.total(g)


# ---------------------------------------------------------------------------------- data
def transitions(
    history: FloatArray, p0: FloatArray, input_definition: str, frame: str, dt: float
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """D = [X₋; U₋] (4, T), X₊ (2, T) (T = K·(L−1)) and the inputs per chunk step (2, K, L−1).

    Column i = chunk·(L−1) + step. ``frame="relative"`` translates each chunk so that its row 0 is
    at p₀ (docs/method.md §8). The finite-difference input of step k is (x_{k+1} − x_k)/dt, so both input
    definitions use the transitions k = 0..L−2.
    """
    k, length = history.shape[:2]
    d = np.empty((4, k, length - 1))  # x, y, u_x, u_y of every transition
    x_plus = np.empty((2, k, length - 1))
    for a in range(2):  # per coordinate: every operation runs along the time axis
        pos = history[:, :, a]  # (K, L)
        if frame == "relative":
            offset = p0[a] - pos[:, :1]
            np.add(pos[:, :-1], offset, out=d[a])
            np.add(pos[:, 1:], offset, out=x_plus[a])
        else:
            d[a] = pos[:, :-1]
            x_plus[a] = pos[:, 1:]
        if input_definition == "finite_difference":
            np.subtract(x_plus[a], d[a], out=d[2 + a])
            d[2 + a] /= dt
        else:
            d[2 + a] = history[:, :-1, 2 + a]
    t = k * (length - 1)
    return d.reshape(4, t), x_plus.reshape(2, t), d[2:]


def input_sets(inputs: FloatArray, rule: str) -> tuple[FloatArray, FloatArray]:
    """Centres and half-widths, each (L−1, 2), of the box input sets U_k, k = 0..L−2, from the
    inputs (2, K, L−1) (docs/method.md §4): centre = mean over chunks of u_i[k]; half-widths
    max_i |u_i[k] − mean_k| (``"deviation"``) or the signed max_i u_i[k] (``"signed_max"``, the
    reference code; the sign of a generator does not change the set)."""
    mean = inputs.mean(axis=1)  # (2, L−1)
    if rule == "deviation":
        half = np.abs(inputs - mean[:, None, :]).max(axis=1)
    else:
        half = inputs.max(axis=1)
    return mean.T, half.T


@dataclass(frozen=True)
class _Fit:
    """B data-driven models in padded arrays (columns past each T are zero): C (B, 2, 4),
    Pᵀ (B, 4, T_max), W = ⟨w_center, w_generators[b]⟩ (w_center (2,), generators (B, 2, r)) and
    the residual share (B,)."""

    C: FloatArray
    Pt: FloatArray
    w_center: FloatArray
    w_generators: FloatArray
    share: FloatArray


def _fit_models(
    d: FloatArray,
    x_plus: FloatArray,
    t: NDArray[np.int64],
    noise: str | ArrayLike | Zonotope,
    noise_quantile: float,
) -> _Fit:
    """:meth:`DataDrivenModel.from_data` of B data sets at once: D (B, 4, T_max), X₊ (B, 2, T_max)
    with zero columns past each one's T (``t`` (B,)); zero columns change no Gram matrix, no
    column of Pᵀ and no residual, so each model is its own data's."""
    pt = np.linalg.pinv(d @ d.transpose(0, 2, 1), hermitian=True) @ d  # Pᵀ = (DDᵀ)⁺D
    c_ls = x_plus @ pt.transpose(0, 2, 1)  # X₊P, (B, 2, 4)
    residuals = c_ls @ d
    np.subtract(x_plus, residuals, out=residuals)  # X₊ − C·D, (B, 2, T_max), 0 past T
    real = np.arange(d.shape[2])[None, :] < t[:, None]
    box = isinstance(noise, str) and noise == "fitted"
    if box:
        if noise_quantile >= 1:  # the padding's zeros never exceed the largest |residual|
            half = np.maximum(residuals.max(axis=2), -residuals.min(axis=2))
        else:
            half = _quantile(np.abs(residuals), real, noise_quantile)
        w_center, w_gens = np.zeros(2), half[:, :, None] * np.eye(2)[None]
    else:
        if isinstance(noise, Zonotope):
            w = noise
        else:
            paper = isinstance(noise, str) and noise == "paper"
            w = Zonotope(np.zeros(2), np.asarray(PAPER_NOISE if paper else noise, dtype=float))
        w_center = np.asarray(w.center)
        w_gens = np.broadcast_to(w.generators, (len(d), *w.generators.shape))
    # C = (X₊ − c_w 1ᵀ)P = X₊P − c_w (Σ_i p_i)ᵀ. The residuals w.r.t. C are the least-squares
    # residuals (for c_w = 0); their share inside W − c_w is the diagnostic.
    c = c_ls
    if w_center.any():
        c = c_ls - w_center[None, :, None] * pt.sum(axis=2)[:, None, :]
        residuals = (x_plus - c @ d) * real[:, None, :]
    if box:  # Zonotope.contains of the box diag(h), per axis: |r_a| ≤ h_a + 1e-9·max(1, h_a)
        slack = half + 1e-9 * np.maximum(1.0, half)
        inside = (np.abs(residuals) <= slack[:, :, None]).all(axis=1)
    else:
        points = residuals.transpose(0, 2, 1).reshape(-1, 2)
        inside = Zonotope(np.zeros(2), w.generators).contains(points).reshape(real.shape)
    share = (inside & real).sum(axis=1) / t
    return _Fit(c, pt, w_center, w_gens, share)


def _quantile(values: FloatArray, real: NDArray[np.bool_], q: float) -> FloatArray:
    """np.quantile(·, q) (linear) of each row's real entries of ``values`` (B, 2, T): (B, 2)."""
    ordered = np.sort(np.where(real[:, None, :], values, np.inf), axis=2)
    at = q * (real.sum(axis=1) - 1)  # (B,)
    low = np.floor(at).astype(np.int64)
    high = np.minimum(low + 1, real.sum(axis=1) - 1)
    frac = (at - low)[:, None]
    a = np.take_along_axis(ordered, np.broadcast_to(low[:, None, None], (len(at), 2, 1)), 2)[..., 0]
    b = np.take_along_axis(ordered, np.broadcast_to(high[:, None, None], (len(at), 2, 1)), 2)[
        ..., 0
    ]
    # numpy's lerp: a + (b − a)·f, and b − (b − a)·(1 − f) from f = 0.5 on
    return np.where(frac >= 0.5, b - (b - a) * (1 - frac), a + (b - a) * frac)


@dataclass(frozen=True)
class PreparedHistory:
    """What the reachable sets of every pedestrian from one history share (docs/reachability.md,
    "Batches"): cache it per history (the predictor does, per cluster) and give it to
    :func:`reachable_sets_batch` with each pedestrian's p₀.

    Attributes:
        d, x_plus: D = [X₋; U₋] (4, T) and X₊ (2, T) with each chunk's row 0 at the origin
            (``frame: relative``: p₀ is added per pedestrian) or as recorded (``absolute``).
        u_center, u_half: the input boxes U_0 … U_{steps−1}, (steps, 2) each (the last one
            repeated past the chunk length): they do not depend on p₀.
        model: ``frame: absolute``: the data-driven model itself (D does not depend on p₀), with
            Pᵀ and its sorted supports; None in the relative frame.
        options: the options it was prepared with.
    """

    d: FloatArray
    x_plus: FloatArray
    u_center: FloatArray
    u_half: FloatArray
    model: DataDrivenModel | None
    options: ReachabilityOptions

    @property
    def T(self) -> int:
        return int(self.d.shape[1])

    @property
    def nbytes(self) -> int:
        """Bytes held (what a cache counts): the arrays, and the model's Pᵀ and sorted support."""
        model = 0
        if self.model is not None:
            model = self.model.Pt.nbytes + 3 * self.model.Pt.shape[1] * 8
        return self.d.nbytes + self.x_plus.nbytes + 2 * self.u_center.nbytes + model


def prepare_history(
    history: ArrayLike, steps: int = 48, options: ReachabilityOptions | None = None
) -> PreparedHistory:
    """The p₀-independent part of :func:`reachable_sets` for ``history`` (K, L, 4): checked, its
    transitions, input sets and (absolute frame) its model. Raises ``ValueError`` as
    :func:`reachable_sets` does."""
    opts = _DEFAULT_OPTIONS if options is None else options
    h, _ = _validated(history, np.zeros(2), steps)
    # In the relative frame each chunk is moved so that its row 0 is at the origin (p₀ = 0); p₀ is
    # added per pedestrian (transitions with p₀ = 0 give exactly pos − pos[row 0]).
    d, x_plus, inputs = transitions(h, np.zeros(2), opts.input_definition, opts.frame, opts.dt)
    u_center, u_half = input_sets(inputs, opts.input_set)
    used = np.minimum(np.arange(steps), len(u_center) - 1)  # past the chunk: the last input set
    model = None
    if opts.frame == "absolute":
        model = DataDrivenModel.from_data(
            d, x_plus, opts.noise, opts.noise_quantile, opts.zp_reduction
        )
    for array in (d, x_plus):
        array.flags.writeable = False
    return PreparedHistory(d, x_plus, u_center[used], u_half[used], model, opts)


def _relative_models(
    histories: list[PreparedHistory], p0: FloatArray, opts: ReachabilityOptions
) -> tuple[_Fit, NDArray[np.int64]]:
    """The models of B pedestrians in the relative frame (D and X₊ of each one's history with
    p₀ added to the positions), fitted together; and their T (B,)."""
    t = np.array([h.T for h in histories], dtype=np.int64)
    width = int(t.max())
    d = np.zeros((len(t), 4, width))
    x_plus = np.zeros((len(t), 2, width))
    rows: dict[int, list[int]] = {}
    for b, h in enumerate(histories):  # pedestrians by history (the cache shares them)
        rows.setdefault(id(h), []).append(b)
    for at in rows.values():  # one assignment per distinct history
        h = histories[at[0]]
        d[at, :, : h.T] = h.d
        x_plus[at, :, : h.T] = h.x_plus
    shift = p0[:, :, None] * (np.arange(width)[None, :] < t[:, None])[:, None, :]
    d[:, :2] += shift  # p₀ on the real columns, the padding stays zero
    x_plus += shift
    return _fit_models(d, x_plus, t, opts.noise, opts.noise_quantile), t


class _BatchModels:
    """The data-driven models of a batch, M of them, and which one each pedestrian uses (owner):
    the arrays of the recursion (C, W, the input axes' terms), the centre terms' matrix and the
    sorted supports of the position terms (or Ẑ_P with ``zp_reduction``)."""

    def __init__(
        self,
        histories: list[PreparedHistory],
        p0: FloatArray,
        opts: ReachabilityOptions,
    ) -> None:
        if opts.frame == "absolute":  # shared models, cached with their histories
            models, owner = {}, []
            for h in histories:  # one dictionary entry per distinct history
                owner.append(models.setdefault(id(h), (len(models), h.model))[0])
            fitted = [m for _, m in models.values()]
            self.owner = np.array(owner, dtype=np.int64)
            t = np.array([m.T for m in fitted], dtype=np.int64)
            self.C = np.stack([m.C for m in fitted])[self.owner]
            self.w_center = fitted[0].W.center
            self.w_generators = np.stack([m.W.generators for m in fitted])[self.owner]
            self.share = np.array([m.residual_share for m in fitted])[self.owner]
            pt = np.zeros((len(fitted), 4, t.max()))
            for i, m in enumerate(fitted):  # one copy per distinct history
                pt[i, :, : m.T] = m.Pt
            zp = [m.zp_reduced for m in fitted]
            sorted_blocks = None if opts.zp_reduction else [m._support_x.block() for m in fitted]
        else:  # one model per pedestrian (its p₀ moves the data)
            fit, t = _relative_models(histories, p0, opts)
            self.owner = np.arange(len(histories))
            self.C, self.w_center, self.w_generators, self.share = (
                fit.C,
                fit.w_center,
                fit.w_generators,
                fit.share,
            )
            pt = fit.Pt
            zp = (
                [reduce_girard(pt[i, :, :n], opts.zp_reduction) for i, n in enumerate(t)]
                if opts.zp_reduction
                else None
            )
            sorted_blocks = None if opts.zp_reduction else [sorted_supports(pt, t)]
        self.T = t[self.owner]
        self.Pt = pt  # (M, 4, T_max), zero past each T
        if opts.zp_reduction:
            width = max(z.shape[1] for z in zp)
            self.zp = np.zeros((len(zp), 4, width))
            for i, z in enumerate(zp):  # zp_reduction only: one Girard reduction per model
                self.zp[i, :, : z.shape[1]] = z
        else:
            self.zp = None
        # the sorted supports of the position terms (one block, in the relative frame: no copy)
        self.supports = None if sorted_blocks is None else SortedSupports2D(sorted_blocks)
        # h_{Z_P}([0; e_a]) = Σ_i |p_i,2+a|: the input term of an axis-aligned (box) U_k.
        self.u_axes = np.abs((pt if self.zp is None else self.zp)[:, 2:]).sum(axis=2)[self.owner]

    def centre_terms(self, z: FloatArray) -> FloatArray:
        """h_{Z_P}(z_bk) for each pedestrian's points z (B, S, 4): (B, S), over each one's own T
        columns of Pᵀ (all of Ẑ_P's with ``zp_reduction``), compiled
        (:func:`~.compiled.support_sums`)."""
        if self.zp is None:
            zp, columns = self.Pt, self.T
        else:
            zp, columns = self.zp, np.full(len(z), self.zp.shape[2])
        return support_sums(
            _compiled_argument(z.transpose(0, 2, 1)),
            _compiled_argument(zp),
            _compiled_argument(self.owner),
            _compiled_argument(columns),
        )

    def position_support(
        self,
    ) -> tuple[FloatArray, FloatArray, FloatArray, NDArray[np.int64]]:
        """What :func:`~.compiled.generator_path` reads for the position terms: the sorted
        supports' keys (M, w) and prefix sums (M, 2, w + 1) (empty with ``zp_reduction``), Ẑ_P
        (M, 4, q̂) (no rows without it), and each pedestrian's model."""
        if self.zp is not None:
            return np.zeros((0, 0)), np.zeros((0, 2, 0)), self.zp, self.owner
        return (*self.supports.arrays, np.zeros((0, 4, 0)), self.owner)


# ---------------------------------------------------------------------------------- recursion
@dataclass(frozen=True)
class ReachabilityResult:
    """Reachable sets R₀ … R_steps and the diagnostics of the data-driven model.

    The sets are kept as arrays (a batch's pedestrians share them); :attr:`sets` gives them as
    zonotopes, built when first read.

    Attributes:
        centers: (steps + 1, 2), the centre of R_0 = X₀ (at p₀) … R_steps.
        generators: (steps, 2, q), the generators of R_1 … R_steps, zero columns past counts.
        counts: (steps,), each R_k's number of generators.
        x0_generators: R_0's generators (X₀ about p₀).
        T: number of data columns (transitions) used.
        W: the noise zonotope.
        residual_share: share of the residuals x_{k+1} − C[x_k; u_k] that lie in W.
        s: data-driven factor s_k of each step k = 0..steps−1 (the length of the s·w_l terms).
        C: centre of M_Σ, (2, 4) ≈ [I, dt·I].
        input_centers, input_half_widths: (steps, 2) each, the boxes U_k used (the last one
            repeated past the chunk length); :attr:`input_sets` gives them as zonotopes.
        options: the options used.
        finite: every set's centre and generators are finite (the fallback chain's test).
    """

    centers: FloatArray
    generators: FloatArray
    counts: NDArray[np.int64]
    x0_generators: FloatArray
    T: int
    W: Zonotope
    residual_share: float
    s: FloatArray
    C: FloatArray
    input_centers: FloatArray
    input_half_widths: FloatArray
    options: ReachabilityOptions
    finite: bool = True

    @cached_property
    def sets(self) -> list[Zonotope]:
        """[R₀ = X₀, R₁, …, R_steps], 2-D zonotopes (R_k is the set k·dt after p₀)."""
        rest = zip(self.centers[1:], self.generators, self.counts.tolist(), strict=True)
        return [Zonotope(self.centers[0], self.x0_generators)] + [
            Zonotope._trusted(c, g[:, :n]) for c, g, n in rest
        ]

    @property
    def input_sets(self) -> list[Zonotope]:
        """U_0 … U_{steps−1} = ⟨m_k, diag(h_k)⟩ as used."""
        return [
            Zonotope(m, np.diag(h))
            for m, h in zip(self.input_centers, self.input_half_widths, strict=True)
        ]

    def areas(self) -> FloatArray:
        """Exact area of every R_k, m²."""
        x0 = Zonotope(self.centers[0], self.x0_generators).area()
        return np.concatenate([[x0], area_2d(self.generators)])

    def gauges(self, truth: ArrayLike) -> tuple[FloatArray, FloatArray]:
        """Gauge and exact area of R_1 … R_S against the truth (S, 2), k = 1 … S steps after p₀
        (S ≤ steps), in one batched call: the gauge of row k is the smallest s ≥ 0 with
        truth_k ∈ c_k + s·(R_k − c_k) (:func:`~ped_pipeline.reachability.zonotope.gauge_2d`;
        ≤ 1 iff inside, up to round-off)."""
        x = np.asarray(truth, dtype=np.float64)
        if x.ndim != 2 or x.shape[1] != 2 or len(x) > len(self.sets) - 1:
            raise ValueError(
                f"truth must have shape (S, 2) with S ≤ {len(self.sets) - 1}, got {x.shape}"
            )
        generators = self.generators[: len(x)]
        return gauge_2d(self.centers[1 : len(x) + 1], generators, x), area_2d(generators)


def _propagate(
    models: _BatchModels,
    x0: FloatArray,
    x0_generators: FloatArray,
    u_center: FloatArray,
    u_half: FloatArray,
    *,
    order: float,
) -> tuple[FloatArray, FloatArray, NDArray[np.int64], FloatArray]:
    """R₀ = X₀, R_{k+1} = reduce(M_Σ·(R_k × U_k) ⊕ W) for box inputs U_k = ⟨m_k, diag(h_k)⟩, for B
    pedestrians at once (X₀ = ⟨x0[b], x0_generators⟩, inputs (B, steps, 2)).

    The arithmetic of ``(product_cartesian(model, R, U)[0] + model.W).reduce(order)``
    (benchmarks/reference_reachability.py) on bare arrays, with what does not depend on R_k
    computed for all steps at once: C_u·diag(h_k) = C_u * h_k, C_u m_k + c_w, the centres, the
    O(T) centre terms h_{Z_P}([c_k; m_k]) and the input terms Σ_a |h_k,a|·h_{Z_P}([0; e_a]). The
    rest is sequential in k and runs compiled (:func:`~.compiled.generator_path`). Returns the centres
    (B, steps + 1, 2), the generators of R_1 … R_steps (B, steps, 2, q) with each one's count
    (B, steps) (its generators first, zero columns after) and s (B, steps).
    """
    c = models.C
    cx = _compiled_argument(c[:, :, :2])
    u_gens = c[:, None, :, 2:] * u_half[:, :, None, :]  # (B, steps, 2, 2): C_u diag(h_k)
    u_shift = u_center @ c[:, :, 2:].transpose(0, 2, 1) + models.w_center  # C_u m_k + c_w
    # The centres do not depend on the generators: c_{k+1} = C_x c_k + C_u m_k + c_w.
    centers = centre_path(cx, _compiled_argument(u_shift), _compiled_argument(x0))
    # So the O(T) centre terms of all steps are one matrix product, and the input terms one more.
    s = models.centre_terms(np.concatenate([centers[:, :-1], u_center], axis=2))
    s = _compiled_argument(s + (np.abs(u_half) * models.u_axes[:, None, :]).sum(axis=2))
    g0 = reduce_girard(x0_generators, np.inf)  # (zero ones deleted)
    generators, counts = generator_path(
        *map(_compiled_argument, (cx, u_gens, models.w_generators)),
        s,  # the position terms are added in place
        _compiled_argument(g0),
        float(order),
        *map(_compiled_argument, models.position_support()),
    )
    return centers, generators, counts, s


def _compiled_argument(array: NDArray[Any]) -> NDArray[Any]:
    """``array`` as C-contiguous and writeable (a copy only where it is not): numba compiles one
    version of a function per layout and flag of its arguments; with these, one serves all."""
    return np.require(array, requirements=["C", "W"])


def load_compiled() -> None:
    """Load the recursion's compiled functions now (:func:`~.compiled.centre_path`, :func:`~.compiled.generator_path`),
    by one small prediction: else the first :func:`reachable_sets` of a process pays it, ~0.5 s
    from numba's cache, ~6 s to compile them the first time after an install. Called before a
    process answers many frames (``predict.process.settle_for_serving``)."""
    steps = np.arange(6.0)
    track = np.stack([steps, np.sin(steps), np.ones(6), np.cos(steps)], axis=1)  # (6, 4)
    reachable_sets(track.reshape(2, 3, 4), np.zeros(2), steps=2)


def _validated(history: ArrayLike, p0: ArrayLike, steps: int) -> tuple[FloatArray, FloatArray]:
    h = np.asarray(history, dtype=np.float64)
    if h.ndim != 3 or h.shape[2] != 4:
        raise ValueError(f"history must have shape (K, L, 4) of x, y, vx, vy, got {h.shape}")
    if h.shape[0] == 0:
        raise ValueError("history is empty (K = 0 chunks): no data for data-driven reachability")
    if h.shape[1] < 2:
        raise ValueError(
            f"history chunks need at least 2 rows (one transition), got L = {h.shape[1]}"
        )
    if not np.all(np.isfinite(h)):
        raise ValueError("history contains NaN or infinite values")
    p = np.asarray(p0, dtype=np.float64)
    if p.shape != (2,) or not np.all(np.isfinite(p)):
        raise ValueError(f"p0 must be a finite position of shape (2,), got {np.shape(p0)}")
    if isinstance(steps, bool) or not isinstance(steps, int | np.integer) or steps < 0:
        raise ValueError(f"steps must be an integer ≥ 0, got {steps!r}")
    return h, p


def reachable_sets(
    history: ArrayLike,
    p0: ArrayLike,
    steps: int = 48,
    options: ReachabilityOptions | None = None,
    **overrides: Any,
) -> ReachabilityResult:
    """Data-driven reachable sets of a pedestrian at p₀ over ``steps`` steps (docs/method.md §4).

    Args:
        history: (K, L, 4) chunks of x, y, vx, vy, in the frame and orientation the caller wants
            (rotation belongs to selection). T = K·(L−1) transitions.
        p0: last observed position, (2,).
        steps: number of steps ahead (48 = 4.8 s at dt = 0.1001 s).
        options: a :class:`ReachabilityOptions`; keyword ``overrides`` replace its fields
            (``reachable_sets(h, p0, order=20, noise="paper")``).

    Returns:
        :class:`ReachabilityResult` with ``sets`` = [R₀ … R_steps]. U_k uses chunk step k; for
        k ≥ L−1 the last input set U_{L−2} is reused.

    Raises:
        ValueError: empty history (K = 0), malformed arrays, or an invalid option (named).
    """
    opts = _DEFAULT_OPTIONS if options is None else options
    if overrides:
        opts = dataclasses.replace(opts, **overrides)
    _, p = _validated(history, p0, steps)
    return reachable_sets_batch([prepare_history(history, steps, opts)], p[None], steps, opts)[0]


def reachable_sets_batch(
    histories: list[PreparedHistory],
    p0: ArrayLike,
    steps: int = 48,
    options: ReachabilityOptions | None = None,
) -> list[ReachabilityResult]:
    """:func:`reachable_sets` of B pedestrians at once, each from its own prepared history
    (:func:`prepare_history`, shared by any number of them) and p₀ (B, 2): the models fitted
    together (relative frame; absolute: the prepared ones), the recursion run for all in one loop
    over the steps (docs/reachability.md, "Batches"). Equal to B calls of :func:`reachable_sets`
    up to round-off (and up to which of equally scored generators Girard boxes).
    """
    opts = _DEFAULT_OPTIONS if options is None else options
    p = np.asarray(p0, dtype=np.float64).reshape(-1, 2)
    if len(p) != len(histories):
        raise ValueError(f"{len(histories)} histories but {len(p)} positions p0")
    if not len(p):
        return []
    for h in histories:
        if h.options != opts or len(h.u_center) != steps:
            raise ValueError("a history was prepared with other options or steps")
    results: list[ReachabilityResult | None] = [None] * len(p)
    for bucket in _buckets(np.array([h.T for h in histories])):  # few: similar T together
        members = [histories[i] for i in bucket]
        found = _batch(_BatchModels(members, p[bucket], opts), members, p[bucket], opts)
        for i, result in zip(bucket, found, strict=True):
            results[i] = result
    return results


# Pedestrians are propagated in buckets (one recursion each) of similar T, the largest at most
# this factor of the smallest (the arrays' padding stays below 30 %), and of at most this many
# columns in all (the arrays of a bucket, ~100 bytes a column, stay within a CPU cache's reach).
BUCKET_SPREAD = 1.3
BUCKET_COLUMNS = 1 << 18


def _buckets(t: NDArray[np.int64]) -> list[NDArray[np.int64]]:
    """Positions grouped into buckets of similar T (sorted by T; a new bucket when T exceeds
    ``BUCKET_SPREAD`` times the bucket's smallest or the bucket would pass ``BUCKET_COLUMNS``)."""
    order = np.argsort(t, kind="stable")
    ordered = t[order]
    starts = [0]
    for i in range(1, len(order)):  # over the sorted sizes: cheap, and few buckets result
        full = ordered[i] * (i - starts[-1] + 1) > BUCKET_COLUMNS
        if full or ordered[i] > BUCKET_SPREAD * ordered[starts[-1]]:
            starts.append(i)
    return np.split(order, starts[1:])


def _batch(
    models: _BatchModels, histories: list[PreparedHistory], p: FloatArray, opts: ReachabilityOptions
) -> list[ReachabilityResult]:
    """:func:`reachable_sets_batch` of pedestrians with their models, in the models' order."""
    u_center = np.stack([h.u_center for h in histories])
    u_half = np.stack([h.u_half for h in histories])
    x0 = np.array(opts.x0_generators).reshape(2, -1)
    centers, generators, counts, s = _propagate(models, p, x0, u_center, u_half, order=opts.order)
    # every pedestrian's R_1 … R_S in one array, padded to the widest step (zero columns)
    n = len(p)
    padded = generators[:, :, :, : counts.max(initial=0)]
    finite = np.isfinite(centers).all(axis=(1, 2)) & np.isfinite(padded).all(axis=(1, 2, 3))
    for array in (centers, padded, counts):
        array.flags.writeable = False
    results = []
    for b in range(n):  # the answer: one result object per pedestrian
        results.append(
            ReachabilityResult(
                centers=centers[b],
                generators=padded[b],
                counts=counts[b],
                x0_generators=x0,
                T=int(models.T[b]),
                W=Zonotope(models.w_center, models.w_generators[b]),
                residual_share=float(models.share[b]),
                s=s[b],
                C=models.C[b],
                input_centers=u_center[b],
                input_half_widths=u_half[b],
                options=opts,
                finite=bool(finite[b]),
            )
        )
    return results
