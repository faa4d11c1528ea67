"""The analytic operator against the contract's identities and an independent Monte Carlo."""

import numpy as np
import pytest
from contract_reference import monte_carlo_perceived, small_config

from vcsim.images.patterns import uncorrected_pattern
from vcsim.optics import refracted_offset
from vcsim.projection import LightFieldProjection, Quadrature
from vcsim.projection.raysampled import sampled_projection

CASES = {
    "air, on axis": (),
    "acrylic, off-axis eye, myopic focus": ("spacer.index=1.49", "eye.offset_x_mm=6",
                                            "eye.offset_y_mm=-4", "eye.focus_mm=180"),
    "round pinholes, fill factor 0.7": ("mask.pinhole_shape=circle", "mask.pinhole_size_mm=0.2",
                                        "panel.fill_factor=0.7"),
}


@pytest.mark.parametrize("overrides", CASES.values(), ids=CASES.keys())
def test_matches_brute_force_monte_carlo(overrides, rng):
    cfg = small_config(20, *overrides)
    P = LightFieldProjection(cfg, dtype=np.float64)
    pattern = rng.random(P.pattern_shape)
    analytic = P.apply(pattern)
    reference = monte_carlo_perceived(cfg, pattern)
    inside = P.interior()
    assert inside.sum() >= 36
    rms = np.sqrt(np.mean((analytic[inside] - reference[inside]) ** 2)) / reference[inside].mean()
    assert rms < 0.01


@pytest.mark.parametrize("overrides", [(), ("spacer.index=1.49", "eye.offset_x_mm=9"),
                                       ("mask.pinhole_shape=circle",), ("eye.focus_mm=150",)])
def test_all_ones_pattern_is_one_in_the_interior(overrides):
    cfg = small_config(24, *overrides)
    P = LightFieldProjection(cfg, dtype=np.float64)
    perceived = P.apply(np.ones(P.pattern_shape))
    assert np.abs(perceived[P.interior()] - 1).max() < 1e-12
    assert perceived.min() >= 0 and perceived.max() <= 1 + 1e-12   # edges may only darken


def test_all_ones_on_the_full_presets():
    from vcsim.config import load_config
    for name in ("ipod-touch4", "tablet-300ppi"):
        P = LightFieldProjection(load_config(name))
        perceived = P.apply(np.ones(P.pattern_shape, dtype=np.float32))
        assert np.abs(perceived[P.interior()] - 1).max() < 1e-5


def test_adjoint_holds_to_1e_12(rng):
    P = LightFieldProjection(small_config(16, "spacer.index=1.49", "eye.offset_y_mm=3"),
                             dtype=np.float64)
    x = rng.random(P.pattern_shape + (3,))
    y = rng.random(P.perceived_shape + (3,))
    lhs, rhs = np.vdot(P.apply(x), y), np.vdot(x, P.adjoint(y))
    assert abs(lhs - rhs) <= 1e-12 * abs(lhs)


def test_in_focus_the_uncorrected_image_is_seen_unchanged(rng):
    cfg = small_config(12, "eye.focus_mm=250", "eye.pupil_mm=3")
    P = LightFieldProjection(cfg, dtype=np.float64)
    image = rng.random(P.perceived_shape)
    perceived = P.apply(uncorrected_pattern(image, 5))
    assert np.abs(perceived - image)[P.interior()].max() < 1e-12


def test_rgb_channels_are_independent(rng):
    P = LightFieldProjection(small_config(10), dtype=np.float64)
    x = rng.random(P.pattern_shape + (3,))
    joint = P.apply(x)
    for c in range(3):
        np.testing.assert_allclose(joint[..., c], P.apply(x[..., c]), rtol=0, atol=1e-14)


def test_explicit_sparse_matrix_is_the_operator(rng):
    P = LightFieldProjection(small_config(12, "eye.offset_x_mm=4"), dtype=np.float64)
    A = P.sparse()
    x = rng.random(P.pattern_shape)
    np.testing.assert_allclose((A @ x.ravel()).reshape(P.perceived_shape), P.apply(x), atol=1e-13)
    assert A.has_canonical_format


def test_default_quadrature_is_converged(rng):
    cfg = small_config(16, "spacer.index=1.49", "eye.offset_x_mm=5")
    x = rng.random((80, 80))
    coarse = LightFieldProjection(cfg, dtype=np.float64).apply(x)
    fine = LightFieldProjection(cfg, Quadrature(pupil_cells=96, subsamples=24),
                                dtype=np.float64).apply(x)
    assert np.abs(coarse - fine).max() < 2e-3


def test_per_axis_refraction_error_is_small_at_the_ipod_corner():
    """The per-axis Snell map vs exact 3-D refraction, at the prototype's extreme angle."""
    gap, n, d_o, pitch = 5.4, 1.49, 250.0, 0.078
    corner = np.array([74.88, 49.92]) / 2
    t = corner / d_o
    exact = corner / np.linalg.norm(corner) * refracted_offset(np.linalg.norm(t), gap, n)
    per_axis = refracted_offset(t, gap, n)
    assert np.abs(per_axis - exact).max() / pitch < 0.03


def test_seed_ray_sampling_agrees_within_its_noise(rng):
    cfg = small_config(12, "spacer.index=1.49")
    P = LightFieldProjection(cfg, dtype=np.float64)
    S = sampled_projection(cfg, rays_per_cell=40000, seed=1)
    x = rng.random(P.pattern_shape)
    inside = P.interior()
    a, s = P.apply(x)[inside], (S @ x.ravel()).reshape(P.perceived_shape)[inside]
    assert np.sqrt(np.mean((a - s) ** 2)) / a.mean() < 0.04
