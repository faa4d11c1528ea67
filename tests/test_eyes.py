"""Thin-lens and Zernike eyes behind the one Eye interface: landing contract, the signs of every
Zernike term against closed forms, orientation, chromatic law, pupil-cell linearisation."""

import math

import numpy as np
import pytest

from vcsim.errors import VcsimError
from vcsim.eyes import Eye, ThinLensEye, ZernikeEye, make_eye, pupil_cell_slopes
from vcsim.eyes import zernike as zk
from vcsim.eyes.chromatic_aberration import chromatic_difference_d

S3, S6 = math.sqrt(3.0), math.sqrt(6.0)


def _rays(n=400, pupil=6.0, seed=0):
    rng = np.random.default_rng(seed)
    r = pupil / 2 * np.sqrt(rng.uniform(0, 1, n))
    t = rng.uniform(0, 2 * np.pi, n)
    a = np.stack([r * np.cos(t), r * np.sin(t)], axis=-1)
    x = rng.uniform(-60, 60, (n, 2))
    return a, x


def _zernike(n_terms, **terms):
    c = np.zeros(n_terms)
    for j, v in terms.items():
        c[int(j[1:])] = v
    return c


def test_thin_lens_is_the_readme_contract():
    a, x = _rays()
    eye = ThinLensEye(6.0, 250.0, focus_mm=450.0)
    assert isinstance(eye, Eye) and eye.model == "thin-lens"
    np.testing.assert_allclose(eye.landing(a, x), x - a * (1 - 250 / 450), rtol=0, atol=1e-13)
    assert eye.prescription_d == pytest.approx(1000 / 250 - 1000 / 450)
    same = ThinLensEye(6.0, 250.0, prescription_d=eye.prescription_d)
    assert same.focus_mm == pytest.approx(450.0)
    ref = eye.refraction()
    assert ref["M"] == pytest.approx(eye.prescription_d) and ref["cylinder_d"] == 0.0
    assert eye.accommodation_d is None and eye.power_d == pytest.approx(1000 / 450)
    # hyperopic focus (behind the display): c20 < 0; myopic (in front): c20 > 0 (OSA)
    assert eye.zernike_um()[4] < 0
    assert ThinLensEye(6.0, 250.0, focus_mm=200.0).zernike_um()[4] > 0
    assert zk.power_vector(eye.zernike_um(), 3.0)[0] == pytest.approx(eye.prescription_d)
    # in focus: perceived = displayed
    np.testing.assert_allclose(ThinLensEye(6.0, 250.0, focus_mm=250.0).landing(a, x), x, atol=1e-13)


def test_bad_parameters_are_one_line_errors():
    for kwargs in ({"focus_mm": -1.0}, {"focus_mm": 300, "prescription_d": 1.0}, {},
                   {"prescription_d": 5.0}):        # 5 D at 250 mm: focus beyond infinity
        with pytest.raises(VcsimError) as err:
            ThinLensEye(6.0, 250.0, **kwargs)
        assert "\n" not in str(err.value)
    with pytest.raises(VcsimError):
        ThinLensEye(0.0, 250.0, focus_mm=300.0)
    with pytest.raises(VcsimError):
        ZernikeEye(6.0, 250.0, zernike_um=[0, np.nan])
    with pytest.raises(VcsimError):
        make_eye("pinhole", pupil_mm=3)
    with pytest.raises(VcsimError):
        make_eye("thin-lens", pupil_mm=3, distance_mm=250, focus_mm=300, colour="red")


def test_pure_defocus_equals_thin_lens_with_shifted_prescription():
    """THE sign test: c20 > 0 (myopic wavefront) = a thin lens whose prescription is lower by |M|."""
    a, x = _rays(seed=1)
    d_o, f, r = 250.0, 450.0, 3.0
    for c20 in (0.7, -1.3, 2.0):
        m = -4 * S3 * c20 / r ** 2
        zern = ZernikeEye(6.0, d_o, focus_mm=f, zernike_um=_zernike(5, c4=c20))
        thin = ThinLensEye(6.0, d_o, prescription_d=(1000 / d_o - 1000 / f) + m)
        p, q = zern.landing(a, x), thin.landing(a, x)
        np.testing.assert_allclose(p, q, rtol=1e-9, atol=1e-9 * np.abs(q).max())
        assert zern.refraction()["M"] == pytest.approx(thin.prescription_d)
        assert zern.focus_mm == pytest.approx(thin.focus_mm)
        np.testing.assert_allclose(zern.zernike_um(28), thin.zernike_um(28), atol=1e-12)
    # a myopic eye needs a minus lens: positive c20 lowers M
    assert ZernikeEye(6.0, d_o, focus_mm=d_o, zernike_um=_zernike(5, c4=0.5)).refraction()["M"] < 0


def test_tilt_shifts_every_ray_uniformly_with_the_osa_sign():
    a, x = _rays(seed=2)
    d_o, r, c = 300.0, 2.5, 0.8
    base = ThinLensEye(5.0, d_o, focus_mm=500.0).landing(a, x)
    # OSA horizontal tilt c(1,1) > 0: W is ahead at OSA +x = the subject's left = display -x; the
    # beam from the fovea leaves tilted to display +x, so every point is perceived shifted to -x
    p = ZernikeEye(5.0, d_o, focus_mm=500.0, zernike_um=_zernike(3, c2=c)).landing(a, x)
    np.testing.assert_allclose(p - base, np.broadcast_to([-2 * c * 1e-3 * d_o / r, 0.0], p.shape), atol=1e-12)
    # vertical tilt c(1,-1) > 0: W ahead at the top (y is shared by both frames): shift to +y
    p = ZernikeEye(5.0, d_o, focus_mm=500.0, zernike_um=_zernike(3, c1=c)).landing(a, x)
    np.testing.assert_allclose(p - base, np.broadcast_to([0.0, 2 * c * 1e-3 * d_o / r], p.shape), atol=1e-12)


def test_astigmatism_line_foci_at_m_plus_minus_j0():
    d_o, r = 250.0, 3.0
    c20, c22 = 0.4, 0.6
    eye = ZernikeEye(6.0, d_o, focus_mm=d_o, zernike_um=_zernike(6, c4=c20, c5=c22))
    m, j0, j45 = zk.power_vector(eye.zernike_um(), r)
    assert j45 == 0.0
    # meridional powers of the correction: M + J0 along x, M - J0 along y (Thibos 1997)
    focus_x = 1000 / (1000 / d_o - (m + j0))
    focus_y = 1000 / (1000 / d_o - (m - j0))
    t = np.linspace(-3, 3, 13)
    zero = np.zeros_like(t)
    along_x = np.stack([t, zero], axis=-1)
    along_y = np.stack([zero, t], axis=-1)
    x0 = np.array([[7.0, -4.0]])
    px = eye.landing(along_x, x0)
    py = eye.landing(along_y, x0)
    np.testing.assert_allclose(px - x0, np.stack([-t * (1 - d_o / focus_x), zero], axis=-1), atol=1e-12)
    np.testing.assert_allclose(py - x0, np.stack([zero, -t * (1 - d_o / focus_y), ], axis=-1), atol=1e-12)
    # a display at either line focus sees that fan sharp
    for dist, pts, k in ((focus_x, along_x, 0), (focus_y, along_y, 1)):
        at = ZernikeEye(6.0, dist, focus_mm=d_o, zernike_um=_zernike(6, c4=c20, c5=c22))
        np.testing.assert_allclose(at.landing(pts, x0)[:, k], x0[0, k], atol=1e-12)


def test_clinical_cylinder_axis_orientation_tabo():
    """Cylinder axis 45 deg (TABO, as the examiner sees the eye) lies along display (-1, 1)."""
    d_o, f, cyl = 250.0, 400.0, -2.0
    eye = ZernikeEye(6.0, d_o, focus_mm=f, cylinder_d=cyl, axis_deg=45.0)
    ref = eye.refraction()
    m0 = 1000 / d_o - 1000 / f
    assert ref["cylinder_d"] == pytest.approx(cyl) and ref["axis_deg"] == pytest.approx(45.0)
    assert ref["sphere_d"] == pytest.approx(m0 - cyl / 2) and ref["M"] == pytest.approx(m0)
    assert ref["J45"] == pytest.approx(-cyl / 2) and ref["J0"] == pytest.approx(0.0, abs=1e-12)
    t = np.linspace(-3, 3, 7)[:, None]
    u45 = np.array([[-1.0, 1.0]]) / math.sqrt(2)        # OSA 45 deg in display coordinates
    u135 = np.array([[1.0, 1.0]]) / math.sqrt(2)
    for u, vergence in ((u45, 1000 / f + cyl / 2), (u135, 1000 / f - cyl / 2)):
        a = t * u
        p = eye.landing(a, np.zeros((1, 2)))
        np.testing.assert_allclose(p, -a * (1 - d_o * vergence / 1000), atol=1e-12)
    # the pure c(2,-2) term flips sign between OSA and display frames: W_display(x, y) = -W_osa(x, y)
    z = ZernikeEye(6.0, d_o, focus_mm=d_o, zernike_um=_zernike(4, c3=0.5))
    w = z.wavefront_error_mm(np.array([[1.0, 1.0]]))
    assert w[0] == pytest.approx(-0.5e-3 * S6 * 2 * 1.0 * 1.0 / 9)


def test_coma_landing_matches_the_analytic_gradient():
    # horizontal coma c(3,1) = sqrt8 (3 rho^2 - 2) x_osa: slope along OSA x at the pupil centre is
    # -2 sqrt8 c / r (display +x), i.e. the central rays of a positive coma go to display +x
    d_o, r, c = 250.0, 3.0, 0.2
    eye = ZernikeEye(6.0, d_o, focus_mm=d_o, zernike_um=_zernike(9, c8=c))
    p = eye.landing(np.zeros((1, 2)), np.zeros((1, 2)))
    assert p[0] == pytest.approx([2 * math.sqrt(8) * c * 1e-3 * d_o / r, 0.0])
    rng = np.random.default_rng(5)
    a = rng.uniform(-2, 2, (50, 2))
    xo, yo = -a[:, 0] / r, a[:, 1] / r                  # OSA unit-disk coordinates
    gx = math.sqrt(8) * c * (9 * xo ** 2 + 3 * yo ** 2 - 2) / r   # d/dx_osa, per mm
    gy = math.sqrt(8) * c * 6 * xo * yo / r
    expect = d_o * 1e-3 * np.stack([-gx, gy], axis=-1)
    np.testing.assert_allclose(eye.landing(a, np.zeros_like(a)), expect, atol=1e-12)


def test_chromatic_eye_law():
    # Thibos et al. 1992: the eye is 1.72 D more myopic at 400 nm than at 589 nm (ISETBio: -1.7174)
    assert chromatic_difference_d(589.0, 400.0) == pytest.approx(-1.7174, abs=1e-3)
    assert chromatic_difference_d(555.0, 555.0) == 0.0
    assert chromatic_difference_d(450, 650) == pytest.approx(-chromatic_difference_d(650, 450))
    eye = ThinLensEye(6.0, 250.0, focus_mm=450.0)            # reference 555 nm
    blue, red = eye.at_wavelength(450.0), eye.at_wavelength(650.0)
    assert blue.focus_mm < eye.focus_mm < red.focus_mm
    assert blue.prescription_d - eye.prescription_d == pytest.approx(chromatic_difference_d(555, 450))
    assert blue.at_wavelength(555.0).focus_mm == pytest.approx(450.0)
    z = ZernikeEye(6.0, 250.0, focus_mm=450.0, zernike_um=_zernike(13, c12=0.1), reference_nm=589.3)
    zb = z.at_wavelength(450.0)
    assert zb.wavefront_um[12] == pytest.approx(0.1)
    assert zb.refraction()["M"] - z.refraction()["M"] == pytest.approx(chromatic_difference_d(589.3, 450.0))
    with pytest.raises(VcsimError):
        eye.at_wavelength(100.0)


def test_make_eye_and_describe():
    eye = make_eye("zernike", pupil_mm=5.0, distance_mm=300.0, focus_mm=400.0, zernike_um=[0, 0, 0, 0, 0, 0, 0, 0.1])
    d = eye.describe()
    assert d["model"] == "zernike" and d["hoa_rms_um"] == pytest.approx(0.1)
    assert len(d["zernike_um"]) == 28
    assert make_eye("thin-lens", pupil_mm=5.0, distance_mm=300.0, prescription_d=-1.0).focus_mm == pytest.approx(
        1000 / (1000 / 300 + 1))


def test_landing_runs_on_drjit_arrays():
    dr = pytest.importorskip("drjit")
    try:
        from drjit.llvm import Float64
        Float64([1.0]) + 1.0
    except Exception as exc:  # no LLVM back-end on this machine
        pytest.skip(f"Dr.Jit LLVM back-end unavailable: {exc}")
    a, x = _rays(32, seed=6)
    eye = ZernikeEye(6.0, 250.0, focus_mm=400.0, zernike_um=np.linspace(0, 0.1, 28))
    px, py = eye.landing_xy(Float64(a[:, 0]), Float64(a[:, 1]), Float64(x[:, 0]), Float64(x[:, 1]), xp=dr)
    np.testing.assert_allclose(np.stack([np.array(px), np.array(py)], axis=-1), eye.landing(a, x), atol=1e-10)


def test_pupil_cell_linearisation():
    thin = ThinLensEye(6.0, 250.0, focus_mm=450.0)
    cells = pupil_cell_slopes(thin, 8)
    assert cells.max_residual < 1e-15 and cells.inside.sum() < 64 and cells.inside[3, 3]
    # the cell mean of the slope is the exact average (fine quadrature of the analytic gradient)
    eye = ZernikeEye(6.0, 250.0, focus_mm=450.0, zernike_um=_zernike(25, c7=0.15, c12=0.2, c24=0.05))
    res = []
    for n in (4, 8, 16, 32):
        cells = pupil_cell_slopes(eye, n)
        res.append(cells.max_residual)
    assert all(b < a / 3 for a, b in zip(res, res[1:]))     # ~ h^2 convergence
    cells = pupil_cell_slopes(eye, 8)
    i, j = 2, 5
    h = cells.cell_mm
    c = cells.centres[i, j]
    u = np.linspace(-h / 2, h / 2, 201)
    uu, vv = np.meshgrid(u, u)
    pts = np.stack([c[0] + uu.ravel(), c[1] + vv.ravel()], axis=-1)
    wt = np.outer(np.r_[0.5, np.ones(199), 0.5], np.r_[0.5, np.ones(199), 0.5]).ravel()
    mean = (eye.wavefront_slope(pts) * wt[:, None]).sum(axis=0) / wt.sum()
    np.testing.assert_allclose(cells.mean_slope[i, j], mean, rtol=1e-6, atol=1e-12)
    assert cells.max_residual_mm == pytest.approx(cells.max_residual * 250.0)
