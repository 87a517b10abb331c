"""Matrix-zonotope model, exact collapse, recursion and options (docs/method.md §4)."""

from __future__ import annotations

import itertools
import sys
import tracemalloc
from pathlib import Path

import numpy as np
import pytest

from ped_pipeline.reachability import (
    DataDrivenModel,
    ReachabilityOptions,
    ReachabilityResult,
    Zonotope,
    load_compiled,
    reachable_sets,
)
from ped_pipeline.reachability.compiled import centre_path, generator_path
from ped_pipeline.reachability.data_driven import DT, transitions

from .test_zonotope import directions

# The reference implementations live in benchmarks/ (docs/reachability.md).
sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "benchmarks"))
from reference_reachability import (  # noqa: E402
    MatrixZonotope,
    matrix_zonotope,
    product,
    product_cartesian,
)


def walks(rng: np.random.Generator, k: int = 12, length: int = 50, noise: float = 0.02):
    """(K, L, 4) pedestrian-like chunks: smooth random velocities, positions integrated with
    noise, and measured velocities that do not satisfy x₊ = x + dt·v exactly."""
    heading = rng.uniform(0, 2 * np.pi, size=(k, 1))
    speed = rng.uniform(0.8, 1.6, size=(k, 1))
    turn = np.cumsum(rng.normal(scale=0.03, size=(k, length)), axis=1)
    v = speed[..., None] * np.stack([np.cos(heading + turn), np.sin(heading + turn)], axis=2)
    steps = v * DT + rng.normal(scale=noise * DT, size=v.shape)
    pos = np.cumsum(steps, axis=1) + rng.uniform(-20, 20, size=(k, 1, 2))
    return np.concatenate([pos, v], axis=2)


def brute_force_product_support(m: MatrixZonotope, z: Zonotope, d: np.ndarray) -> np.ndarray:
    """max over independent signs of Cz + CHβ + Σα_j G_j z + Σγ_jk G_j h_k: the CORA product
    evaluated term by term, with matrices (no reshaping of generator arrays)."""
    c, g, zc, h = m.center, m.generators, z.center, z.generators
    n_g, q = len(g), h.shape[1]
    points = []
    for signs in itertools.product([-1.0, 1.0], repeat=q + n_g + n_g * q):
        beta, alpha = np.array(signs[:q]), np.array(signs[q : q + n_g])
        gamma = np.array(signs[q + n_g :]).reshape(n_g, q)
        p = c @ zc + c @ h @ beta
        for j in range(n_g):
            p = p + alpha[j] * g[j] @ zc + g[j] @ h @ gamma[j]
        points.append(p)
    return (d @ np.array(points).T).max(axis=1)


# ------------------------------------------------------------------------------ the model
def test_centre_is_identity_dt_for_exact_data(rng):
    x = rng.normal(size=(2, 80))
    u = rng.normal(size=(2, 80))
    model = DataDrivenModel.from_data(np.vstack([x, u]), x + DT * u, noise="paper")
    np.testing.assert_allclose(model.C, np.hstack([np.eye(2), DT * np.eye(2)]), atol=1e-9)
    # With the finite-difference input the history satisfies the model exactly.
    h = walks(rng)
    result = reachable_sets(h, h[0, -1, :2], steps=5)
    np.testing.assert_allclose(result.C, np.hstack([np.eye(2), DT * np.eye(2)]), atol=1e-9)
    assert result.residual_share == 1.0
    assert np.abs(result.W.generators).max() < 1e-9


def test_noise_centre_enters_the_model_centre(rng):
    d = rng.normal(size=(4, 30))
    x_plus = rng.normal(size=(2, 30))
    w = Zonotope([0.1, -0.2], [[0.01, 0.0], [0.02, 0.03]])
    model = DataDrivenModel.from_data(d, x_plus, noise=w)
    p = np.linalg.pinv(d)
    np.testing.assert_allclose(model.C, (x_plus - w.center[:, None]) @ p, atol=1e-10)
    np.testing.assert_allclose(model.Pt, p.T, atol=1e-10)


def test_matrix_zonotope_product_matches_brute_force(rng):
    m = MatrixZonotope(rng.normal(size=(2, 3)), rng.normal(size=(2, 2, 3)))
    z = Zonotope(rng.normal(size=3), rng.normal(size=(3, 2)))
    product = m @ z
    d = directions(60)
    np.testing.assert_allclose(product.support(d), brute_force_product_support(m, z, d), rtol=1e-12)
    # Sound: every A·x with A and x corners of the factors lies in the product.
    for alpha in itertools.product([-1.0, 1.0], repeat=2):
        a = m.center + np.tensordot(alpha, m.generators, axes=1)
        for beta in itertools.product([-1.0, 1.0], repeat=2):
            assert product.contains(a @ (z.center + z.generators @ np.array(beta)))


def test_collapse_equals_the_general_product(rng):
    h = walks(rng, k=3, length=8)
    d, x_plus, _ = transitions(h, np.zeros(2), "measured", "absolute", DT)
    w = Zonotope(np.zeros(2), [[0.01, 0.004], [0.005, -0.02]])  # general W: two generators
    model = DataDrivenModel.from_data(d, x_plus, noise=w)
    explicit = matrix_zonotope(model)
    assert explicit.generators.shape == (2 * model.T, 2, 4)
    dirs = directions(200)
    r = Zonotope(rng.normal(size=2), rng.normal(size=(2, 9)))
    u = Zonotope(rng.normal(size=2), rng.normal(size=(2, 3)))
    ru = r.cart_prod(u)
    general = explicit @ ru
    assert general.n_generators == 12 + 2 * model.T * 13
    for fast in (product(model, ru)[0], product_cartesian(model, r, u)[0]):
        assert fast.n_generators == 12 + 2
        np.testing.assert_allclose(fast.support(dirs), general.support(dirs), rtol=1e-9)
    # A generic 4-D zonotope (mixed generators) takes the O(T) branch, still exact.
    z4 = Zonotope(rng.normal(size=4), rng.normal(size=(4, 5)))
    np.testing.assert_allclose(
        product(model, z4)[0].support(dirs), (explicit @ z4).support(dirs), rtol=1e-9
    )


def test_recursion_without_reduction_equals_the_general_recursion(rng):
    """Three steps of R_{k+1} = M_Σ(R_k × U_k) ⊕ W with the explicit matrix zonotope (CORA
    product, thousands of generators) against the fast recursion, no reduction on either side."""
    h = walks(rng, k=2, length=6)
    p0 = np.array([1.0, 2.0])
    w = [[0.01, 0.004], [0.005, -0.02]]
    res = reachable_sets(
        h, p0, steps=3, order=10**6, noise=w, input_definition="measured", frame="absolute"
    )
    d, x_plus, _ = transitions(h, p0, "measured", "absolute", DT)
    model = DataDrivenModel.from_data(d, x_plus, noise=np.array(w))
    explicit = matrix_zonotope(model)
    r = Zonotope(p0, np.array(ReachabilityOptions().x0_generators))
    dirs = directions(100)
    for k in range(3):
        r = explicit @ r.cart_prod(res.input_sets[k]) + model.W
        np.testing.assert_allclose(res.sets[k + 1].support(dirs), r.support(dirs), rtol=1e-9)
        np.testing.assert_allclose(res.sets[k + 1].area(), r.area(), rtol=1e-9)


def test_fused_loop_equals_the_object_recursion(rng):
    h = walks(rng, k=20)
    dirs = directions(100)
    for kw in ({}, {"input_definition": "measured", "noise": "paper", "frame": "absolute"}):
        res = reachable_sets(h, np.array([0.5, -1.0]), steps=30, **kw)
        d, x_plus, _ = transitions(
            h, np.array([0.5, -1.0]), res.options.input_definition, res.options.frame, DT
        )
        model = DataDrivenModel.from_data(d, x_plus, noise=res.options.noise)
        r = res.sets[0]
        for k in range(30):
            mr, s = product_cartesian(model, r, res.input_sets[k])
            assert s == pytest.approx(res.s[k], rel=1e-12)
            r = (mr + model.W).reduce(50)
            # the same set: the core moves the chunks to p₀ from its cache's origin (round-off of
            # 1e-15 m, which may reorder the generators Girard keeps)
            got = res.sets[k + 1]
            np.testing.assert_allclose(got.support(dirs), r.support(dirs), rtol=1e-10)
            np.testing.assert_allclose(got.center, r.center, rtol=1e-12, atol=1e-13)


def test_one_compiled_recursion_serves_every_option_set(rng):
    """``load_compiled`` loads the compiled recursion with the one signature that every option
    set calls it with: a process that called it never compiles while it answers."""
    load_compiled()
    loaded = [list(kernel.signatures) for kernel in (centre_path, generator_path)]
    h = walks(rng, k=8)
    for kw in (
        {},
        {"zp_reduction": 5},
        {"frame": "absolute", "noise": "paper", "input_definition": "measured"},
        {"order": 10**6, "noise": [[0.01, 0.004], [0.005, -0.02]]},
    ):
        reachable_sets(h, np.array([0.5, -1.0]), steps=10, **kw)
    assert [len(s) for s in loaded] == [1, 1]
    assert [list(kernel.signatures) for kernel in (centre_path, generator_path)] == loaded


def test_zp_reduction_is_sound(rng):
    h = walks(rng, k=40)
    p0 = np.array([2.0, 3.0])
    kw = {"input_definition": "measured", "noise": "paper", "frame": "absolute"}
    exact = reachable_sets(h, p0, **kw)
    for order in (1, 5, 20):
        approx = reachable_sets(h, p0, zp_reduction=order, **kw)
        assert np.all(approx.s >= exact.s * (1 - 1e-12))
        # Each step over-approximates a superset of the exact one: compare final areas and check
        # that the exact set's vertices lie in the approximate one.
        assert approx.sets[-1].area() >= exact.sets[-1].area() * (1 - 1e-9)
        assert np.all(approx.sets[-1].contains(exact.sets[-1].vertices()))


# ------------------------------------------------------------------------------ soundness
@pytest.mark.parametrize("frame", ["relative", "absolute"])
@pytest.mark.parametrize("input_definition", ["measured", "finite_difference"])
def test_generating_trajectories_stay_inside(rng, frame, input_definition):
    """When W covers every residual (fitted, quantile 1) and U_k covers every chunk's input at
    step k (deviation), each history chunk's own future lies in R_k (docs/method.md §4)."""
    h = walks(rng, k=15, length=30)
    p_rel = np.array([-4.0, 7.0])
    for j in range(len(h)):
        p0 = p_rel if frame == "relative" else h[j, 0, :2]
        res = reachable_sets(
            h, p0, steps=29, frame=frame, input_definition=input_definition, order=20
        )
        assert res.residual_share == 1.0
        own = h[j, :, :2] - h[j, 0, :2] + p0
        for k, r in enumerate(res.sets):
            assert r.contains(own[k], tol=1e-7), (j, k)


def test_input_sets_follow_the_rule(rng):
    h = walks(rng, k=10, length=12)
    u = np.diff(h[:, :, :2], axis=1) / DT
    res = reachable_sets(h, np.zeros(2), steps=15)
    mean = u.mean(axis=0)
    half = np.abs(u - mean).max(axis=0)
    for k in range(15):
        kk = min(k, 10)  # past L−1 = 11 input sets the last one is reused
        np.testing.assert_allclose(res.input_sets[k].center, mean[kk])
        np.testing.assert_allclose(np.diagonal(res.input_sets[k].generators), half[kk])
    signed = reachable_sets(
        h, np.zeros(2), steps=3, input_set="signed_max", input_definition="measured"
    )
    np.testing.assert_allclose(
        np.diagonal(signed.input_sets[2].generators), h[:, 2, 2:].max(axis=0)
    )


# ------------------------------------------------------------------------------ API and options
def test_result_and_diagnostics(rng):
    h = walks(rng, k=7, length=20)
    res = reachable_sets(h, np.array([1.0, 1.0]), steps=48)
    assert isinstance(res, ReachabilityResult)
    assert len(res.sets) == 49 and all(isinstance(r, Zonotope) for r in res.sets)
    assert res.T == 7 * 19 and res.s.shape == (48,) and res.C.shape == (2, 4)
    assert res.options == ReachabilityOptions()
    np.testing.assert_array_equal(res.sets[0].center, [1.0, 1.0])
    assert res.sets[0].area() == pytest.approx(4 * (0.25 + 0.5 * 0.15 + 0.5 * 0.25))
    assert np.all(np.diff(res.areas()) > 0)
    assert all(r.n_generators <= 100 for r in res.sets)
    paper = reachable_sets(h, np.ones(2), noise="paper", input_definition="measured")
    np.testing.assert_array_equal(paper.W.generators, [[0.005], [0.005]])
    assert paper.residual_share == pytest.approx(0.0, abs=0.05)
    short = reachable_sets(h[:1, :2], np.ones(2), steps=2)  # K = 1, L = 2: T = 1, rank 1
    assert short.T == 1 and np.isfinite(short.sets[-1].area())


def test_options_from_parameters_and_validation():
    params = {
        "order": 20,
        "x0_generators": [[0.5, 0.0], [0.0, 0.5]],
        "noise": [[0.01], [0.0]],
        "noise_quantile": 0.99,
        "input_set": "signed_max",
        "input_definition": "measured",
        "frame": "absolute",
        "dt": 0.1,
        "zp_reduction": 5,
    }
    opts = ReachabilityOptions(**params)
    assert opts.x0_generators == ((0.5, 0.0), (0.0, 0.5)) and opts.noise == ((0.01,), (0.0,))
    hash(opts)
    bad = {
        "order": 0,
        "x0_generators": [[1.0, 2.0]],
        "noise": "big",
        "noise_quantile": 0.0,
        "input_set": "max",
        "input_definition": "velocity",
        "frame": "map",
        "dt": -0.1,
        "zp_reduction": 0,
    }
    for name, value in bad.items():
        with pytest.raises(ValueError, match=name):
            ReachabilityOptions(**{name: value})
    with pytest.raises(TypeError):
        ReachabilityOptions(ordr=3)  # type: ignore[call-arg]


def test_input_validation(rng):
    with pytest.raises(ValueError, match="empty"):
        reachable_sets(np.zeros((0, 50, 4)), np.zeros(2))
    with pytest.raises(ValueError, match="K, L, 4"):
        reachable_sets(np.zeros((3, 50, 6)), np.zeros(2))
    with pytest.raises(ValueError, match="p0"):
        reachable_sets(walks(rng, k=2), np.zeros(3))
    with pytest.raises(ValueError, match="NaN"):
        h = walks(rng, k=2)
        h[0, 3, 1] = np.nan
        reachable_sets(h, np.zeros(2))
    with pytest.raises(ValueError, match="noise"):
        reachable_sets(walks(rng, k=2), np.zeros(2), noise="huge")


# ------------------------------------------------------------------------------ scale
def test_no_cap_on_data_and_linear_memory(rng):
    """T up to 100,000 works; peak memory grows linearly (never a T × T array)."""
    base = walks(rng, k=50)
    peaks = {}
    for k in (400, 2041):  # T = 19,600 and 100,009
        h = base[rng.integers(0, 50, size=k)] + rng.normal(scale=0.5, size=(k, 1, 4)) * [1, 1, 0, 0]
        for kw in ({}, {"input_definition": "measured", "noise": "paper"}):
            tracemalloc.start()
            res = reachable_sets(h, np.zeros(2), **kw)
            peak = tracemalloc.get_traced_memory()[1] - h.nbytes
            tracemalloc.stop()
            assert res.T == k * 49 and np.isfinite(res.sets[-1].area())
            peaks[k, bool(kw)] = peak / res.T
    assert max(peaks.values()) < 400  # bytes per data column
    for paper in (False, True):
        assert peaks[2041, paper] < 1.5 * peaks[400, paper]
