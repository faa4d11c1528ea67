"""A Zernike eye measured across the field (``[[eye.field]]``, vcsim/eyes/field_table.py): the
interpolation, the operator against a brute-force Monte Carlo of the same eye (the interpolated
wavefront at each ray's own display point, not through the operator's tables), the sensor's
inverse landing and Jacobian, and film and hole renders against the operator -- each with a
control the same test must reject."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from contract_reference import monte_carlo_perceived, small_config
from test_render_eyes import _pattern, _render, _z

from vcsim.config import load_config
from vcsim.errors import VcsimError
from vcsim.eyes import ZernikeEye
from vcsim.hardware import build_hardware
from vcsim.projection import LightFieldProjection

CORNERS = [(-12.0, -12.0), (12.0, -12.0), (-12.0, 12.0), (12.0, 12.0), (0.0, 0.0)]


def _rows(coma_per_deg: float = 0.05):
    """Coma growing along x and y, oblique astigmatism at the corners, spherical everywhere (um)."""
    return [{"x_deg": x, "y_deg": y,
             "zernike_um": [0, 0, 0, 0, 0, -0.01 * abs(x), 0, coma_per_deg * y, coma_per_deg * x, 0, 0, 0, 0.1]}
            for x, y in CORNERS]


def _measured(cfg, rows=None):
    return dataclasses.replace(cfg, eye=dataclasses.replace(cfg.eye, model="zernike", field=tuple(rows or _rows())))


def _rms(a, b, inside):
    return math.sqrt(np.mean((a[inside] - b[inside]) ** 2) / np.mean(b[inside] ** 2))


def test_interpolation_is_exact_at_the_points_and_linear_between():
    eye = ZernikeEye(6.0, 250.0, focus_mm=450.0, field=_rows())
    table = eye.field_table
    for row in _rows():
        np.testing.assert_allclose(table.at([row["x_deg"], row["y_deg"]]), row["zernike_um"], atol=1e-12)
    # halfway (on the display plane) between the centre and a corner: the mean of the two
    corner = math.degrees(math.atan(math.tan(math.radians(12.0)) / 2))
    np.testing.assert_allclose(table.at([corner, corner]), (np.array(_rows()[3]["zernike_um"])
                                                             + _rows()[4]["zernike_um"]) / 2, atol=1e-12)
    assert eye.zernike_at((0.0, 0.0))[12] == pytest.approx(0.1)
    assert eye.zernike_at((6.0, 0.0))[8] == pytest.approx(0.05 * math.degrees(math.atan(math.tan(math.radians(6)))),
                                                          rel=0.02)
    assert table.outside_deg([13.0, 0.0]) == pytest.approx(1.0, abs=0.05)
    same = ZernikeEye(6.0, 250.0, focus_mm=450.0, field=[{**r, "zernike_um": [0, 0, 0, 0, 0, 0, 0, 0.3]}
                                                          for r in _rows()])
    plain = ZernikeEye(6.0, 250.0, focus_mm=450.0, zernike_um=[0, 0, 0, 0, 0, 0, 0, 0.3])
    np.testing.assert_allclose(same.zernike_at((7.0, -3.0)), plain.zernike_um(), atol=1e-12)


@pytest.fixture(scope="module", params=[8.0], ids=["8 deg"])
def patch(request):
    offset = -250.0 * math.tan(math.radians(request.param))
    cfg = _measured(small_config(20, f"eye.offset_x_mm={offset}", f"eye.offset_y_mm={offset / 2}"), _rows(0.03))
    traced = LightFieldProjection(cfg, dtype=np.float64)
    pattern = np.random.default_rng(4).random(traced.pattern_shape)
    eye = build_hardware(cfg).eye
    exact = monte_carlo_perceived(cfg, pattern, samples_per_hole=2**13, landing=eye.landing, isoplanatic=False)
    return {"deg": request.param, "cfg": cfg, "traced": traced, "pattern": pattern, "exact": exact, "eye": eye}


def test_measured_operator_matches_the_monte_carlo(patch):
    inside = patch["traced"].interior()
    assert inside.sum() >= 36
    assert _rms(patch["traced"].apply(patch["pattern"]), patch["exact"], inside) < 0.01


def test_the_on_axis_wavefront_fails_off_axis(patch):
    """The control: the same eye reduced to its wavefront on the axis (the plain Zernike eye)."""
    cfg = patch["cfg"]
    on_axis = dataclasses.replace(cfg, eye=dataclasses.replace(cfg.eye, field=None,
                                                               zernike_um=tuple(patch["eye"].wavefront_um)))
    error = _rms(LightFieldProjection(on_axis, dtype=np.float64).apply(patch["pattern"]), patch["exact"],
                 patch["traced"].interior())
    assert error > 0.03


def test_a_table_alike_everywhere_is_the_plain_zernike_eye():
    cfg = small_config(20, "eye.offset_x_mm=-20")
    coma = [0, 0, 0, 0, 0, 0, 0, 0, 0.4]
    plain = LightFieldProjection(cfg.replace("eye", model="zernike", zernike_um=coma), dtype=np.float64)
    measured = LightFieldProjection(_measured(cfg, [{**r, "zernike_um": coma} for r in _rows()]), dtype=np.float64)
    pattern = np.random.default_rng(2).random(plain.pattern_shape)
    inside = plain.interior()
    assert _rms(measured.apply(pattern), plain.apply(pattern), inside) < 3e-3


def test_inverse_landing_and_jacobian_of_the_sensor(renderer):
    dr = pytest.importorskip("drjit")
    eye = ZernikeEye(6.0, 250.0, focus_mm=450.0, field=_rows(0.2))
    rng = np.random.default_rng(0)
    d = rng.uniform(-40, 40, (500, 2))
    a = 3.0 * np.sqrt(rng.random(500))[:, None] * np.stack([np.cos(t := 6.3 * rng.random(500)), np.sin(t)], -1)
    xx, xy, weight = eye.display_point(d[:, 0], d[:, 1], a[:, 0], a[:, 1])
    np.testing.assert_allclose(eye.landing(a, np.stack([xx, xy], -1)), d, atol=1e-9)     # it inverts the landing
    step = 1e-4
    shifted = [eye.display_point(d[:, 0] + step * (k == 0), d[:, 1] + step * (k == 1), a[:, 0], a[:, 1])
               for k in (0, 1)]
    det = ((shifted[0][0] - xx) * (shifted[1][1] - xy) - (shifted[0][1] - xy) * (shifted[1][0] - xx)) / step**2
    np.testing.assert_allclose(weight, det, atol=2e-6)
    assert np.abs(weight - 1).max() > 1e-3                              # a Jacobian that matters
    Float = renderer.Float
    gx, gy, gw = eye.display_point(Float(d[:, 0]), Float(d[:, 1]), Float(a[:, 0]), Float(a[:, 1]), dr)
    np.testing.assert_allclose(np.array(gx), xx, atol=2e-4)
    np.testing.assert_allclose(np.array(gw), weight, atol=1e-5)


@pytest.fixture(scope="module")
def measured_renders(renderer):
    """A 20 x 16-pinhole crop about 9 deg off the eye's axis (coma 0.27 um there, none on the axis)."""
    base = load_config("ipod-touch4").cropped(20, 16).replace("eye", offset_x_mm=-35.0, offset_y_mm=-20.0)
    cfg = _measured(base, _rows(0.03))
    return cfg, _render(cfg, "holes", 2048, seed=3), _render(cfg, "film", 256, seed=4)


def test_film_and_hole_renders_of_a_measured_eye_match_its_operator(measured_renders):
    cfg, holes, film = measured_renders
    P = LightFieldProjection(cfg)
    inside = P.interior()
    expected = P.apply(_pattern())
    assert _z(holes, mask=inside, expected=expected).passed
    assert _z(film, mask=inside, expected=expected).passed
    assert _z(film, holes).passed
    on_axis = dataclasses.replace(cfg, eye=dataclasses.replace(cfg.eye, field=None,
                                                               zernike_um=tuple(build_hardware(cfg).eye.wavefront_um)))
    assert not _z(holes, mask=inside, expected=LightFieldProjection(on_axis).apply(_pattern())).passed


def test_a_table_beside_the_axis_is_written_without_an_on_axis_wavefront():
    """An eye 60 mm to the right of the display's centre: its table surrounds the display but not
    the axis, which nothing but an on-axis summary needs -- the scene carries the table alone."""
    from vcsim.render.scene import scene_xml
    rows = [{"x_deg": x, "y_deg": y, "zernike_um": [0, 0, 0, 0, 0, 0, 0, c]}
            for x, y, c in ((-25.0, -10.0, 0.1), (-2.0, -10.0, 0.2), (-25.0, 10.0, 0.3), (-2.0, 10.0, 0.15))]
    cfg = _measured(load_config("ipod-touch4", ["eye.offset_x_mm=60"]), rows)
    xml = scene_xml(cfg)
    assert 'name="field_table"' in xml and 'name="zernike_um"' not in xml
    assert LightFieldProjection(cfg).apply(np.ones((640, 960))).max() > 0.5
    from vcsim.reports.eye import eye_summary, format_eye_summary
    summary = eye_summary(cfg, field_deg=(-10.0, 0.0))                  # inside the table: its wavefront there
    assert summary["focus_mm"] is None and "do not surround the eye's axis" in summary["note"]
    assert summary["zernike_um"][7] == pytest.approx(ZernikeEye(6.0, 250.0, field=rows).zernike_at((-10.0, 0.0))[7])
    assert "focus_mm         -" in format_eye_summary(summary, "beside")
    middle = eye_summary(cfg)                                   # no field asked: the mean of the table's points
    assert middle["field_deg"] == pytest.approx([-13.5, 0.0]) and "mean of the points" in middle["note"]
    assert middle["zernike_um"][7] == pytest.approx(ZernikeEye(6.0, 250.0, field=rows).zernike_at((-13.5, 0.0))[7])
    with pytest.raises(VcsimError, match="outside the eye.field points"):
        eye_summary(cfg, field_deg=(0.0, 0.0))                  # the axis, asked for: refused, not moved
