"""PSFs: Fourier optics (thesis Eq. 3.4) against the Airy pattern, Marechal and the geometric limit;
geometric spot diagrams of any eye; both on the display plane with the same orientation."""

import math

import numpy as np
import pytest

from vcsim.errors import VcsimError
from vcsim.eyes import ThinLensEye, ZernikeEye, eye_fourier_psf, fourier_psf, geometric_psf, navarro_eye
from vcsim.eyes.psf import airy_first_zero_rad, strehl_marechal

LAM = 555.0


def _centroid(psf):
    n = psf.intensity.shape[0]
    c = (np.arange(n) - n // 2) * psf.step_mm
    x, y = c[None, :], -c[:, None]
    w = psf.intensity
    return np.array([(w * x).sum(), (w * y).sum()]) / w.sum()


def test_aberration_free_pupil_gives_the_airy_pattern():
    d, dist = 3.0, 250.0
    psf = fourier_psf(np.zeros(1), d, LAM, dist, n_pupil=64, pad=8)
    assert psf.strehl == pytest.approx(1.0, abs=1e-12)
    n = psf.intensity.shape[0]
    c = n // 2
    assert psf.intensity[c, c] == psf.intensity.max()
    row = psf.intensity[c, c:]
    k = next(i for i in range(1, row.size - 1) if row[i] < row[i - 1] and row[i] <= row[i + 1])
    zero = airy_first_zero_rad(LAM, d)
    assert abs(k * psf.step_rad - zero) <= psf.step_rad                 # first dark ring
    np.testing.assert_allclose(psf.intensity[c, c:c + 12], psf.intensity[c - 11:c + 1, c][::-1], rtol=1e-6)
    ee = psf.encircled_energy([zero * dist])[0]
    assert ee == pytest.approx(1 - 0.1622, abs=0.01)                  # 83.8 % inside the first ring


def test_large_defocus_matches_the_geometric_blur_disk():
    # 6 um of defocus over a 6 mm pupil (-4.6 D; 11 waves rms at 555 nm): a 3.5 mm blur radius at
    # 250 mm, ~100 Airy radii. The diffraction edge narrows as 1/sqrt(defocus): at 0.9 of the radius
    # the encircled energies differ by 4.9 % at 2 um, 2.9 % at 4 um, 1.2 % here.
    eye = ZernikeEye(6.0, 250.0, zernike_um=[0, 0, 0, 0, 6.0])
    radius = eye.pupil_radius_mm * abs(eye.distance_mm * eye.refraction()["M"] / 1000)
    assert radius == pytest.approx(3.464, abs=1e-3)
    fourier = eye_fourier_psf(eye, n_pupil=448, pad=2)
    geometric = geometric_psf(eye, step_mm=fourier.step_mm, n_out=fourier.intensity.shape[0], n_rays=100_000)
    assert geometric.lost == 0.0 and fourier.intensity.sum() == pytest.approx(1.0, abs=1e-4)
    radii = radius * np.array([0.25, 0.5, 0.75, 0.9, 1.1, 1.3])
    ee_f = fourier.encircled_energy(radii)
    ee_g = geometric.encircled_energy(radii)
    np.testing.assert_allclose(ee_g, np.minimum((radii / radius) ** 2, 1.0), atol=2e-3)
    np.testing.assert_allclose(ee_f, ee_g, atol=0.02)
    assert fourier.strehl < 0.01


def test_strehl_of_small_aberrations_follows_marechal():
    rng = np.random.default_rng(7)
    for sigma in (0.02, 0.04):
        c = np.zeros(28)
        c[3:28] = rng.normal(0, 1, 25)
        c *= sigma / np.sqrt(np.sum(c ** 2))
        psf = fourier_psf(c, 5.0, LAM, 300.0, n_pupil=96, pad=4)
        assert psf.strehl == pytest.approx(strehl_marechal(sigma, LAM), abs=0.015)
    assert strehl_marechal(0.0, LAM) == 1.0


def test_fourier_and_geometric_psfs_share_orientation():
    # coma displaces the PSF's centroid by d_o * (mean wavefront slope), in both computations
    eye = ZernikeEye(6.0, 250.0, zernike_um=[0, 0, 0, 0, 0, 0, 0, 0.6, 1.0])
    f = eye_fourier_psf(eye, n_pupil=160, pad=3)
    g = geometric_psf(eye, step_mm=f.step_mm, n_out=f.intensity.shape[0], n_rays=50_000)
    cf, cg = _centroid(f), _centroid(g)
    # disk-mean slope of coma c(3,+-1): sqrt8 c / r along OSA x / y -> display (-x, +y)
    expect = 250.0 * 1e-3 * math.sqrt(8) / 3.0 * np.array([-1.0, 0.6])
    np.testing.assert_allclose(cg, expect, atol=0.01 * np.abs(expect).max())
    np.testing.assert_allclose(cf, cg, atol=2 * f.step_mm)


def test_geometric_psf_of_thin_lens_and_schematic_eyes():
    thin = ThinLensEye(3.0, 250.0, focus_mm=400.0)
    psf = geometric_psf(thin, step_mm=0.02, n_out=61, n_rays=20_000)
    radius = 1.5 * abs(thin.blur_factor)
    assert psf.intensity.sum() == pytest.approx(1.0)
    assert psf.encircled_energy([radius * 1.0001])[0] == pytest.approx(1.0)
    assert psf.encircled_energy([radius / 2])[0] == pytest.approx(0.25, abs=2e-3)
    nav = navarro_eye(pupil_mm=4.0, distance_mm=250.0, focus_mm=250.0)
    g = geometric_psf(nav, display_xy=(10.0, -5.0), step_mm=0.01, n_out=81, n_rays=20_000)
    assert g.lost == 0.0 and g.intensity.sum() > 0.99
    f = eye_fourier_psf(nav, n_pupil=64, pad=4, n_out=65)
    assert 0 < f.strehl < 1 and f.intensity.shape == (65, 65)


def test_psf_grid_options():
    psf = fourier_psf(np.zeros(1), 4.0, LAM, 250.0, n_pupil=64, step_mm=0.005)
    assert psf.step_mm == pytest.approx(0.005, rel=0.02)
    with pytest.raises(VcsimError):
        fourier_psf(np.zeros(1), 4.0, LAM, 250.0, n_pupil=64, pad=1)
    with pytest.raises(VcsimError):
        geometric_psf(ThinLensEye(3.0, 250.0, focus_mm=400.0), step_mm=0.01, n_out=10)
