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
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ped_pipeline.constants import DT  # SinD sample period

from .zonotope import SortedSupport2D, Zonotope, area_2d, gauge_2d, reduce_girard, stack_2d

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
    its terms (:meth:`centre_terms`, :meth:`position_term`); the explicit M_Σ and the product on
    zonotope objects are reference implementations in ``benchmarks/reference_reachability.py``.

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
        pt = np.linalg.pinv(d @ d.T, hermitian=True) @ d  # Pᵀ = (DDᵀ)⁺D, (4, T)
        c_ls = x_plus @ pt.T  # X₊P, (2, 4)
        residuals = c_ls @ d
        np.subtract(x_plus, residuals, out=residuals)  # X₊ − C·D, (2, T)
        if isinstance(noise, Zonotope):
            w = noise
        elif isinstance(noise, str) and noise == "fitted":
            if noise_quantile >= 1:
                half = np.maximum(residuals.max(axis=1), -residuals.min(axis=1))
            else:
                half = np.quantile(np.abs(residuals), noise_quantile, axis=1)
            w = Zonotope(np.zeros(2), np.diag(half))
        elif isinstance(noise, str) and noise == "paper":
            w = Zonotope(np.zeros(2), np.array(PAPER_NOISE))
        elif isinstance(noise, str):
            raise ValueError(f"noise must be 'fitted', 'paper' or generators, got {noise!r}")
        else:
            w = Zonotope(np.zeros(2), np.asarray(noise, dtype=np.float64))
        # C = (X₊ − c_w 1ᵀ)P = X₊P − c_w (Σ_i p_i)ᵀ. The residuals w.r.t. C are the least-squares
        # residuals (for c_w = 0); their share inside W − c_w is the diagnostic.
        c = c_ls - np.outer(w.center, pt.sum(axis=1)) if w.center.any() else c_ls
        if c is not c_ls:
            residuals = x_plus - c @ d
        share = float(np.mean(Zonotope(np.zeros(2), w.generators).contains(residuals.T)))
        return cls(c, pt, w, share, zp_reduction)

    def centre_terms(self, z: FloatArray, block: int = 1024) -> FloatArray:
        """h_{Z_P}(z_k) for many centres z (m, 4) at once: (m,). The data columns are taken in
        blocks through one reused m × ``block`` buffer (measured faster here than allocating a
        large temporary per block), so the extra memory is m × ``block``, not m × T."""
        zp = self.Pt if self.zp_reduced is None else self.zp_reduced
        out = np.zeros(len(z))
        buffer = np.empty((len(z), min(block, zp.shape[1])))
        for start in range(0, zp.shape[1], block):
            part = zp[:, start : start + block]
            tmp = buffer[:, : part.shape[1]]
            np.matmul(z, part, out=tmp)
            np.abs(tmp, out=tmp)
            out += tmp.sum(axis=1)
        return out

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


# ---------------------------------------------------------------------------------- recursion
@dataclass(frozen=True)
class ReachabilityResult:
    """Reachable sets R₀ … R_steps and the diagnostics of the data-driven model.

    Attributes:
        sets: [R₀ = X₀, R₁, …, R_steps], 2-D zonotopes (R_k is the set k·dt after p₀).
        T: number of data columns (transitions) used.
        W: the noise zonotope.
        residual_share: share of the residuals x_{k+1} − C[x_k; u_k] that lie in W.
        s: data-driven factor s_k of each step k = 0..steps−1 (the length of the s·w_l terms).
        C: centre of M_Σ, (2, 4) ≈ [I, dt·I].
        input_centers, input_half_widths: (steps, 2) each, the boxes U_k used (the last one
            repeated past the chunk length); :attr:`input_sets` gives them as zonotopes.
        options: the options used.
    """

    sets: list[Zonotope]
    T: int
    W: Zonotope
    residual_share: float
    s: FloatArray
    C: FloatArray
    input_centers: FloatArray
    input_half_widths: FloatArray
    options: ReachabilityOptions

    @property
    def input_sets(self) -> list[Zonotope]:
        """U_0 … U_{steps−1} = ⟨m_k, diag(h_k)⟩ as used."""
        return [
            Zonotope(m, np.diag(h))
            for m, h in zip(self.input_centers, self.input_half_widths, strict=True)
        ]

    def areas(self) -> FloatArray:
        """Exact area of every R_k, m²."""
        return np.array([r.area() for r in self.sets])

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
        centers, generators = stack_2d(self.sets[1 : len(x) + 1])
        return gauge_2d(centers, generators, x), area_2d(generators)


def _propagate(
    model: DataDrivenModel,
    x0: Zonotope,
    u_center: FloatArray,
    u_half: FloatArray,
    order: int,
) -> tuple[list[Zonotope], FloatArray]:
    """R₀ = X₀, R_{k+1} = reduce(M_Σ·(R_k × U_k) ⊕ W) for box inputs U_k = ⟨m_k, diag(h_k)⟩.

    The arithmetic of ``(product_cartesian(model, R, U)[0] + model.W).reduce(order)``
    (benchmarks/reference_reachability.py) on bare arrays, with what does not depend on R_k computed for all steps at once:
    C_u·diag(h_k) = C_u * h_k, C_u m_k + c_w, and the input term of s, Σ_a |h_k,a|·h_{Z_P}([0; e_a]).
    Returns [R₀ … R_steps] and s_0 … s_{steps−1}.
    """
    cx = model.C[:, :2]
    wg = model.W.generators
    steps = len(u_center)
    u_gens = model.C[None, :, 2:] * u_half[:, None, :]  # (steps, 2, 2): C_u diag(h_k)
    u_shift = u_center @ model.C[:, 2:].T + model.W.center  # (steps, 2): C_u m_k + c_w
    # The centres do not depend on the generators: c_{k+1} = C_x c_k + C_u m_k + c_w.
    centers = np.empty((steps + 1, 2))
    centers[0] = x0.center
    for k in range(steps):
        centers[k + 1] = cx @ centers[k] + u_shift[k]
    # So the O(T) centre terms h_{Z_P}([c_k; m_k]) of all steps are one matrix product, and the
    # input terms Σ_a |h_k,a|·h_{Z_P}([0; e_a]) one more.
    s = model.centre_terms(np.hstack([centers[:-1], u_center])) + np.abs(u_half) @ model._u_axes
    g = reduce_girard(x0.generators, np.inf)  # (zero generators deleted)
    sets = [x0]
    for k in range(steps):
        s[k] += model.position_term(g)  # Σ_j h_{Z_P}([g_j; 0]), O(q log T)
        g = reduce_girard(np.concatenate([cx @ g, u_gens[k], s[k] * wg, wg], axis=1), order)
        sets.append(Zonotope._trusted(centers[k + 1], g))
    return sets, s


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
    h, p = _validated(history, p0, steps)
    d, x_plus, inputs = transitions(h, p, opts.input_definition, opts.frame, opts.dt)
    model = DataDrivenModel.from_data(d, x_plus, opts.noise, opts.noise_quantile, opts.zp_reduction)
    u_center, u_half = input_sets(inputs, opts.input_set)
    last = len(u_center) - 1  # past the chunk length the last input set is reused
    used = np.minimum(np.arange(steps), last)
    u_center, u_half = u_center[used], u_half[used]
    x0 = Zonotope(p, np.array(opts.x0_generators).reshape(2, -1))
    sets, s = _propagate(model, x0, u_center, u_half, opts.order)
    return ReachabilityResult(
        sets=sets,
        T=model.T,
        W=model.W,
        residual_share=model.residual_share,
        s=s,
        C=model.C,
        input_centers=u_center,
        input_half_widths=u_half,
        options=opts,
    )
