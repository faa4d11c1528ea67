"""OSA Zernike polynomials: indexing, explicit forms, orthonormality, analytic gradients, fits,
power vectors and clinical refraction."""

import math

import numpy as np
import pytest

from vcsim.errors import VcsimError
from vcsim.eyes import zernike as zk

S3, S5, S6, S8, S10 = (math.sqrt(v) for v in (3, 5, 6, 8, 10))

# Explicit Cartesian forms (OSA/ANSI, x = examiner's right), written out independently of the code.
EXPLICIT = {
    0: lambda x, y: np.ones_like(x),
    1: lambda x, y: 2 * y,
    2: lambda x, y: 2 * x,
    3: lambda x, y: S6 * 2 * x * y,
    4: lambda x, y: S3 * (2 * (x * x + y * y) - 1),
    5: lambda x, y: S6 * (x * x - y * y),
    6: lambda x, y: S8 * (3 * x * x * y - y ** 3),
    7: lambda x, y: S8 * (3 * (x * x + y * y) - 2) * y,
    8: lambda x, y: S8 * (3 * (x * x + y * y) - 2) * x,
    9: lambda x, y: S8 * (x ** 3 - 3 * x * y * y),
    10: lambda x, y: S10 * (4 * x ** 3 * y - 4 * x * y ** 3),
    11: lambda x, y: S10 * (4 * (x * x + y * y) - 3) * 2 * x * y,
    12: lambda x, y: S5 * (6 * (x * x + y * y) ** 2 - 6 * (x * x + y * y) + 1),
    13: lambda x, y: S10 * (4 * (x * x + y * y) - 3) * (x * x - y * y),
    14: lambda x, y: S10 * (x ** 4 - 6 * x * x * y * y + y ** 4),
}


def test_single_index_round_trip():
    for j in range(300):
        n, m = zk.osa_nm(j)
        assert abs(m) <= n and (n - abs(m)) % 2 == 0
        assert zk.osa_index(n, m) == j
    assert [zk.osa_nm(j) for j in (0, 1, 2, 3, 4, 5, 12, 24, 65)] == [
        (0, 0), (1, -1), (1, 1), (2, -2), (2, 0), (2, 2), (4, 0), (6, 0), (10, 10)]
    assert zk.n_terms_through_order(6) == 28 and zk.n_terms_through_order(10) == 66
    with pytest.raises(VcsimError):
        zk.osa_index(2, 1)
    with pytest.raises(VcsimError):
        zk.osa_nm(-1)


def test_explicit_forms_j0_to_14():
    rng = np.random.default_rng(1)
    r = np.sqrt(rng.uniform(0, 1, 500))
    t = rng.uniform(0, 2 * np.pi, 500)
    x, y = r * np.cos(t), r * np.sin(t)
    z = zk.zernike_basis(15, x, y)
    for j, f in EXPLICIT.items():
        np.testing.assert_allclose(z[j], f(x, y), atol=1e-12, err_msg=f"Z{j}")
    assert zk.zernike(12, 0.0, 0.0) == pytest.approx(S5)     # Z12(0) = sqrt5, not the thesis' misprint


def test_orthonormal_on_the_disk_through_j27():
    # exact polar quadrature: Gauss-Legendre in rho (weight rho), uniform in theta
    g, w = np.polynomial.legendre.leggauss(20)
    rho = 0.5 * (g + 1)
    wr = 0.5 * w * rho
    nt = 64
    th = 2 * np.pi * np.arange(nt) / nt
    rr, tt = np.meshgrid(rho, th, indexing="ij")
    ww = np.repeat(wr, nt) * (2 * np.pi / nt) / np.pi       # disk average
    z = zk.zernike_basis(28, (rr * np.cos(tt)).ravel(), (rr * np.sin(tt)).ravel())
    gram = (z * ww) @ z.T
    np.testing.assert_allclose(gram, np.eye(28), atol=1e-12)


def test_gradients_match_central_differences_through_j65():
    rng = np.random.default_rng(2)
    r = np.sqrt(rng.uniform(0, 1, 40))
    t = rng.uniform(0, 2 * np.pi, 40)
    x, y = r * np.cos(t), r * np.sin(t)
    x = np.append(x, 0.0)          # the pupil centre too (no polar singularity)
    y = np.append(y, 0.0)
    h = 1e-6
    _, gx, gy = zk.zernike_basis(66, x, y, gradient=True)
    fx = (zk.zernike_basis(66, x + h, y) - zk.zernike_basis(66, x - h, y)) / (2 * h)
    fy = (zk.zernike_basis(66, x, y + h) - zk.zernike_basis(66, x, y - h)) / (2 * h)
    scale = np.maximum(1.0, np.abs(fx).max(axis=1, keepdims=True))
    assert np.max(np.abs(gx - fx) / scale) < 1e-6
    assert np.max(np.abs(gy - fy) / scale) < 1e-6
    # j = 12, 13: the thesis' table (Fig. 8.4) misprints these polynomials; their derivatives are:
    gx12, gy12 = zk.zernike_gradient(12, x, y)
    np.testing.assert_allclose(gx12, S5 * (24 * x * (x * x + y * y) - 12 * x), atol=1e-12)
    gx13, gy13 = zk.zernike_gradient(13, x, y)
    np.testing.assert_allclose(gx13, S10 * (16 * x ** 3 - 6 * x), atol=1e-12)
    np.testing.assert_allclose(gy13, S10 * (-16 * y ** 3 + 6 * y), atol=1e-12)


def test_wavefront_and_gradient_sum_terms():
    rng = np.random.default_rng(3)
    c = rng.normal(0, 0.1, 45)
    x, y = rng.uniform(-0.7, 0.7, (2, 30))
    z, gx, gy = zk.zernike_basis(45, x, y, gradient=True)
    np.testing.assert_allclose(zk.wavefront(c, x, y), c @ z, atol=1e-13)
    wx, wy = zk.wavefront_gradient(c, x, y)
    np.testing.assert_allclose(wx, c @ gx, atol=1e-12)
    np.testing.assert_allclose(wy, c @ gy, atol=1e-12)


def test_fit_round_trip_values_and_slopes():
    rng = np.random.default_rng(4)
    c = rng.normal(0, 0.2, 28)
    radius = 3.0
    r = radius * np.sqrt(rng.uniform(0, 1, 2000))
    t = rng.uniform(0, 2 * np.pi, 2000)
    x, y = r * np.cos(t), r * np.sin(t)
    w = zk.wavefront(c, x / radius, y / radius)
    np.testing.assert_allclose(zk.fit_zernike(x, y, w, 28, radius=radius), c, atol=1e-10)
    gx, gy = zk.wavefront_gradient(c, x / radius, y / radius)
    fit = zk.fit_zernike_gradient(x, y, gx / radius, gy / radius, 28, radius=radius)
    assert fit[0] == 0.0
    np.testing.assert_allclose(fit[1:], c[1:], atol=1e-10)


def test_power_vectors_and_sphero_cylinder():
    r = 3.0
    # myopia: positive defocus coefficient, negative M
    m, j0, j45 = zk.power_vector([0, 0, 0, 0, 1.0, 0], r)
    assert m == pytest.approx(-4 * S3 / 9) and j0 == 0 and j45 == 0
    m, j0, j45 = zk.power_vector([0, 0, 0, 0.5, 0, -0.25], r)
    assert (j0, j45) == pytest.approx((2 * S6 * 0.25 / 9, -2 * S6 * 0.5 / 9))
    back = zk.zernike_from_power_vector(-2.0, 0.3, -0.4, r)
    assert zk.power_vector([0, 0, 0, back[3], back[4], back[5]], r) == pytest.approx((-2.0, 0.3, -0.4))
    # clinical: -2.00 / -1.00 x 30 -> M = -2.5, J0 = 0.5 cos 60, J45 = 0.5 sin 60
    pv = zk.power_vector_from_sphero_cylinder(-2.0, -1.0, 30.0)
    assert pv == pytest.approx((-2.5, 0.25, 0.5 * math.sin(math.radians(60))))
    assert zk.sphero_cylinder(*pv) == pytest.approx((-2.0, -1.0, 30.0))
    # a plus-cylinder prescription transposes to minus cylinder: +1.00 / +2.00 x 90 = +3.00 / -2.00 x 180(0)
    s, c, a = zk.sphero_cylinder(*zk.power_vector_from_sphero_cylinder(1.0, 2.0, 90.0))
    assert (s, c) == pytest.approx((3.0, -2.0)) and a == pytest.approx(0.0, abs=1e-9)
    for axis in (0.0, 15.0, 90.0, 135.0, 179.0):
        assert zk.sphero_cylinder(*zk.power_vector_from_sphero_cylinder(0.5, -0.75, axis))[2] == pytest.approx(axis)
    assert zk.sphero_cylinder(-1.0, 0.0, 0.0) == (-1.0, 0.0, 0.0)


def test_hoa_rms():
    c = np.zeros(28)
    c[4] = 5.0                 # defocus is not higher order
    c[7], c[12], c[24] = 0.3, 0.4, 1.2
    assert zk.hoa_rms_um(c) == pytest.approx(math.sqrt(0.09 + 0.16 + 1.44))
    assert zk.hoa_rms_um(c[:6]) == 0.0


def test_display_osa_orientation_is_one_reflection():
    x, y = zk.display_to_osa(np.array([1.0, -2.0]), np.array([3.0, 4.0]))
    np.testing.assert_array_equal(x, [-1.0, 2.0])
    np.testing.assert_array_equal(y, [3.0, 4.0])
    assert zk.display_to_osa(*zk.display_to_osa(0.3, -0.2)) == (0.3, -0.2)
