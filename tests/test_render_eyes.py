"""The Mitsuba sensors of the Zernike and schematic eyes (vcsim/render/sensors.py) against the models.

Renders are 20 x 16 pinhole crops of the iPod; every comparison is the project's per-cell Z-test
(:func:`vcsim.images.metrics.cell_z_test`, Student-t with the passes' degrees of freedom) and comes with a
control the same test must reject, so that each test can fail.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from vcsim.config import load_config
from vcsim.eyes import ThinLensEye, eye_model, geometric_psf, navarro_eye
from vcsim.images import metrics
from vcsim.projection import LightFieldProjection
from vcsim.render import render_perceived
from vcsim.render.scene import Film, loaded_scene, scene_xml, sensor_xml
from vcsim.render.sensors import exit_pupil_bounds, trace_out_of_eye

BASE = load_config("ipod-touch4").cropped(20, 16)
PASSES = 32
DOF = PASSES - 1
C20 = ThinLensEye(6.0, 250.0, focus_mm=450.0).defocus_um()     # the preset's 1.78 D as a wavefront
COMA = [0.0] * 8 + [0.8]                                        # c(3, 1), horizontal coma, um
ZERNIKE_DEFOCUS = BASE.replace("eye", model="zernike", focus_mm=250.0, zernike_um=[0, 0, 0, 0, C20])
SCHEMATIC = BASE.replace("eye", model="schematic", focus_mm=450.0)


def _pattern(seed=0):
    return (np.random.default_rng(seed).random((BASE.panel.height_px, BASE.panel.width_px)) > 0.5).astype(float)


def _render(cfg, estimator, samples, seed=0, pattern=None):
    return render_perceived(cfg, _pattern() if pattern is None else pattern, estimator=estimator, samples=samples,
                            seed=seed, passes=PASSES, progress=False)


def _z(a, b=None, mask=None, expected=None):
    """Z-test of render ``a`` against render ``b`` (both noisy) or an exact ``expected`` image."""
    if expected is None:
        expected, variance = b.perceived, a.variance + b.variance
    else:
        variance = a.variance
    mask = np.ones(a.perceived.shape, bool) if mask is None else mask
    return metrics.cell_z_test(a.perceived, expected, variance, mask, dof=DOF, exact_tolerance=1e-7)


def _sample_rays(mi, cfg, n=4096, seed=1, position=None):
    """The eye sensor of ``cfg``'s scene, and its rays for n random (film, aperture) samples."""
    rng = np.random.default_rng(seed)
    film = rng.random((n, 2)) if position is None else np.broadcast_to(position, (n, 2))
    aperture = rng.random((n, 2))
    with loaded_scene(mi, cfg, _pattern()) as scene:
        sensor = scene.sensors()[0]
        ray, weight = sensor.sample_ray(0.0, 0.5, mi.Point2f(*film.T), mi.Point2f(*aperture.T))
        o, d = np.array(ray.o, float).T, np.array(ray.d, float).T
        w = np.array(weight, float)
        w = np.broadcast_to(w.reshape(3, -1)[0], (n,))           # thinlens: one weight for all
    eye = np.array([cfg.eye.offset_x_mm, cfg.eye.offset_y_mm, cfg.eye.distance_mm])
    at_pupil = o[:, :2] + ((eye[2] - o[:, 2]) / d[:, 2])[:, None] * d[:, :2] - eye[:2]
    at_display = o[:, :2] + (-o[:, 2] / d[:, 2])[:, None] * d[:, :2] - eye[:2]
    perceived = None if not hasattr(sensor, "half_x") else np.stack(
        [(film[:, 0] - 0.5) * 2 * sensor.half_x, (0.5 - film[:, 1]) * 2 * sensor.half_y], -1)
    return sensor, at_pupil, at_display, d, w, perceived


# ---- zernike_eye -------------------------------------------------------------------------------

def test_zernike_eye_with_only_defocus_is_thinlens_ray_for_ray(renderer):
    """Same film and aperture samples: the same rays as Mitsuba's thinlens at the equivalent focus,
    and each is the ray the contract perceives at its film point."""
    _, a_thin, x_thin, d_thin, w_thin, _ = _sample_rays(renderer, BASE)
    sensor, a, x, d, w, p = _sample_rays(renderer, ZERNIKE_DEFOCUS)
    assert sensor.eye.focus_mm == pytest.approx(450.0, rel=1e-9)
    np.testing.assert_allclose(x, x_thin, atol=2e-5)        # mm on the display plane (float32)
    np.testing.assert_allclose(a, a_thin, atol=2e-5)
    np.testing.assert_allclose(d, d_thin, atol=1e-6)
    assert np.all(w == 1.0) and np.all(w_thin == 1.0)
    coma = BASE.replace("eye", model="zernike", zernike_um=COMA)
    sensor, a, x, _, w, p = _sample_rays(renderer, coma)
    np.testing.assert_allclose(eye_model(coma.eye).landing(a, x), p, atol=5e-5)
    assert np.all(w == 1.0) and np.abs(x - x_thin).max() > 0.5    # coma moves the rays by up to mm


def test_zernike_eye_with_only_defocus_renders_as_thinlens(renderer):
    zernike = _render(ZERNIKE_DEFOCUS, "film", 2048, seed=1)
    thin = _render(BASE, "film", 2048, seed=2)
    assert _z(zernike, thin).passed
    holes = _render(ZERNIKE_DEFOCUS, "holes", 2048, seed=3)
    inside = LightFieldProjection(BASE).interior()
    assert _z(holes, mask=inside, expected=LightFieldProjection(BASE).apply(_pattern())).passed
    elsewhere = LightFieldProjection(BASE.replace("eye", focus_mm=350.0)).apply(_pattern())
    for render in (zernike, holes):                           # the test sees a 0.6 D error
        assert not _z(render, mask=inside, expected=elsewhere).passed


@pytest.fixture(scope="module")
def coma_renders(renderer):
    cfg = BASE.replace("eye", model="zernike", zernike_um=COMA)
    mirrored = BASE.replace("eye", model="zernike", zernike_um=[-c for c in COMA])
    return (cfg, _render(cfg, "holes", 2048, seed=3), _render(cfg, "film", 2048, seed=4),
            _render(mirrored, "holes", 2048, seed=5))


def test_coma_film_and_hole_estimators_agree(coma_renders):
    """A sensor with the x axis mirrored (coma of the other sign) would fail the same test."""
    _, holes, film, mirrored = coma_renders
    assert _z(film, holes).passed
    assert not _z(film, mirrored).passed


def test_coma_renders_match_the_analytic_zernike_operator(coma_renders):
    cfg, holes, film, _ = coma_renders
    P = LightFieldProjection(cfg)
    inside = P.interior()
    expected = P.apply(_pattern())
    assert _z(holes, mask=inside, expected=expected).passed
    assert _z(film, mask=inside, expected=expected).passed
    without = LightFieldProjection(BASE).apply(_pattern())
    assert not _z(holes, mask=inside, expected=without).passed         # the coma is seen


# ---- schematic_eye -----------------------------------------------------------------------------

def test_schematic_sensor_is_the_published_navarro_eye_and_focuses_where_it_says(renderer):
    # Escudero-Sanz & Navarro 1999 at 543 nm, unaccommodated: 60.72 D, emmetropic (OpticStudio)
    relaxed = BASE.replace("eye", model="schematic", accommodation_d=0.0, wavelength_nm=543.0)
    with loaded_scene(renderer, relaxed, _pattern()) as scene:
        eye = scene.sensors()[0].eye
    assert eye.power_d == pytest.approx(60.72, abs=0.01)
    assert eye.paraxial.image_focal_length_mm == pytest.approx(22.0291, abs=5e-3)   # tabulated n: 4 decimals
    assert eye.paraxial.focus_vergence_d == pytest.approx(0.0, abs=0.01)
    # the preset's eye, accommodated to 450 mm: the power and focus the sensor traces with
    model = navarro_eye(6.0, 250.0, focus_mm=450.0)
    sensor, a, x, d, w, p = _sample_rays(renderer, SCHEMATIC, n=20000)
    assert sensor.eye.power_d == pytest.approx(model.power_d, rel=1e-12)
    assert sensor.eye.focus_mm == pytest.approx(450.0, rel=1e-9)
    # paraxial rays from the film centre cross the axis at the paraxial focus (the best focus, 450
    # mm, is nearer: spherical aberration)
    _, a0, x0, _, w0, _ = _sample_rays(renderer, SCHEMATIC, n=40000, position=(0.5, 0.5))
    near = (np.hypot(*a0.T) < 0.2) & (w0 > 0)
    slope = (x0[near] - a0[near]) / 250.0
    crossing = -np.sum(a0[near] * slope, axis=1) / np.sum(slope * slope, axis=1)
    assert near.sum() > 5 and np.abs(crossing - model.paraxial_focus_mm).max() < 3.0
    # every sampled ray is the one the model perceives at its film point
    ok = w > 0
    landed, valid = eye_model(SCHEMATIC.eye).landing_valid(a[ok], x[ok])
    assert valid.all() and np.abs(landed - p[ok]).max() < 2e-4


def test_schematic_weights_are_the_models_jacobian_and_the_bounds_hold_every_ray(renderer):
    """At the film centre the mean weight is the pupil average of |dX/dP| of the model's landing
    (1.3 % above 1 for this eye), to the sampling error; no ray that leaves the eye lies outside
    its exit-pupil bin's box."""
    sensor, a, x, d, w, p = _sample_rays(renderer, SCHEMATIC, n=1 << 20, position=(0.5, 0.5))
    model = eye_model(SCHEMATIC.eye)
    rng = np.random.default_rng(7)
    r, t = 3.0 * np.sqrt(rng.random(100_000)), 2 * np.pi * rng.random(100_000)
    pupil = np.stack([r * np.cos(t), r * np.sin(t)], -1)
    h = 1e-3
    x_at = pupil * (1 - 250 / 450)                  # the display points seen at P = 0, by Newton
    for _ in range(3):
        x_at = x_at - model.landing(pupil, x_at)
    jac = np.stack([(model.landing(pupil, x_at + s) - model.landing(pupil, x_at - s)) / (2 * h)
                    for s in (np.array([h, 0.0]), np.array([0.0, h]))], -1)
    expected = np.mean(1 / np.abs(np.linalg.det(jac)))
    assert expected == pytest.approx(1.0133, abs=5e-4)
    assert abs(w.mean() - expected) < 4 * w.std() / math.sqrt(w.size)
    assert abs(w.mean() - 1.0) > 8 * w.std() / math.sqrt(w.size)    # the test sees the 1.3 %
    # bounds: rays from random retina points through a wide square that get out lie in their box
    optics = sensor.optics
    table = exit_pupil_bounds(optics, sensor.rho_max, sensor.bins)
    d = (rng.random((400, 2)) - 0.5) * 2 * np.array([sensor.half_x, sensor.half_y]) / sensor.distance
    q = np.stack(optics.chief.to_retina(d[:, 0], d[:, 1]), axis=-1)
    e = (rng.random((400, 2000, 2)) - 0.5) * 4 * optics.iris_radius_mm
    qx, qy = (np.repeat(v, 2000) for v in q.T)
    valid = trace_out_of_eye(optics, qx, qy, e[..., 0].ravel(), e[..., 1].ravel())[6]
    rho = np.hypot(qx, qy)
    box = table[np.minimum((rho / sensor.rho_max * sensor.bins).astype(int), sensor.bins - 1)]
    cos, sin = qx / rho, qy / rho
    u = cos * e[..., 0].ravel() + sin * e[..., 1].ravel()
    v = -sin * e[..., 0].ravel() + cos * e[..., 1].ravel()
    inside = (u >= box[:, 0]) & (u <= box[:, 1]) & (v >= box[:, 2]) & (v <= box[:, 3])
    assert valid.sum() > 10_000 and not (valid & ~inside).any()
    assert (valid & inside).sum() / inside.sum() > 0.6                  # and wastes little


def test_schematic_film_and_hole_estimators_agree(renderer):
    holes = _render(SCHEMATIC, "holes", 2048, seed=6)
    film = _render(SCHEMATIC, "film", 2048, seed=7)
    assert _z(film, holes).passed
    thin = _render(BASE, "holes", 2048, seed=8)      # the thin lens at the same paraxial focus
    assert not _z(film, thin).passed                  # the Navarro eye's spherical aberration is seen
    # white: both read the pupil average of |dX/dP| of the exact landing (1.0133 here), not 1
    inside = LightFieldProjection(BASE).interior()
    white = np.ones_like(_pattern())
    for estimator, samples, tolerance in (("holes", 1024, 1.5e-3), ("film", 1024, None)):
        photo = _render(SCHEMATIC, estimator, samples, seed=9, pattern=white)
        mean, error = photo.perceived[inside].mean(), math.sqrt(photo.variance[inside].mean() / inside.sum())
        assert abs(mean - 1.0133) < (tolerance or 0.0) + 4 * error


def test_schematic_point_source_renders_the_geometric_psf(renderer):
    """A 0.4 mm emitting square on the axis, photographed through schematic_eye on a 17 x 17 film
    of 0.2 mm pixels, is the model's geometric PSF (vcsim.eyes.geometric_psf at points across the
    square, binned like the film) in every pixel; the thin lens's uniform blur disk is not."""
    mi, q, side, n = renderer, 0.2, 0.4, 17
    film = Film(n, n, q, 0.0, 0.0, 2 * math.degrees(math.atan(n * q / 2 / 250.0)))
    xml = ('<scene version="3.0.0"><default name="spp" value="64"/>'
           '<integrator type="path"><integer name="max_depth" value="1"/></integrator>\n'
           + sensor_xml(SCHEMATIC, film) +
           f'<shape type="rectangle"><transform name="to_world"><scale x="{side / 2}" y="{side / 2}"/></transform>'
           '<emitter type="area"><rgb name="radiance" value="1"/></emitter>'
           '<bsdf type="diffuse"><rgb name="reflectance" value="0"/></bsdf></shape></scene>')
    scene = mi.load_string(xml)
    passes = [np.array(mi.render(scene, seed=s, spp=256))[..., 0].astype(float) for s in range(PASSES)]
    image = np.mean(passes, 0) * q * q / (side * side)        # the fraction of the pupil's rays per pixel
    variance = np.var(passes, 0, ddof=1) / PASSES * (q * q / (side * side)) ** 2

    def predicted(eye):
        edges = (np.arange(n + 1) - n / 2) * q
        offsets = (np.arange(8) + 0.5) / 8 * side - side / 2
        total = np.zeros((n, n))
        for ox in offsets:
            for oy in offsets:
                psf = geometric_psf(eye, display_xy=(ox, oy), step_mm=q, n_out=n, n_rays=20_000)
                seen = psf.samples_mm + (ox, oy)
                total += np.histogram2d(-seen[:, 1], seen[:, 0], bins=[edges, edges])[0] / 20_000
        return total / offsets.size ** 2

    model = eye_model(SCHEMATIC.eye)
    expected = predicted(model)
    assert expected.sum() == pytest.approx(1.0, abs=1e-9) and image.sum() == pytest.approx(1.0, abs=0.02)
    test = metrics.cell_z_test(image, expected, variance, dof=DOF, exact_tolerance=1e-9)
    assert test.passed
    thin = predicted(ThinLensEye(6.0, 250.0, focus_mm=model.focus_mm))
    assert not metrics.cell_z_test(image, thin, variance, dof=DOF, exact_tolerance=1e-9).passed


def test_scenes_name_their_plugin_and_keep_the_thin_lens_xml(renderer):
    for cfg, plugin in ((ZERNIKE_DEFOCUS, "zernike_eye"), (SCHEMATIC, "schematic_eye")):
        xml = scene_xml(cfg)
        assert f'<sensor type="{plugin}">' in xml and "import vcsim.render" in xml.split("<scene")[0]
    assert '<sensor type="thinlens">' in scene_xml(BASE) and "plugin" not in scene_xml(BASE)


@pytest.mark.parametrize("pose, refused", [("eye.fixation_mm=[0, 0]", False), ("eye.fixation_mm=[10, 0]", True),
                                           ("eye.gaze_deg=[0, 0]", False), ("eye.gaze_deg=[0, 3]", True)])
def test_the_eye_sensor_refuses_what_the_eye_says_is_turned(pose, refused):
    """The schematic_eye sensor asks the eye's own gaze: fixating the axis point is not a turn."""
    from vcsim.errors import VcsimError
    from vcsim.render.scene import check_film_sensor
    cfg = load_config("ipod-touch4", ["eye.model=schematic", pose])
    if refused:
        with pytest.raises(VcsimError, match="not a turned one"):
            check_film_sensor(cfg)
    else:
        check_film_sensor(cfg)
