"""Ray-traced schematic eyes: the exact tracer, the Navarro eye's published numbers, accommodation,
landing, the wavefront reduction to Zernike coefficients, validity flags, a camera lens."""

import math

import numpy as np
import pytest

from vcsim.errors import VcsimError
from vcsim.eyes import SchematicEye, ZernikeEye, camera_singlet, make_eye, navarro_eye, navarro_surfaces
from vcsim.eyes.chromatic_aberration import chromatic_difference_d
from vcsim.eyes.materials import Material, navarro_index
from vcsim.eyes.navarro import VITREOUS_1985_MM
from vcsim.eyes.surfaces import OpticalSystem, Surface, drjit_namespace
from vcsim.eyes.traced_wavefront import FAR_MM

S3, S5, S7 = math.sqrt(3.0), math.sqrt(5.0), math.sqrt(7.0)

# Escudero-Sanz & Navarro (1999) at 543 nm, as tabulated (visisipy NavarroMaterials543, optiland)
ROWS_543 = [
    {"name": "cornea front", "radius_mm": 7.72, "conic": -0.26, "thickness_mm": 0.55, "index": 1.3777},
    {"name": "cornea back", "radius_mm": 6.50, "thickness_mm": 3.05, "index": 1.3391},
    {"name": "iris", "is_stop": True, "index": 1.3391},
    {"name": "lens front", "radius_mm": 10.2, "conic": -3.1316, "thickness_mm": 4.0, "index": 1.4222},
    {"name": "lens back", "radius_mm": -6.0, "conic": -1.0, "thickness_mm": 16.3203, "index": 1.3377},
    {"name": "retina", "radius_mm": -12.0},
]


def test_conic_trace_is_exact_for_a_cartesian_ellipsoid():
    # an ellipsoid of eccentricity 1/n images a point at infinity perfectly (Descartes): every
    # parallel ray crosses the axis at the paraxial focus n R / (n - 1)
    n, r = 1.5, 10.0
    f = n * r / (n - 1)
    system = OpticalSystem([Surface(r, -1 / n ** 2, f, Material.constant(n)), Surface(name="focus")])
    h = np.linspace(-0.8 * r, 0.8 * r, 41)
    t = np.linspace(0, 2 * np.pi, 41)
    ox, oy = h * np.cos(t), h * np.sin(t)
    tr = system.trace(ox, oy, np.full_like(h, -5.0), 0 * h, 0 * h, np.ones_like(h), 550.0)
    assert tr.valid.all()
    np.testing.assert_allclose(tr.x, 0, atol=1e-12)
    np.testing.assert_allclose(tr.y, 0, atol=1e-12)
    assert system.paraxial(550.0).back_focal_z == pytest.approx(f)


def test_missed_surfaces_and_total_internal_reflection_are_flagged():
    block = OpticalSystem([Surface(math.inf, 0, 5.0, Material.constant(1.5), name="entry"),
                           Surface(-4.0, 0, 10.0, Material.constant(1.0), name="exit"),
                           Surface(name="image")])
    h = np.array([1.0, 3.0, 5.0])      # fine; sin i = 3/4 > 1/1.5: TIR; outside the sphere: missed
    tr = block.trace(h, 0 * h, np.full(3, -1.0), 0 * h, 0 * h, np.ones(3), 550.0)
    assert tr.valid.tolist() == [True, False, False]
    assert tr.failed_at.tolist() == [-1, 1, 1]
    assert tr.failure.tolist() == [0, 2, 1]
    # the eye refuses a pupil its cornea cannot pass, with one line naming the surface
    with pytest.raises(VcsimError) as err:
        navarro_eye(pupil_mm=19.0)
    assert "\n" not in str(err.value) and "cornea front" in str(err.value)


def test_navarro_paraxial_matches_opticstudio_and_optiland_at_543nm():
    # OpticStudio/optiland values for this model (visisipy backend comparison; optiland test_paraxial)
    eye = SchematicEye.from_table(ROWS_543, pupil_mm=3.4002184, distance_mm=250.0, wavelength_nm=543.0)
    p = eye.paraxial
    assert -p.focal_length_mm == pytest.approx(-16.46790413205317, rel=1e-9)
    assert p.image_focal_length_mm == pytest.approx(22.029115357447527, rel=1e-9)
    assert p.front_focal_z == pytest.approx(-14.885414454279617, rel=1e-9)
    assert p.back_focal_z - p.image_z == pytest.approx(1.3739473936281545e-05, abs=1e-9)
    assert p.principal_z == pytest.approx(1.5824896777735535, rel=1e-9)
    assert p.principal_image_z - p.image_z == pytest.approx(-22.02910161797359, rel=1e-9)
    assert p.nodal_z == pytest.approx(7.143700903167909, rel=1e-9)
    assert p.entrance_pupil_z == pytest.approx(3.0400955345639176, rel=1e-9)
    assert 3.0 * p.pupil_magnification == pytest.approx(3.4002184, rel=1e-7)     # stop diameter 3.0
    assert eye.stop_radius_mm == pytest.approx(1.5, rel=1e-7)
    assert p.power_d == pytest.approx(60.72, abs=0.01)
    # the built-in eye (unrounded dispersion formula) agrees to the tabulated indices' rounding
    nav = navarro_eye(pupil_mm=3.4, wavelength_nm=543.0)
    assert nav.power_d == pytest.approx(p.power_d, abs=5e-3)
    assert nav.paraxial.focus_vergence_d == pytest.approx(0.0, abs=0.01)      # emmetropic at 543 nm (1999)


def test_navarro_media_dispersion_and_1985_power():
    # Herzberger interpolation reproduces Escudero-Sanz & Navarro (1999) Table 1 (+-2e-4; the one
    # outlier is the aqueous at 458 nm, 1.34435 vs 1.3445)
    table = {458: (1.3828, 1.3445, 1.4292, 1.3428), 543: (1.3777, 1.3391, 1.4222, 1.3377),
             589.3: (1.376, 1.3374, 1.42, 1.336), 632.8: (1.3747, 1.336, 1.4183, 1.3347)}
    for nm, ns in table.items():
        got = [navarro_index(m, nm) for m in ("cornea", "aqueous", "lens", "vitreous")]
        np.testing.assert_allclose(got, ns, atol=2e-4)
    assert navarro_index("lens", 589.3, 2.0) - navarro_index("lens", 589.3) == pytest.approx(9e-5 * 24)
    # Navarro 1985: about 60.4 D unaccommodated (589.3 nm); vitreous 16.40 makes it emmetropic there
    eye = navarro_eye(pupil_mm=4.0, wavelength_nm=589.3, vitreous_mm=VITREOUS_1985_MM)
    assert eye.power_d == pytest.approx(60.4, abs=0.05)
    assert eye.paraxial.focus_vergence_d == pytest.approx(0.0, abs=0.03)
    default = navarro_eye(pupil_mm=4.0)
    assert default.wavelength_nm == 555.0 and default.power_d == pytest.approx(60.63, abs=0.01)


def test_accommodation_formulas_and_focus_solving():
    a = 3.0
    ln = math.log(a + 1)
    s = navarro_surfaces(a)
    assert s[3].radius_mm == pytest.approx(10.2 - 1.75 * ln) and s[4].radius_mm == pytest.approx(-6.0 + 0.2294 * ln)
    assert s[3].conic == pytest.approx(-3.1316 - 0.34 * ln) and s[4].conic == pytest.approx(-1.0 - 0.125 * ln)
    assert s[1].thickness_mm == pytest.approx(3.05 - 0.05 * ln) and s[3].thickness_mm == pytest.approx(4.0 + 0.1 * ln)
    assert s[4].thickness_mm == 16.3203 and s[5].radius_mm == -12.0
    for pupil, focus in ((5.0, 250.0), (5.0, 450.0), (5.0, 1500.0), (2.0, math.inf)):
        eye = navarro_eye(pupil_mm=pupil, distance_mm=300.0, focus_mm=focus)
        assert eye.focus_vergence_d == pytest.approx(1000 / focus, rel=1e-9, abs=1e-9)     # the best focus
        assert eye.zernike_um(28)[4] != 0 and 0.0 < eye.accommodation_d < 10.0
        at_focus = navarro_eye(pupil_mm=pupil, distance_mm=min(focus, FAR_MM), accommodation_d=eye.accommodation_d)
        assert at_focus.zernike_um(15)[4] == pytest.approx(0.0, abs=1e-6)     # no defocus there
    near, far = navarro_eye(focus_mm=250.0), navarro_eye(focus_mm=1500.0)
    assert near.accommodation_d > far.accommodation_d and near.power_d > far.power_d
    # ~ 1000/250 less the 6 mm pupil's spherical aberration, which focuses it 0.66 D nearer
    assert near.accommodation_d == pytest.approx(3.71, abs=0.01)
    assert near.paraxial_focus_mm == pytest.approx(264.1, abs=0.1)      # the pupil centre focuses farther
    with pytest.raises(VcsimError) as err:
        navarro_eye(focus_mm=90.0)                                     # > 10 D
    assert "\n" not in str(err.value)
    with pytest.raises(VcsimError, match="far point is 1702 mm"):    # the relaxed 6 mm eye's best focus
        navarro_eye(focus_mm=2000.0)
    with pytest.raises(VcsimError):
        navarro_eye(focus_mm=5000.0, vitreous_mm=17.0)                 # myopic eye: far point nearer
    with pytest.raises(VcsimError):
        navarro_eye(accommodation_d=1.0, focus_mm=500.0)


def test_landing_reduces_to_the_thin_lens_paraxially():
    eye = navarro_eye(pupil_mm=0.5, distance_mm=250.0, accommodation_d=1.0)
    beta = 1 - eye.distance_mm * eye.paraxial.focus_vergence_d / 1000
    rng = np.random.default_rng(0)
    a = rng.uniform(-0.07, 0.07, (50, 2))
    x = rng.uniform(-0.5, 0.5, (50, 2))
    p = eye.landing(a, x)
    np.testing.assert_allclose(p - x, -a * beta, rtol=1e-3, atol=2e-6)   # residual: SA (~ |A|^2), distortion
    # focused on the display: the chief-ray mapping gives P = X for every chief ray, any field
    focused = navarro_eye(pupil_mm=4.0, distance_mm=250.0, focus_mm=250.0)
    x = np.stack([np.linspace(-60, 60, 9), np.linspace(20, -20, 9)], axis=-1)
    np.testing.assert_allclose(focused.landing(np.zeros_like(x), x), x, atol=1e-8, rtol=0)
    small = navarro_eye(pupil_mm=4.0, distance_mm=250.0, focus_mm=250.0)
    np.testing.assert_allclose(small.landing(np.zeros((1, 2)), np.array([[0.5, -0.3]])), [[0.5, -0.3]], rtol=1e-5)


def test_zernike_reduction_small_pupil_defocus_and_paraxial_curvature():
    for pupil in (0.5, 1.0):
        eye = navarro_eye(pupil_mm=pupil, distance_mm=250.0)
        c = eye.zernike_um(28)
        r = pupil / 2
        dv = eye.paraxial.focus_vergence_d - 1000 / 250.0          # < 0: focus beyond the display
        c20 = r ** 2 * dv / (4 * S3)
        assert c[4] == pytest.approx(c20, rel=5e-3 if pupil > 0.5 else 1.5e-3)
        # the rho^2 coefficient of the fitted polynomial is exactly the paraxial defocus
        a2 = 2 * S3 * c[4] - 6 * S5 * c[12] + 12 * S7 * c[24]
        assert a2 == pytest.approx(r ** 2 * dv / 2, rel=1e-7)
        sym = np.delete(c, [0, 4, 12, 24])
        assert np.abs(sym).max() < 1e-10           # rotational symmetry: no other terms
        assert eye.refraction()["cylinder_d"] == 0.0


def test_navarro_spherical_aberration_at_6mm():
    relaxed = navarro_eye(pupil_mm=6.0, distance_mm=250.0)
    c = relaxed.zernike_um(28)
    # positive spherical aberration; the model's ~0.25 um is above the population mean (~0.13 um,
    # Thibos et al. 2002) - Escudero-Sanz & Navarro note the model matches better off axis
    assert 0.15 < c[12] < 0.35
    assert c[24] > 0
    accommodated = navarro_eye(pupil_mm=6.0, distance_mm=250.0, focus_mm=250.0)
    assert 0 < accommodated.zernike_um(28)[12] < c[12]        # accommodation lowers it (1985 model)
    d = relaxed.describe()
    assert d["hoa_rms_um"] > c[12] and d["paraxial"]["pupil_magnification"] == pytest.approx(1.133, abs=2e-3)


def test_zernike_eye_from_the_schematic_reproduces_its_on_axis_landing():
    nav = navarro_eye(pupil_mm=6.0, distance_mm=250.0, focus_mm=400.0)
    z = ZernikeEye(6.0, 250.0, zernike_um=nav.landing_zernike_um(45))  # base lens focused on the display
    rng = np.random.default_rng(3)
    r = 3.0 * np.sqrt(rng.uniform(0, 1, 300))
    t = rng.uniform(0, 2 * np.pi, 300)
    a = np.stack([r * np.cos(t), r * np.sin(t)], axis=-1)
    p, q = nav.landing(a, np.zeros_like(a)), z.landing(a, np.zeros_like(a))
    blur = np.abs(p).max()
    assert np.abs(p - q).max() < 2e-3 * blur


def test_wavelength_keeps_accommodation_and_blue_is_myopic():
    eye = navarro_eye(pupil_mm=4.0, distance_mm=250.0, focus_mm=400.0)
    blue, red = eye.at_wavelength(450.0), eye.at_wavelength(650.0)
    assert blue.accommodation_d == eye.accommodation_d == red.accommodation_d
    assert blue.focus_mm < eye.focus_mm < red.focus_mm
    lca = blue.focus_vergence_d - red.focus_vergence_d
    thibos = -chromatic_difference_d(650.0, 450.0)
    assert lca == pytest.approx(thibos, rel=0.35)          # Navarro's dispersion vs the chromatic eye


def test_camera_singlet_and_generic_tables():
    cam = camera_singlet(focal_mm=50.0, f_number=8.0, distance_mm=450.0, wavelength_nm=587.56)
    assert cam.power_d == pytest.approx(20.0, rel=1e-9)
    assert cam.pupil_mm == pytest.approx(6.25) and cam.paraxial.pupil_magnification == pytest.approx(1.0)
    assert cam.focus_mm == pytest.approx(450.0, rel=1e-9) and cam.accommodation_d is None
    # best focus: spherical aberration puts the paraxial focus (the pupil centre's) farther out
    assert cam.paraxial_focus_mm > 460.0
    a = np.array([[0.05, 0.0], [0.0, -0.05]])
    paraxial_beta = 1 - 450.0 / cam.paraxial_focus_mm
    np.testing.assert_allclose(cam.landing(a, np.zeros((1, 2))), -a * paraxial_beta, atol=1e-6)
    assert cam.zernike_um(28)[12] > 0                     # an uncorrected singlet: positive SA
    assert cam.at_wavelength(450.0).focus_mm < 450.0      # sensor fixed, glass disperses
    eye = make_eye("schematic", surfaces=ROWS_543, pupil_mm=3.0, distance_mm=250.0, wavelength_nm=543.0)
    assert eye.name == "custom" and eye.power_d == pytest.approx(60.72, abs=0.01)
    for bad in ([{"radius_mm": 5, "colour": 1}, {}], [{"radius_mm": 5, "material": "unobtainium"}, {}],
                [{"radius_mm": 0.0}, {}]):
        with pytest.raises(VcsimError):
            SchematicEye.from_table(bad, pupil_mm=1.0, distance_mm=100.0)


def test_schematic_trace_runs_on_drjit_arrays():
    pytest.importorskip("drjit")
    try:
        from drjit.llvm import Float64
        Float64([1.0]) + 1.0
    except Exception as exc:  # no LLVM back-end on this machine
        pytest.skip(f"Dr.Jit LLVM back-end unavailable: {exc}")
    eye = navarro_eye(pupil_mm=6.0, distance_mm=250.0, focus_mm=400.0)
    rng = np.random.default_rng(4)
    a = rng.uniform(-2, 2, (16, 2))
    x = rng.uniform(-40, 40, (16, 2))
    px, py = eye.landing_xy(*(Float64(v) for v in (a[:, 0], a[:, 1], x[:, 0], x[:, 1])), xp=drjit_namespace())
    np.testing.assert_allclose(np.stack([np.array(px), np.array(py)], axis=-1), eye.landing(a, x), atol=1e-9)


def test_wave_aberration_is_zero_for_a_perfect_surface():
    # the Cartesian ellipsoid behind a stop images a far point perfectly: the exact optical paths to
    # the reference sphere are all equal, and the eye's best focus is that far point
    n, r = 1.5, 10.0
    rows = [{"is_stop": True}, {"radius_mm": r, "conic": -1 / n ** 2, "thickness_mm": n * r / (n - 1), "index": n},
            {"name": "focus"}]
    perfect = SchematicEye.from_table(rows, pupil_mm=8.0, distance_mm=FAR_MM)
    assert np.abs(perfect.zernike_um(45)).max() < 1e-6
    assert abs(perfect.best_focus_vergence_d) < 1e-6


def test_wave_aberration_from_the_exact_optical_path():
    # the relaxed eye, 555 nm, 6 mm, object at infinity (an independent optical-path fit: c4 0.7634,
    # c12 0.2411 um); the wavefront-slope fit of the landing is 1.2 % and 1.8 % lower (it converts
    # ray errors with the paraxial magnification, 0.982 of the real one at the pupil's rim)
    relaxed = navarro_eye(pupil_mm=6.0, distance_mm=FAR_MM, accommodation_d=0.0)
    c = relaxed.zernike_um(28)
    assert c[4] == pytest.approx(0.7634, abs=2e-4) and c[12] == pytest.approx(0.2411, abs=2e-4)
    slope = relaxed.landing_zernike_um(28)
    assert slope[4] / c[4] == pytest.approx(0.988, abs=1e-3) and slope[12] / c[12] == pytest.approx(0.982, abs=1e-3)
    assert relaxed.refraction()["M"] == pytest.approx(-0.588, abs=1e-3)


def test_a_far_display_gives_the_far_eye_not_rounding_errors():
    # before the rays were started near the cornea, 1e9 mm gave c4 = -11.96 um, M = +9.21 D
    far = [navarro_eye(pupil_mm=6.0, distance_mm=d, accommodation_d=0.0) for d in (1e6, 1e9, 1e12)]
    c4 = [e.zernike_um(15)[4] for e in far]
    assert c4[1] == pytest.approx(c4[2], abs=3e-6) and c4[0] == pytest.approx(c4[2], abs=2e-3)   # 1e-6, 1e-3 D apart
    assert far[1].refraction()["M"] == pytest.approx(-0.588, abs=1e-3)
    rays = [e.trace_from_display(np.array([[1.5, -2.0]]), np.zeros((1, 2))) for e in far[1:]]
    assert all(r.valid.all() for r in rays)
    assert math.hypot(rays[0].x[0] - rays[1].x[0], rays[0].y[0] - rays[1].y[0]) < 1e-6    # mm on the retina


def test_best_focus_is_one_meaning_for_every_model():
    # "focused at 450 mm": the Navarro eye's minimum-RMS focus is there, like the thin lens', so both
    # have M = 1000/250 - 1000/450 = 1.78 D at the display; its paraxial focus lies farther out
    nav = navarro_eye(pupil_mm=6.0, distance_mm=250.0, focus_mm=450.0)
    thin = make_eye("thin-lens", pupil_mm=6.0, distance_mm=250.0, focus_mm=450.0)
    assert nav.focus_mm == pytest.approx(450.0, rel=1e-9) and thin.focus_mm == 450.0
    assert nav.refraction()["M"] == pytest.approx(thin.refraction()["M"], abs=2e-3)
    assert thin.refraction()["M"] == pytest.approx(1000 / 250 - 1000 / 450, abs=1e-9)
    assert nav.paraxial_focus_mm == pytest.approx(570.9, abs=0.1)


def test_perceived_position_is_the_chief_rays_origin():
    # at 8.5 deg a plane projection of the curved retina (the retina point's x, y over the paraxial
    # magnification) perceives the chief ray 1.50 % nearer the axis; the chief-ray mapping, not at all
    eye = navarro_eye(pupil_mm=6.0, distance_mm=250.0, focus_mm=450.0)
    x = np.array([[250.0 * math.tan(math.radians(8.5)), 0.0]])
    tr = eye.trace_from_display(np.zeros((1, 2)), x)
    plane = tr.x[0] / eye.paraxial.chief_ray_magnification(250.0)
    assert plane / x[0, 0] == pytest.approx(0.9850, abs=1e-4)
    np.testing.assert_allclose(eye.landing(np.zeros((1, 2)), x), x, atol=1e-8)
    m = eye.chief_rays
    t = np.linspace(0.0, m.t_max, 301)
    np.testing.assert_allclose(m.slope(m.retina_radius(t)), t, atol=1e-9)
