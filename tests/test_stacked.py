"""Stacked projections: one pattern for several eyes (thesis 7.3.3, off-axis viewing)."""

import numpy as np
import pytest
from contract_reference import small_config

from vcsim.config import load_config
from vcsim.errors import VcsimError
from vcsim.images import metrics
from vcsim.images.patterns import scaled_target
from vcsim.images.targets import make_target
from vcsim.optics import view_spacing_mm, viewing_zone_mm
from vcsim.projection import LightFieldProjection, StackedProjection, distance_configs, judged_cells, offset_configs
from vcsim.solvers import solve, solve_stacked


def tablet(pinholes):
    k = 5
    return load_config("tablet-300ppi", [f"panel.width_px={k * pinholes}", f"panel.height_px={k * pinholes}"])


def perceived_psnr(cfg, pattern, goal):
    P = LightFieldProjection(cfg)
    return metrics.psnr_db(P.apply(pattern), goal, judged_cells(P))


def test_stacked_operator_is_the_stacked_matrix_and_its_transpose(rng):
    cfg = small_config(12)
    S = StackedProjection([LightFieldProjection(c) for c in offset_configs(cfg, [0.0, 4.0, -7.0])])
    assert S.perceived_shape == (36, 12) and S.pattern_shape == (60, 60)
    x = rng.random(S.pattern_shape)
    y = rng.random(S.perceived_shape)
    A = S.sparse()
    np.testing.assert_allclose(S.apply(x).ravel(), A @ x.ravel(), rtol=1e-5, atol=1e-6)
    np.testing.assert_allclose(S.adjoint(y).ravel(), A.T @ y.ravel(), rtol=1e-5, atol=1e-5)
    np.testing.assert_allclose(S.column_sums().ravel(), np.asarray(A.sum(axis=0)).ravel(), rtol=1e-5)
    # block c is what eye c sees
    for c, block in zip(S.projections, S.split(S.apply(x))):
        np.testing.assert_array_equal(block, c.apply(x))


def test_a_stack_of_one_is_the_plain_solve():
    cfg = small_config(16)
    target = make_target("camera", 16, 16)
    plain = solve(LightFieldProjection(cfg), target, bias=0.1)
    stacked, _ = solve_stacked([cfg], target, bias=0.1)
    np.testing.assert_array_equal(plain.pattern, stacked.pattern)
    assert plain.iterations == stacked.iterations


def test_lbfgsb_solves_the_stack_as_well_as_fast():
    cfg = small_config(12)
    target = make_target("camera", 12, 12)
    configs = offset_configs(cfg, [0.0, 5.0])
    fast, _ = solve_stacked(configs, target, bias=0.2)
    seed, _ = solve_stacked(configs, target, bias=0.2, method="lbfgsb")
    assert seed.pattern.min() >= 0 and seed.pattern.max() <= 1
    assert abs(10 * np.log10(seed.objective / fast.objective)) < 0.2


def test_stack_refuses_different_displays_and_wrong_targets():
    a, b = small_config(12), small_config(14)
    with pytest.raises(VcsimError, match="share the panel"):
        StackedProjection([LightFieldProjection(a), LightFieldProjection(b)])
    with pytest.raises(VcsimError, match="target is 10x10"):
        solve_stacked([a], np.zeros((10, 10)))
    with pytest.raises(VcsimError, match="unknown method"):
        solve_stacked([a], np.zeros((12, 12)), method="magic")


def test_stacking_lateral_positions_raises_the_worst_case_psnr():
    """An on-axis pattern fails off axis (the eye sees other views); stacking offsets over one
    viewing-zone period keeps every position watchable, at a cost on axis."""
    cfg = tablet(32)
    zone, spacing = viewing_zone_mm(cfg), view_spacing_mm(cfg)
    target = make_target("camera", 32, 32)
    goal = scaled_target(target, 0.2)
    single = solve(LightFieldProjection(cfg), target, bias=0.2).pattern
    stack = np.arange(0, zone + spacing / 2, spacing)
    stacked = solve_stacked(offset_configs(cfg, stack), target, bias=0.2)[0].pattern
    offsets = np.linspace(0, zone, 9)
    psnr_single = np.array([perceived_psnr(c, single, goal) for c in offset_configs(cfg, offsets)])
    psnr_stacked = np.array([perceived_psnr(c, stacked, goal) for c in offset_configs(cfg, offsets)])
    assert psnr_single.argmax() == 0                        # on axis is where it was solved
    assert psnr_single[0] - psnr_single.min() > 10          # off axis it falls apart
    assert psnr_stacked.min() > psnr_single.min() + 5       # the stack keeps the worst case up
    assert psnr_stacked[0] < psnr_single[0]                 # ... at a price on axis


def test_stacking_viewing_distances_widens_the_depth_range():
    cfg = small_config(32)
    target = make_target("camera", 32, 32)
    goal = scaled_target(target, 0.2)
    single = solve(LightFieldProjection(cfg), target, bias=0.2).pattern
    stacked = solve_stacked(distance_configs(cfg, [200.0, 250.0, 300.0]), target, bias=0.2)[0].pattern
    distances = [200.0, 225.0, 250.0, 275.0, 300.0]
    configs = distance_configs(cfg, distances)
    assert all(c.eye.focus_mm == cfg.eye.focus_mm for c in configs)   # the viewer keeps its focus
    psnr_single = np.array([perceived_psnr(c, single, goal) for c in configs])
    psnr_stacked = np.array([perceived_psnr(c, stacked, goal) for c in configs])
    assert psnr_single.argmax() == 2
    assert psnr_stacked.min() > psnr_single.min() + 3
    assert psnr_stacked[2] < psnr_single[2]
