"""The light-field prefilter (Eq. 7.4): bounds, determinism, and agreement with L-BFGS-B."""

import numpy as np
import pytest
from contract_reference import small_config

from vcsim.errors import VcsimError
from vcsim.images import metrics
from vcsim.images.patterns import scaled_target, uncorrected_pattern
from vcsim.images.targets import make_target
from vcsim.projection import LightFieldProjection
from vcsim.solvers import solve


@pytest.fixture(scope="module")
def problem():
    P = LightFieldProjection(small_config(48))
    return P, make_target("camera", 48, 48)


def test_fast_solver_reaches_the_lbfgsb_objective(problem):
    P, target = problem
    fast = solve(P, target, method="fast")
    seed = solve(P, target, method="lbfgsb")
    mask = P.interior()
    gap = metrics.psnr_db(fast.perceived, fast.goal, mask) - metrics.psnr_db(seed.perceived, seed.goal, mask)
    assert abs(gap) < 0.1


def _projected_gradient(P, pattern, goal) -> float:
    """Norm of the projected gradient of Eq. 7.4 on [0, 1]: zero exactly at the bounded optimum (KKT)."""
    grad = P.adjoint(P.apply(pattern) - goal).astype(np.float64)
    return float(np.linalg.norm(np.clip(pattern - grad, 0, 1) - pattern))


def test_the_solution_meets_the_bounded_optimality_conditions(problem):
    """At the returned pattern the projected gradient has fallen > 100x from the start, for both
    biases: the solver stops near the box-constrained optimum, not just anywhere in [0, 1]."""
    P, target = problem
    for bias in (0.0, 0.5):
        result = solve(P, target, bias=bias)
        start = uncorrected_pattern(target, P.cfg.mask.pixels_per_pinhole)
        assert (_projected_gradient(P, result.pattern, result.goal)
                < 0.01 * _projected_gradient(P, start, result.goal))


def test_solve_is_deterministic(problem):
    P, target = problem
    a, b = solve(P, target), solve(P, target)
    assert np.array_equal(a.pattern, b.pattern) and a.iterations == b.iterations


def test_prefiltering_beats_showing_the_target_as_is(problem):
    P, target = problem
    result = solve(P, target)
    shown = P.apply(uncorrected_pattern(target, 5))
    mask = P.interior()
    assert metrics.psnr_db(result.perceived, target, mask) > metrics.psnr_db(shown, target, mask) + 3


def test_bias_lifts_the_target():
    goal = scaled_target(np.array([[0.0, 1.0]]), 1.0)
    np.testing.assert_allclose(goal, [[0.5, 1.0]])
    with pytest.raises(VcsimError, match="bias"):
        scaled_target(np.zeros((2, 2)), -0.1)


def test_more_views_make_the_problem_easier():
    """At equal blur, more views in the pupil (a wider gap) let Eq. 7.4 fit the target better."""
    target = make_target("camera", 40, 40)
    psnr = []
    for gap in (2.5, 5.4, 9.0):                        # 0.77, 1.66, 2.77 views in the pupil
        P = LightFieldProjection(small_config(40, f"spacer.gap_mm={gap}"))
        result = solve(P, target)
        psnr.append(metrics.psnr_db(result.perceived, result.goal, P.interior()))
    assert psnr[0] < psnr[1] < psnr[2]


def test_wrong_target_size_and_nans_are_refused(problem):
    P, _ = problem
    with pytest.raises(VcsimError, match="light field is 48x48"):
        solve(P, np.zeros((10, 10)))
    bad = np.zeros((48, 48))
    bad[3, 3] = np.nan
    with pytest.raises(VcsimError, match="NaN"):
        solve(P, bad)
    with pytest.raises(VcsimError, match="unknown method"):
        solve(P, np.zeros((48, 48)), method="magic")


def test_colour_targets_solve_per_channel(problem):
    """An RGB solve reaches, in every channel, the PSNR of solving that channel alone."""
    P, _ = problem
    rgb = make_target("astronaut", 48, 48)
    result = solve(P, rgb)
    mask = P.interior()
    for c in range(3):
        alone = solve(P, rgb[..., c])
        assert abs(metrics.psnr_db(result.perceived[..., c], result.goal[..., c], mask)
                   - metrics.psnr_db(alone.perceived, alone.goal, mask)) < 0.1


def test_an_exactly_reachable_target_stops_at_once(problem):
    P, _ = problem
    for method in ("fast", "lbfgsb"):
        result = solve(P, np.zeros((48, 48)), method=method)
        assert result.objective == 0 and result.pattern.max() == 0
