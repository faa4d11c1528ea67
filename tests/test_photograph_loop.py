"""``vcsim solve --method photograph`` (vcsim/render/loop.py): the gradient the loop uses is the
adjoint of the photograph, the loop does not lose where the analytic model is exact (the thin
lens; where it is not, ``tests/test_figure_loop.py`` shows the gain), and is deterministic for a
seed."""

from __future__ import annotations

import numpy as np
import pytest

from vcsim.config import load_config
from vcsim.hardware import build_hardware
from vcsim.images.targets import make_target
from vcsim.projection import judged_cells, projection_for
from vcsim.render import loop
from vcsim.render.scene import loaded_scene

THIN = load_config("ipod-touch4", ["panel.width_px=160", "panel.height_px=120"])


def _target(cfg):
    return make_target("camera", cfg.lightfield_width, cfg.lightfield_height)


def test_the_gradient_is_the_adjoint_of_the_photograph(renderer):
    """<R_s (l + t d), r> - <R_s l, r> = t <R_s^T r, d> for one seed: the Dr.Jit adjoint against
    finite differences of the forward render (the render is linear in the pattern)."""
    hardware = build_hardware(THIN.cropped(12, 10))
    cfg = hardware.cfg
    rng = np.random.default_rng(0)
    pattern = 0.25 + 0.5 * rng.random((cfg.panel.height_px, cfg.panel.width_px))
    direction = rng.standard_normal(pattern.shape)
    cells = rng.standard_normal((cfg.lightfield_height, cfg.lightfield_width))
    with loaded_scene(renderer, hardware, pattern) as scene:
        photo = loop._Photograph(renderer, scene, hardware, 64)
        adjoint = photo.adjoint(pattern, cells, seed=7)
        step = 0.1
        change = (np.sum(photo.perceived(pattern + step * direction, 7) * cells)
                  - np.sum(photo.perceived(pattern, 7) * cells)) / step
        other_seed = photo.adjoint(pattern, cells, seed=8)
    assert np.sum(adjoint * direction) == pytest.approx(change, rel=1e-4)
    assert abs(np.sum(other_seed * direction) - change) > 1e-3 * abs(change)    # another seed: another estimate


@pytest.fixture(scope="module")
def thin_loop(renderer):
    return loop.solve_through_photograph(THIN, _target(THIN), iterations=8, progress=False)


def test_the_loop_does_not_lose_where_the_model_is_exact(thin_loop):
    start, end = thin_loop.judged["start"], thin_loop.judged["loop"]
    assert start["seed"] == end["seed"] == loop.JUDGE_SEED                 # judged alike, by a seed not in the loop
    assert end["psnr_db"] >= start["psnr_db"] - 0.05
    assert start["noise_floor_db"] > start["psnr_db"] + 10                 # the judge sees 0.05 dB


def test_the_loop_is_deterministic(thin_loop):
    again = loop.solve_through_photograph(THIN, _target(THIN), iterations=8, progress=False)
    np.testing.assert_allclose(again.pattern, thin_loop.pattern, atol=1e-6)


def test_any_pattern_is_judged_by_a_hole_sampled_photograph(tmp_path, renderer):
    """``vcsim render --estimator holes``: the photograph validate uses, for a user's pattern."""
    from vcsim.cli import main
    from vcsim.images import metrics
    from vcsim.images.io import read_image, write_exr
    cfg = THIN
    pattern = np.random.default_rng(3).random((cfg.panel.height_px, cfg.panel.width_px))
    write_exr(tmp_path / "mine.exr", pattern)
    (tmp_path / "cfg.toml").write_text(cfg.to_toml())
    assert main(["render", str(tmp_path / "cfg.toml"), str(tmp_path / "mine.exr"), "--estimator", "holes",
                 "--samples", "2048", "-o", str(tmp_path / "photo.exr")]) == 0
    perceived, variance = (read_image(tmp_path / f"photo.{kind}.exr") for kind in ("perceived", "variance"))
    P = projection_for(cfg)
    mask = judged_cells(P)
    assert metrics.cell_z_test(perceived, P.apply(pattern), variance, mask, dof=7, exact_tolerance=1e-7).passed
    wrong = projection_for(cfg.replace("eye", focus_mm=350.0)).apply(pattern)
    assert not metrics.cell_z_test(perceived, wrong, variance, mask, dof=7, exact_tolerance=1e-7).passed


def test_the_curvature_floor_ramps_from_where_the_start_lies_to_damped_steps():
    small, large = loop.PRECONDITIONER_EPS
    assert loop.first_floor(0.0) == large == loop.first_floor(-0.3)     # at the model's optimum: damped
    assert loop.first_floor(loop.FULL_RAMP_GAP_DB) == pytest.approx(small) == loop.first_floor(7.0)
    assert small < loop.first_floor(0.5 * loop.FULL_RAMP_GAP_DB) < large
    ramp = [loop.floor_at(k, 20, small) for k in range(20)]
    assert ramp[0] == small and ramp[-1] == pytest.approx(large) and all(a < b for a, b in zip(ramp, ramp[1:]))
    assert loop.floor_at(99, 20, small) == pytest.approx(large)


def test_a_budget_stops_the_loop_and_counts_its_model_solve(renderer):
    result = loop.solve_through_photograph(THIN, _target(THIN), budget_s=1.5, judge=False, progress=False)
    assert result.iterations >= 1 and 1.5 <= result.seconds < 1.5 + 10      # the iteration that crossed it ends
    assert result.gap_db == pytest.approx(0.0, abs=1e-9)                      # no --init: the model's optimum
