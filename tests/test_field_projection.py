"""The projection of a schematic eye traced across the field (``eye.field = "traced"``), against an
independent brute-force Monte Carlo that traces rays from the panel through the pinholes and the
exact eye's surfaces (its real iris included) to the retina -- not through the operator's tables."""

import math

import numpy as np
import pytest
from contract_reference import monte_carlo_perceived, small_config

from vcsim.eyes import navarro_eye
from vcsim.eyes.pupil import PupilRegion, ellipse_rect_area
from vcsim.hardware import build_hardware
from vcsim.optics import disk_rect_area
from vcsim.projection import LightFieldProjection

PATCH = 20        # pinholes a side: 7.8 mm, 1.8 deg of the iPod at 250 mm


def _patch(field_deg: float, *overrides: str):
    """A PATCH x PATCH crop of the iPod seen ``field_deg`` off the axis of the Navarro eye."""
    offset = -250.0 * math.tan(math.radians(field_deg))
    return small_config(PATCH, "eye.model=schematic", f"eye.offset_x_mm={offset}", *overrides)


def _exact(cfg, pattern, samples: int = 2**13):
    """The Monte Carlo through the exact eye: a ray stopped by its real iris is not seen; a turned
    eye's pupil sits where its rotation moved it."""
    hw = build_hardware(cfg)
    landing = lambda rel, x: hw.eye.landing_valid(rel, x, clip_stop=True)[0]   # noqa: E731
    return monte_carlo_perceived(cfg, pattern, samples_per_hole=samples, landing=landing, isoplanatic=False,
                                 pupil_scale=hw.pupil_sampling, pupil_centre=hw.eye.pupil_position_mm)


def _rms(a, b, inside):
    return math.sqrt(np.mean((a[inside] - b[inside]) ** 2) / np.mean(b[inside] ** 2))


@pytest.fixture(scope="module", params=[0.0, 8.0], ids=["centre", "8 deg"])
def patch(request):
    cfg = _patch(request.param)
    traced = LightFieldProjection(cfg, dtype=np.float64)
    pattern = np.random.default_rng(12345).random(traced.pattern_shape)
    return {"deg": request.param, "cfg": cfg, "traced": traced, "pattern": pattern,
            "exact": _exact(cfg, pattern), "white": _exact(cfg, np.ones_like(pattern), 2**13)}


def test_traced_operator_matches_the_exact_eye(patch):
    inside = patch["traced"].interior()
    assert inside.sum() >= 36
    assert _rms(patch["traced"].apply(patch["pattern"]), patch["exact"], inside) < 0.01


def test_the_on_axis_reduction_fails_off_axis(patch):
    """The control: the isoplanatic reduction of the same eye misses by 1.7 % at the centre (its
    white) and by 8 % at 8 deg."""
    on_axis = LightFieldProjection(patch["cfg"].replace("eye", field="on-axis"), dtype=np.float64)
    inside = patch["traced"].interior()
    error = _rms(on_axis.apply(patch["pattern"]), patch["exact"], inside)
    assert error > (0.05 if patch["deg"] else 0.012)


def test_white_is_the_exact_eyes_to_two_tenths_of_a_percent(patch):
    """Magnification across the pupil and the real pupil's obliquity make the exact eye's white
    1.5-2 % above 1 (not the contract's 1): the traced operator reproduces it."""
    inside = patch["traced"].interior()
    white = patch["traced"].apply(np.ones(patch["traced"].pattern_shape))
    exact = patch["white"][inside].mean()
    assert abs(exact - 1) > 0.01
    assert white[inside].mean() == pytest.approx(exact, rel=2e-3)


def test_a_turned_eye_matches_the_exact_eye():
    """The eye turned 8 deg to look at the patch: its pupil moves 1.5 mm, the patch is on its axis."""
    cfg = _patch(8.0, "eye.gaze_deg=[8.0, 0.0]")
    hw = build_hardware(cfg)
    assert math.hypot(*hw.eye.pupil_position_mm[:2]) == pytest.approx(1.46, abs=0.05)
    assert hw.eccentricity_deg().min() < 1.5
    traced = LightFieldProjection(cfg, dtype=np.float64)
    pattern = np.random.default_rng(5).random(traced.pattern_shape)
    inside = traced.interior()
    exact = _exact(cfg, pattern)
    assert _rms(traced.apply(pattern), exact, inside) < 0.01          # measured 0.19 %
    looking_ahead = LightFieldProjection(_patch(8.0), dtype=np.float64)
    assert _rms(looking_ahead.apply(pattern), exact, inside) > 0.03    # the control: 7.7 %


def test_traced_operator_adjoint_and_determinism():
    cfg = _patch(4.0, "spacer.index=1.49")
    P = LightFieldProjection(cfg, dtype=np.float64)
    rng = np.random.default_rng(9)
    x, y = rng.random(P.pattern_shape), rng.random(P.perceived_shape)
    assert abs(np.vdot(P.apply(x), y) - np.vdot(x, P.adjoint(y))) <= 1e-12 * abs(np.vdot(x, P.adjoint(y)))
    again = LightFieldProjection(cfg, dtype=np.float64)
    assert (again.sparse() != P.sparse()).nnz == 0


def test_field_landing_is_the_exact_trace():
    hw = build_hardware(small_config(64, "eye.model=schematic"))
    field = hw.field_landing
    rng = np.random.default_rng(3)
    points = rng.uniform(-12, 12, (40, 2))
    r, t = 3.0 * np.sqrt(rng.random(300)), 2 * np.pi * rng.random(300)
    pupil = np.stack([r * np.cos(t), r * np.sin(t)], -1)
    exact, _ = hw.eye.landing_valid(pupil[None], points[:, None])
    assert np.abs(field.offset(pupil, points) - (exact - points[:, None])).max() < 2e-4     # mm


def test_real_pupil_is_the_rays_the_iris_passes():
    """The fitted ellipse's area against counting random rays through the real iris (8.5 deg:
    0.39 % more than the model's disk, its centre 17 um towards the axis)."""
    eye = navarro_eye(6.0, 250.0, focus_mm=450.0)
    h = np.array([250.0 * math.tan(math.radians(8.5)), 0.0])
    region = eye.real_pupils(h[None])[0]
    rng = np.random.default_rng(0)
    n, radius = 1_000_000, 3.1
    u = rng.random((n, 2))
    a = radius * np.sqrt(u[:, :1]) * np.stack([np.cos(2 * np.pi * u[:, 1]), np.sin(2 * np.pi * u[:, 1])], -1)
    passed = eye.trace_from_display(a, np.broadcast_to(h, a.shape), clip_stop=True).valid
    counted = passed.mean() * math.pi * radius ** 2
    assert region.area == pytest.approx(counted, rel=1.5e-3)
    assert region.area / (math.pi * 9) == pytest.approx(1.0039, abs=2e-4)
    assert region.cx == pytest.approx(-0.0167, abs=5e-4)


def test_ellipse_cell_areas_are_exact():
    edges = np.linspace(-3.1, 3.1, 33)
    disk = disk_rect_area(3.0, edges[:-1, None], edges[1:, None], edges[None, :-1], edges[None, 1:])
    np.testing.assert_allclose(ellipse_rect_area(PupilRegion(0, 0, 3, 3, 0.4), edges, edges), disk, atol=1e-14)
    # a centre a rounding away from a cell corner (a fit on the axis): once 7 % too much area
    nearly = PupilRegion(-6.9e-17, 1.6e-17, 3.0, 3.0 * (1 - 1e-16), math.pi / 2)
    np.testing.assert_allclose(ellipse_rect_area(nearly, edges, edges), disk, atol=1e-13)
    tilted = PupilRegion(0.1, -0.05, 3.0, 2.5, 0.7)
    cells = ellipse_rect_area(tilted, edges, edges)
    assert cells.sum() == pytest.approx(tilted.area, rel=1e-12)
    # a rotation by 90 degrees swaps the roles of x and y
    turned = ellipse_rect_area(PupilRegion(0.05, 0.1, 3.0, 2.5, 0.7 + math.pi / 2), edges, edges)
    np.testing.assert_allclose(turned, cells[:, ::-1].T, atol=1e-12)
