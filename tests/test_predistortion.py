"""Light-field predistortion (Pamplona et al. 2012): ray geometry shared with the forward model."""

import numpy as np
import pytest
from contract_reference import small_config

from vcsim.errors import VcsimError
from vcsim.images.metrics import psnr_db
from vcsim.images.patterns import uncorrected_pattern
from vcsim.images.targets import make_target
from vcsim.optics import refracted_offset
from vcsim.projection import LightFieldProjection, judged_cells
from vcsim.solvers.predistortion import _inverse_refracted_offset, predistort, seen_cell, solve_predistortion


@pytest.mark.parametrize("index", [1.0, 1.49])
def test_inverse_snell_map_round_trips(index):
    slope = np.linspace(-0.4, 0.4, 41)
    offset = refracted_offset(slope, 5.4, index)
    np.testing.assert_allclose(_inverse_refracted_offset(offset, 5.4, index), slope, atol=1e-12)


@pytest.mark.parametrize("overrides", [[], ["spacer.index=1.49"], ["eye.offset_x_mm=4", "eye.offset_y_mm=-3"]])
def test_in_focus_predistortion_is_the_identity(overrides):
    cfg = small_config(24, "eye.focus_mm=250", *overrides)
    target = make_target("camera", 24, 24)
    P = LightFieldProjection(cfg)
    result = solve_predistortion(P, target)
    mask = judged_cells(P)
    # in focus every ray is seen where it leaves its pinhole: the eye sees the target exactly
    np.testing.assert_allclose(result.perceived[mask], target[mask], atol=1e-5)
    if not overrides:
        # on axis, near the display centre each pixel is seen through the pinhole above it:
        # the uncorrected pattern
        centre = slice(40, 80)
        np.testing.assert_allclose(result.pattern[centre, centre],
                                   uncorrected_pattern(target, 5)[centre, centre], atol=1e-12)


def test_displacement_on_the_focus_plane_scales_with_the_blur_factor():
    # each pixel's ray is seen displaced from where it leaves its pinhole (the in-focus position)
    # by (E - A)(1 - d_o/d_f): proportional to the blur factor, the same pinhole whatever the focus
    in_focus = seen_cell(small_config(20, "eye.focus_mm=250"), 100, 0.0)
    a = seen_cell(small_config(20, "eye.focus_mm=450"), 100, 0.0)
    b = seen_cell(small_config(20, "eye.focus_mm=900"), 100, 0.0)
    beta_a, beta_b = 1 - 250 / 450, 1 - 250 / 900
    np.testing.assert_allclose((a - in_focus) / beta_a, (b - in_focus) / beta_b, atol=1e-9)
    np.testing.assert_allclose(in_focus, np.round(in_focus), atol=1e-12)  # pinhole centres
    # the pixel whose ray heads for the pupil centre is not displaced at all
    assert abs(a[47] - in_focus[47]) < 0.25 and abs(a[45] - in_focus[45]) > 1


def test_defocused_predistortion_sharpens_the_image_over_the_uncorrected_one():
    cfg = small_config(32)                                                # 1.66 views in the pupil, air
    target = make_target("checker", 32, 32)
    P = LightFieldProjection(cfg)
    mask = judged_cells(P)
    shown = P.apply(uncorrected_pattern(target, 5))
    result = solve_predistortion(P, target)
    assert 0.0 <= result.pattern.min() and result.pattern.max() <= 1.0
    assert psnr_db(result.perceived, target, mask) > psnr_db(shown, target, mask) + 0.5
    with pytest.raises(VcsimError):
        predistort(cfg, target[:10])
