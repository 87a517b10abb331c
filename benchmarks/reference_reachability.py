"""Reference implementations of the reachability core, for the tests and the benchmarks only
(docs/reachability.md, "Reference implementations"): the explicit matrix zonotope with CORA's
product, the data-driven model's collapsed product on zonotope objects, a naive propagation with
the explicit M_Σ, and the physics bound's R_k as a zonotope. The pipeline uses none of them: it
propagates on bare arrays (``reachable_sets``) and draws the physics bound with
``selection.physics.physics_sets``.

Tests import this module with the ``benchmarks`` folder on ``sys.path``.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

from ped_pipeline.reachability import (
    DataDrivenModel,
    ReachabilityOptions,
    SortedSupport2D,
    Zonotope,
    reachable_sets,
)
from ped_pipeline.reachability.data_driven import DT, PAPER_X0, transitions


@dataclass(frozen=True)
class MatrixZonotope:
    """Matrix zonotope ⟨C, {G_j}⟩ = {C + Σ_j α_j G_j : |α_j| ≤ 1} (docs/method.md §4).

    Attributes:
        center: C, shape (n, m).
        generators: G_j stacked, shape (N, n, m).
    """

    center: np.ndarray
    generators: np.ndarray

    def __matmul__(self, zonotope: Zonotope) -> Zonotope:
        """Product with a zonotope ⟨z, H⟩ ⊂ R^m in CORA semantics (``mtimes``), generators as
        columns: centre Cz, generators [CH, G_1 z … G_N z, G_j h_k for every j, k].

        An over-approximation of {Ax : A ∈ M, x ∈ Z} (the bilinear terms get their own factors).
        Memory O(N·n·q): for small data; :func:`product` is the exact collapse.
        """
        if not isinstance(zonotope, Zonotope):
            return NotImplemented
        c, g = self.center, self.generators
        z, h = zonotope.center, zonotope.generators
        gz = np.einsum("jnm,m->nj", g, z)  # (n, N): column j is G_j z
        gh = np.einsum("jnm,mk->njk", g, h).reshape(c.shape[0], -1)  # (n, N·q): G_j h_k
        return Zonotope(c @ z, np.hstack([c @ h, gz, gh]))


def matrix_zonotope(model: DataDrivenModel) -> MatrixZonotope:
    """The explicit M_Σ: centre C, generators −w_l p_iᵀ for every (l, i), shape (r·T, 2, 4)."""
    w = model.W.generators  # (2, r)
    gens = -w.T[:, None, :, None] * model.Pt.T[None, :, None, :]  # (r, T, 2, 4)
    return MatrixZonotope(model.C.copy(), gens.reshape(-1, 2, model.Pt.shape[0]))


def data_factor(model: DataDrivenModel, zonotope: Zonotope) -> float:
    """s = h_{Z_P}(z) + Σ_j h_{Z_P}(h_j) for Z = ⟨z, H⟩ ⊂ R⁴ (exact), or ŝ ≥ s with Ẑ_P.

    Generators zero in the input block use ⟨0, P[:, :2]ᵀ⟩, those zero in the position block
    ⟨0, P[:, 2:]ᵀ⟩ (O(log T) each); any other generator costs an O(T) sum.
    """
    z, h = zonotope.center, zonotope.generators
    if model.zp_reduced is not None:
        g = model.zp_reduced
        return float(np.abs(z @ g).sum() + np.abs(h.T @ g).sum())
    s = np.abs(z @ model.Pt).sum()  # centre term, exact O(T)
    x_only = ~np.any(h[2:] != 0, axis=0)
    u_only = ~np.any(h[:2] != 0, axis=0) & ~x_only
    mixed = ~(x_only | u_only)
    if x_only.any():
        s += SortedSupport2D(model.Pt[:2])(h[:2, x_only].T).sum()
    if u_only.any():
        s += SortedSupport2D(model.Pt[2:])(h[2:, u_only].T).sum()
    if mixed.any():
        s += np.abs(h[:, mixed].T @ model.Pt).sum()
    return float(s)


def product(model: DataDrivenModel, zonotope: Zonotope) -> tuple[Zonotope, float]:
    """M_Σ · Z by the exact collapse ⟨Cz, [CH, s·w₁ … s·w_r]⟩, and s (docs/method.md §4)."""
    s = data_factor(model, zonotope)
    g = np.hstack([model.C @ zonotope.generators, s * model.W.generators])
    return Zonotope(model.C @ zonotope.center, g), s


def product_cartesian(model: DataDrivenModel, r: Zonotope, u: Zonotope) -> tuple[Zonotope, float]:
    """M_Σ · (R × U) for R, U ⊂ R² without forming R × U, and s.

    The generators of R × U are [g; 0] (from R) or [0; g] (from U), so
    s = h_{Z_P}([c_R; c_U]) + Σ_j h_x(g_R,j) + Σ_j h_u(g_U,j) with the 2-D support functions
    h_x, h_u of ⟨0, P[:, :2]ᵀ⟩ and ⟨0, P[:, 2:]ᵀ⟩: O(T) for the centre, O(log T) per generator.
    """
    if model.zp_reduced is not None:
        return product(model, r.cart_prod(u))
    z = np.concatenate([r.center, u.center])
    s = (
        float(np.abs(z @ model.Pt).sum())
        + model.position_term(r.generators)
        + SortedSupport2D(model.Pt[2:]).total(u.generators)
    )
    g = np.hstack([model.C[:, :2] @ r.generators, model.C[:, 2:] @ u.generators])
    return Zonotope(model.C @ z, np.hstack([g, s * model.W.generators])), s


def naive_reachable_sets(
    history: ArrayLike,
    p0: ArrayLike,
    steps: int = 48,
    options: ReachabilityOptions | None = None,
    **overrides,
) -> list[Zonotope]:
    """R₀ … R_steps by the textbook recursion R_{k+1} = reduce(M_Σ·(R_k × U_k) ⊕ W) with the
    explicit matrix zonotope (r·T generator matrices, CORA's product: r·T·(q + 1) generators per
    step before the reduction), the input sets U_k of :func:`reachable_sets` with the same
    options. An outer approximation of the collapsed product's sets; its cost grows with T·q."""
    opts = options or ReachabilityOptions()
    if overrides:
        opts = dataclasses.replace(opts, **overrides)
    h, p = np.asarray(history, dtype=np.float64), np.asarray(p0, dtype=np.float64)
    inputs = reachable_sets(h, p, steps=steps, options=opts).input_sets
    d, x_plus, _ = transitions(h, p, opts.input_definition, opts.frame, opts.dt)
    model = DataDrivenModel.from_data(d, x_plus, opts.noise, opts.noise_quantile, opts.zp_reduction)
    explicit = matrix_zonotope(model)
    r = Zonotope(p, np.array(opts.x0_generators).reshape(2, -1))
    sets = [r]
    for u in inputs:
        r = (explicit @ r.cart_prod(u) + model.W).reduce(opts.order)
        sets.append(r)
    return sets


def physics_set(
    k: int,
    a_max: float,
    *,
    dt: float = DT,
    x0_generators=PAPER_X0,
    p0: np.ndarray | None = None,
    v0: np.ndarray | None = None,
) -> Zonotope:
    """R_k of the physics bound as a zonotope (centred at 0 when p₀, v₀ are not given)."""
    t = k * dt
    h = 0.5 * a_max * t * t
    g = np.hstack([np.asarray(x0_generators, dtype=np.float64), h * np.eye(2)])
    c = (
        np.zeros(2)
        if p0 is None
        else np.asarray(p0, float) + (0 if v0 is None else np.asarray(v0, float) * t)
    )
    return Zonotope(c, g)
