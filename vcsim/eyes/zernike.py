"""Zernike polynomials in the ANSI Z80.28 / OSA standard: values, analytic gradients, fits, power vectors.

Conventions (ANSI Z80.28-2004; Thibos, Applegate, Schwiegerling, Webb & VSIA 2002; thesis Sec. 8.1,
Eqs. 8.2-8.5):

* single index ``j = (n (n + 2) + m) / 2`` from 0 (piston), ``n`` radial order, ``m`` azimuthal
  frequency, ``|m| <= n``, ``n - |m|`` even;
* ``Z_j(rho, theta) = N_n^m R_n^|m|(rho) cos(m theta)`` for ``m >= 0`` and
  ``N_n^m R_n^|m|(rho) sin(|m| theta)`` for ``m < 0``, ``N_n^m = sqrt(2 (n + 1) / (1 + delta_m0))``,
  orthonormal on the unit disk: the disk average of ``Z_i Z_j`` is ``delta_ij``;
* OSA coordinates: ``x`` to the examiner's right (the subject's *left*), ``y`` up, ``z`` out of the
  eye along the line of sight. :func:`display_to_osa` is the one place where vcsim's display
  coordinates (``x`` to the viewer's right) are converted.
* wavefront error ``W`` positive where the wavefront leaving the eye (from a retinal point source) is
  ahead; a myopic eye has ``c_2^0 > 0``.

Every polynomial is evaluated in Cartesian form, ``Z = N sum_k a_k (x^2 + y^2)^k Re/Im (x + i y)^|m|``,
so values and gradients are exact polynomials with no singularity at the pupil centre (no finite
differences, no polar angle). The gradient uses ``d/dx Re z^m = m Re z^(m-1)``,
``d/dy Re z^m = -m Im z^(m-1)``, ``d/dx Im z^m = m Im z^(m-1)``, ``d/dy Im z^m = m Re z^(m-1)``.

The thesis' table of Cartesian forms and derivatives (Fig. 8.4) has transcription errors (j = 12 lacks
the factor 6 on ``rho^4``; j = 13 is ``(4 rho^2 - 3)(x^2 - y^2)``, not ``(x^2 - y^2)(x^2 + 7 y^2)``;
the derivatives listed for both are right); its Eq. 8.8 sums the normals
``(-dx, -dy, 1)`` of each term, which also sums the ``z`` components. Here the wavefront slope is
``grad W = sum_j c_j grad Z_j`` and the normal is ``(-W_x, -W_y, 1)``.

The basis functions below use only ``+``, ``*`` on the arrays passed in, so the same code runs on
NumPy or Dr.Jit arrays.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from vcsim.errors import VcsimError

__all__ = [
    "MAX_TERMS",
    "display_to_osa",
    "fit_zernike",
    "fit_zernike_gradient",
    "hoa_rms_um",
    "n_terms_through_order",
    "normalisation",
    "osa_index",
    "osa_nm",
    "power_vector",
    "power_vector_from_sphero_cylinder",
    "radial_coefficients",
    "sphero_cylinder",
    "varying_wavefront_gradient",
    "wavefront",
    "wavefront_gradient",
    "zernike",
    "zernike_basis",
    "zernike_from_power_vector",
    "zernike_gradient",
    "zernike_name",
]

MAX_TERMS = 231  # through radial order 20; float64 stays accurate well beyond the 66 terms tested

_NAMES = {
    0: "piston", 1: "vertical tilt", 2: "horizontal tilt", 3: "oblique astigmatism", 4: "defocus",
    5: "vertical astigmatism", 6: "vertical trefoil", 7: "vertical coma", 8: "horizontal coma",
    9: "oblique trefoil", 10: "oblique quadrafoil", 11: "oblique secondary astigmatism",
    12: "primary spherical", 13: "vertical secondary astigmatism", 14: "vertical quadrafoil",
    24: "secondary spherical",
}


def osa_index(n: int, m: int) -> int:
    """OSA/ANSI single index ``j = (n (n + 2) + m) / 2`` (thesis Eq. 8.5).

    Parameters
    ----------
    n, m : int
        Radial order (>= 0) and azimuthal frequency (``|m| <= n``, ``n - |m|`` even).

    Returns
    -------
    int
        j, from 0 (piston).

    Raises
    ------
    VcsimError
        For an (n, m) pair that is not a Zernike polynomial.

    References
    ----------
    ANSI Z80.28-2004; Thibos et al., "Standards for reporting the optical aberrations of eyes",
    J. Refract. Surg. 18, S652 (2002); thesis Eq. 8.5.
    """
    n, m = int(n), int(m)
    if n < 0 or abs(m) > n or (n - abs(m)) % 2:
        raise VcsimError(f"no Zernike polynomial with n = {n}, m = {m} (need |m| <= n, n - |m| even)")
    return (n * (n + 2) + m) // 2


def osa_nm(j: int) -> tuple[int, int]:
    """Radial order and azimuthal frequency ``(n, m)`` of OSA index ``j`` (inverse of :func:`osa_index`).

    Parameters
    ----------
    j : int
        OSA single index, >= 0.

    Returns
    -------
    tuple of int
        ``(n, m)``.

    References
    ----------
    ANSI Z80.28-2004; thesis Eq. 8.5.
    """
    j = int(j)
    if j < 0:
        raise VcsimError(f"Zernike index must be >= 0, not {j}")
    n = int(math.ceil((-3.0 + math.sqrt(9.0 + 8.0 * j)) / 2.0))
    while n * (n + 3) // 2 < j:  # guard against rounding for very large j
        n += 1
    while n > 0 and (n - 1) * (n + 2) // 2 >= j:
        n -= 1
    m = 2 * j - n * (n + 2)
    return n, m


def n_terms_through_order(n: int) -> int:
    """Number of OSA terms with radial order <= n: ``(n + 1)(n + 2) / 2``.

    Parameters
    ----------
    n : int
        Highest radial order.

    Returns
    -------
    int
        28 for n = 6, 66 for n = 10.

    References
    ----------
    ANSI Z80.28-2004 (single-index ordering, thesis Eq. 8.5).
    """
    return (int(n) + 1) * (int(n) + 2) // 2


def normalisation(n: int, m: int) -> float:
    """Normalisation ``N_n^m = sqrt(2 (n + 1) / (1 + delta_m0))``: unit RMS over the unit disk.

    Parameters
    ----------
    n, m : int
        Radial order and azimuthal frequency.

    Returns
    -------
    float

    References
    ----------
    Thesis Eq. 8.3; ANSI Z80.28-2004.
    """
    return math.sqrt((2.0 if m else 1.0) * (n + 1))


def radial_coefficients(n: int, m: int) -> list[tuple[int, int]]:
    """Coefficients of ``R_n^|m|(rho) = rho^|m| sum_k a_k rho^(2k)``.

    From the radial polynomial ``R = sum_s (-1)^s (n - s)! / (s! ((n + |m|)/2 - s)!
    ((n - |m|)/2 - s)!) rho^(n - 2s)``, with ``k = (n - |m|)/2 - s``.

    Parameters
    ----------
    n, m : int
        Radial order and azimuthal frequency.

    Returns
    -------
    list of tuple
        ``[(k, a_k), ...]`` with exact integer ``a_k``.

    References
    ----------
    Thesis Eq. 8.4.
    """
    ma = abs(m)
    out = []
    for s in range((n - ma) // 2 + 1):
        a = (-1) ** s * math.factorial(n - s) // (
            math.factorial(s) * math.factorial((n + ma) // 2 - s) * math.factorial((n - ma) // 2 - s))
        out.append(((n - ma) // 2 - s, a))
    return out


def zernike_name(j: int) -> str:
    """A conventional name for term j (``"Z(n,m)"`` where none is customary).

    Parameters
    ----------
    j : int
        OSA index.

    Returns
    -------
    str

    References
    ----------
    Thesis Fig. 8.2 (ANSI naming).
    """
    n, m = osa_nm(j)
    return _NAMES.get(j, f"Z({n},{m})")


def display_to_osa(x, y):
    """Convert display-plane coordinates (or vector components) to OSA/ANSI coordinates, and back.

    vcsim's display ``x`` is the viewer's (the subject's) right; OSA/ANSI ``x`` is the examiner's right,
    i.e. the subject's left. ``y`` is up in both. So ``x_osa = -x_display``, ``y_osa = y_display``. The
    map is a reflection, its own inverse, and points and vectors (e.g. wavefront gradients)
    transform alike. This is the only place in :mod:`vcsim.eyes` where the orientation changes.

    Parameters
    ----------
    x, y : array_like
        Coordinates or vector components in one frame.

    Returns
    -------
    tuple
        ``(x, y)`` in the other frame.

    References
    ----------
    ANSI Z80.28-2004 Sec. 4 (coordinate system: right-handed, z along the line of sight out of the eye,
    viewed by the examiner); Thibos et al., J. Refract. Surg. 18, S652 (2002).
    """
    return -x, y


def _powers(x, y, n_max: int):
    """``(x^2 + y^2)^k`` for k <= n_max/2 and ``(Re, Im) (x + i y)^m`` for m <= n_max (real arithmetic)."""
    r2 = x * x + y * y
    r2k = [x * 0 + 1.0]
    for _ in range(n_max // 2):
        r2k.append(r2k[-1] * r2)
    re = [x * 0 + 1.0]
    im = [x * 0]
    for _ in range(n_max):
        a, b = re[-1], im[-1]
        re.append(a * x - b * y)
        im.append(a * y + b * x)
    return r2k, re, im


def _terms(n_terms: int, x, y, gradient: bool, js=None):
    """Lists of Z_j (and dZ_j/dx, dZ_j/dy) for j < n_terms (or only j in ``js``); operators only."""
    if not 1 <= n_terms <= MAX_TERMS:
        raise VcsimError(f"number of Zernike terms must be in 1..{MAX_TERMS}, not {n_terms}")
    js = range(n_terms) if js is None else list(js)
    n_max = max((osa_nm(j)[0] for j in js), default=0)
    r2k, re, im = _powers(x, y, n_max)
    zs, gxs, gys = [], [], []
    for j in js:
        n, m = osa_nm(j)
        ma = abs(m)
        norm = normalisation(n, m)
        coefs = radial_coefficients(n, m)
        poly = 0.0
        for k, a in coefs:
            poly = poly + a * r2k[k]
        ang = re[ma] if m >= 0 else im[ma]
        zs.append(norm * poly * ang)
        if not gradient:
            continue
        dpoly = 0.0  # d poly / d(r2); d/dx = 2x d/d(r2)
        for k, a in coefs:
            if k > 0:
                dpoly = dpoly + (a * k) * r2k[k - 1]
        if ma == 0:
            dax = day = 0.0
        elif m > 0:
            dax, day = ma * re[ma - 1], -ma * im[ma - 1]
        else:
            dax, day = ma * im[ma - 1], ma * re[ma - 1]
        gxs.append(norm * (2.0 * x * dpoly * ang + poly * dax))
        gys.append(norm * (2.0 * y * dpoly * ang + poly * day))
    return zs, gxs, gys


def zernike_basis(n_terms: int, x, y, *, gradient: bool = False):
    """All OSA Zernike polynomials ``Z_0 .. Z_{n_terms-1}`` (and their Cartesian gradients) at (x, y).

    Parameters
    ----------
    n_terms : int
        Number of terms (28 through 6th order, 66 through 10th).
    x, y : array_like
        Points in OSA coordinates on the unit disk (values outside extend the polynomials).
    gradient : bool, optional
        Also return ``dZ/dx`` and ``dZ/dy`` (analytic).

    Returns
    -------
    ndarray or tuple of ndarray
        ``Z`` of shape ``(n_terms, *shape)``; with ``gradient`` the tuple ``(Z, dZ/dx, dZ/dy)``.

    References
    ----------
    Thesis Eqs. 8.2-8.4 and Sec. 8.2 (tangents by direct differentiation); ANSI Z80.28-2004.
    """
    x, y = np.broadcast_arrays(np.asarray(x, dtype=float), np.asarray(y, dtype=float))
    zs, gxs, gys = _terms(n_terms, x, y, gradient)
    z = np.stack([np.broadcast_to(t, x.shape) for t in zs])
    if not gradient:
        return z
    gx = np.stack([np.broadcast_to(t, x.shape) for t in gxs])
    gy = np.stack([np.broadcast_to(t, x.shape) for t in gys])
    return z, gx, gy


def zernike(j: int, x, y) -> np.ndarray:
    """The OSA Zernike polynomial ``Z_j``.

    Parameters
    ----------
    j : int
        OSA index.
    x, y : array_like
        OSA unit-disk coordinates.

    Returns
    -------
    ndarray

    References
    ----------
    Thesis Eq. 8.2; ANSI Z80.28-2004.
    """
    return zernike_basis(int(j) + 1, x, y)[int(j)]


def zernike_gradient(j: int, x, y) -> tuple[np.ndarray, np.ndarray]:
    """Analytic Cartesian gradient ``(dZ_j/dx, dZ_j/dy)`` (per unit of normalised coordinate).

    Parameters
    ----------
    j : int
        OSA index.
    x, y : array_like
        OSA unit-disk coordinates.

    Returns
    -------
    tuple of ndarray

    References
    ----------
    Thesis Sec. 8.2 and Fig. 8.4 (whose j = 12, 13 polynomials are misprinted); derived here from the
    radial formula, Eq. 8.4.
    """
    _, gx, gy = zernike_basis(int(j) + 1, x, y, gradient=True)
    return gx[int(j)], gy[int(j)]


def _coeff_list(coeffs) -> list[float]:
    c = [float(v) for v in np.asarray(coeffs, dtype=float).ravel()]
    if not c:
        raise VcsimError("no Zernike coefficients given")
    if not all(math.isfinite(v) for v in c):
        raise VcsimError("Zernike coefficients must be finite")
    return c


def wavefront(coeffs: Sequence[float], x, y, *, xp=np):
    """``W = sum_j c_j Z_j(x, y)`` in the units of ``coeffs`` (thesis Eq. 8.6).

    Parameters
    ----------
    coeffs : sequence of float
        OSA coefficients from j = 0.
    x, y : array_like
        OSA unit-disk coordinates.
    xp : module, optional
        Array module (NumPy, or ``drjit`` types) — only arithmetic is used.

    Returns
    -------
    array
        W at the points.

    References
    ----------
    Thesis Eq. 8.6; ANSI Z80.28-2004.
    """
    c = _coeff_list(coeffs)
    js = [j for j, cj in enumerate(c) if cj]
    zs, _, _ = _terms(len(c), x, y, False, js)
    w = x * 0.0
    for j, z in zip(js, zs):
        w = w + c[j] * z
    return w


def wavefront_gradient(coeffs: Sequence[float], x, y, *, xp=np):
    """``grad W = sum_j c_j grad Z_j`` at OSA unit-disk coordinates (analytic).

    Parameters
    ----------
    coeffs : sequence of float
        OSA coefficients from j = 0.
    x, y : array_like
        OSA unit-disk coordinates.
    xp : module, optional
        Array module; only arithmetic is used.

    Returns
    -------
    tuple
        ``(dW/dx, dW/dy)`` per unit of normalised pupil coordinate (divide by the pupil radius for
        a physical slope).

    References
    ----------
    Thesis Sec. 8.2, Eq. 8.7 (tangent vectors; the slope of the sum is the sum of the slopes).
    """
    c = _coeff_list(coeffs)
    return _gradient_sum(c, [j for j, cj in enumerate(c) if cj], x, y)


def varying_wavefront_gradient(coeffs: Sequence, x, y):
    """:func:`wavefront_gradient` with a coefficient per point: ``coeffs[j]`` an array shaped like
    ``x`` (or a number), e.g. a wavefront interpolated across the field at each ray's display point.
    Only arithmetic is used (NumPy or Dr.Jit arrays)."""
    if not coeffs:
        raise VcsimError("no Zernike coefficients given")
    return _gradient_sum(list(coeffs), list(range(len(coeffs))), x, y)


def _gradient_sum(c, js, x, y):
    _, gxs, gys = _terms(len(c), x, y, True, js)
    gx = x * 0.0
    gy = x * 0.0
    for j, dx, dy in zip(js, gxs, gys):
        gx = gx + c[j] * dx
        gy = gy + c[j] * dy
    return gx, gy


def fit_zernike(x, y, values, n_terms: int, *, radius: float = 1.0, weights=None) -> np.ndarray:
    """Least-squares OSA coefficients of sampled wavefront values.

    Parameters
    ----------
    x, y : array_like
        Sample points in OSA coordinates (same units as ``radius``).
    values : array_like
        Wavefront at the points.
    n_terms : int
        Number of coefficients to fit.
    radius : float, optional
        Pupil radius that normalises (x, y) to the unit disk.
    weights : array_like, optional
        Non-negative weights per sample (e.g. quadrature areas).

    Returns
    -------
    ndarray
        Coefficients ``c_0 .. c_{n_terms-1}`` in the units of ``values``.

    References
    ----------
    Thesis Sec. 8.1 ("the coefficients can be obtained by projecting the original wavefront map onto
    the Zernike polynomials"); the discrete projection is this least-squares fit.
    """
    x = np.asarray(x, dtype=float).ravel() / radius
    y = np.asarray(y, dtype=float).ravel() / radius
    v = np.asarray(values, dtype=float).ravel()
    a = zernike_basis(n_terms, x, y).T
    if weights is not None:
        s = np.sqrt(np.asarray(weights, dtype=float).ravel())
        a, v = a * s[:, None], v * s
    coef, *_ = np.linalg.lstsq(a, v, rcond=None)
    return coef


def fit_zernike_gradient(x, y, gx, gy, n_terms: int, *, radius: float = 1.0, weights=None) -> np.ndarray:
    """Least-squares OSA coefficients from sampled wavefront slopes (Hartmann-Shack style modal fit).

    Parameters
    ----------
    x, y : array_like
        Sample points in OSA coordinates (units of ``radius``).
    gx, gy : array_like
        Physical slopes ``dW/dx``, ``dW/dy`` (units of W per unit of x).
    n_terms : int
        Number of coefficients; the piston ``c_0`` has no slope and is returned as 0.
    radius : float, optional
        Pupil radius.
    weights : array_like, optional
        Weights per sample point.

    Returns
    -------
    ndarray
        Coefficients in the units of W.

    References
    ----------
    Thesis Sec. 3.1.2 (Hartmann-Shack aberrometer: the wavefront is fitted to measured slopes);
    Thibos et al. (2002).
    """
    x = np.asarray(x, dtype=float).ravel() / radius
    y = np.asarray(y, dtype=float).ravel() / radius
    _, dzx, dzy = zernike_basis(n_terms, x, y, gradient=True)
    a = np.concatenate([dzx.T, dzy.T]) / radius
    b = np.concatenate([np.asarray(gx, dtype=float).ravel(), np.asarray(gy, dtype=float).ravel()])
    if weights is not None:
        s = np.sqrt(np.tile(np.asarray(weights, dtype=float).ravel(), 2))
        a, b = a * s[:, None], b * s
    coef = np.zeros(n_terms)
    if n_terms > 1:
        coef[1:], *_ = np.linalg.lstsq(a[:, 1:], b, rcond=None)
    return coef


def _c(coeffs, j: int) -> float:
    c = np.asarray(coeffs, dtype=float).ravel()
    return float(c[j]) if j < c.size else 0.0


def power_vector(coeffs_um, radius_mm: float) -> tuple[float, float, float]:
    """Power-vector refraction (M, J0, J45) in dioptres from second-order OSA coefficients.

    ``M = -4 sqrt(3) c_2^0 / r^2``, ``J0 = -2 sqrt(6) c_2^2 / r^2``, ``J45 = -2 sqrt(6) c_2^-2 / r^2``
    with c in micrometres and r the pupil radius in millimetres (um / mm^2 = 1/m). M is the spherical
    equivalent of the correcting lens (negative for a myopic eye, whose c_2^0 > 0).

    Parameters
    ----------
    coeffs_um : array_like
        OSA coefficients from j = 0 in micrometres (j = 3, 4, 5 are used).
    radius_mm : float
        Pupil radius over which the coefficients are defined.

    Returns
    -------
    tuple of float
        (M, J0, J45) in dioptres.

    References
    ----------
    Thibos, Wheeler & Horner, "Power vectors: an application of Fourier analysis to the description and
    statistical analysis of refractive error", Optom. Vis. Sci. 74, 367 (1997); Thibos, Hong, Bradley &
    Applegate, "Accuracy and precision of objective refraction from wavefront aberrations", J. Vis. 4,
    329 (2004), Eq. 3.
    """
    r2 = float(radius_mm) ** 2
    return (-4.0 * math.sqrt(3.0) * _c(coeffs_um, 4) / r2,
            -2.0 * math.sqrt(6.0) * _c(coeffs_um, 5) / r2,
            -2.0 * math.sqrt(6.0) * _c(coeffs_um, 3) / r2)


def zernike_from_power_vector(m_d: float, j0_d: float, j45_d: float, radius_mm: float) -> dict[int, float]:
    """Second-order OSA coefficients of a power vector (the inverse of :func:`power_vector`).

    Parameters
    ----------
    m_d, j0_d, j45_d : float
        Power vector in dioptres.
    radius_mm : float
        Pupil radius.

    Returns
    -------
    dict
        ``{3: c_2^-2, 4: c_2^0, 5: c_2^2}`` in micrometres.

    References
    ----------
    Thibos, Wheeler & Horner, Optom. Vis. Sci. 74, 367 (1997); Thibos et al., J. Vis. 4, 329 (2004).
    """
    r2 = float(radius_mm) ** 2
    return {3: -j45_d * r2 / (2.0 * math.sqrt(6.0)),
            4: -m_d * r2 / (4.0 * math.sqrt(3.0)),
            5: -j0_d * r2 / (2.0 * math.sqrt(6.0))}


def sphero_cylinder(m_d: float, j0_d: float, j45_d: float) -> tuple[float, float, float]:
    """Clinical sphere, cylinder, axis (negative-cylinder convention) of a power vector.

    ``C = -2 sqrt(J0^2 + J45^2)``, ``S = M - C/2``, axis ``alpha = atan2(J45, J0) / 2`` in [0, 180)
    degrees, measured counter-clockwise from OSA +x (the examiner's right) as the examiner sees it
    (TABO); so that ``J0 = -(C/2) cos 2 alpha``, ``J45 = -(C/2) sin 2 alpha``.

    Parameters
    ----------
    m_d, j0_d, j45_d : float
        Power vector in dioptres.

    Returns
    -------
    tuple of float
        (sphere_d, cylinder_d <= 0, axis_deg); axis 0 when there is no cylinder (|C| < 1e-10 D).

    References
    ----------
    Thibos, Wheeler & Horner, Optom. Vis. Sci. 74, 367 (1997), Eqs. 5-6.
    """
    cyl = -2.0 * math.hypot(j0_d, j45_d)
    if abs(cyl) < 1e-10:  # below any meaning (round-off of a fitted wavefront): no cylinder, axis 0
        cyl = 0.0
    axis = 0.0 if cyl == 0.0 else math.degrees(0.5 * math.atan2(j45_d, j0_d)) % 180.0
    if axis >= 180.0 - 1e-12:
        axis = 0.0
    return m_d - cyl / 2.0, cyl, axis


def power_vector_from_sphero_cylinder(sphere_d: float, cylinder_d: float,
                                      axis_deg: float) -> tuple[float, float, float]:
    """Power vector of a sphero-cylinder: ``M = S + C/2``, ``J0 = -(C/2) cos 2a``, ``J45 = -(C/2) sin 2a``.

    Parameters
    ----------
    sphere_d, cylinder_d : float
        Sphere and cylinder (either sign) in dioptres.
    axis_deg : float
        Cylinder axis, TABO (counter-clockwise from OSA +x as the examiner sees the eye).

    Returns
    -------
    tuple of float
        (M, J0, J45) in dioptres.

    References
    ----------
    Thibos, Wheeler & Horner, Optom. Vis. Sci. 74, 367 (1997), Eq. 4.
    """
    a = math.radians(axis_deg)
    return (sphere_d + cylinder_d / 2.0, -cylinder_d / 2.0 * math.cos(2.0 * a),
            -cylinder_d / 2.0 * math.sin(2.0 * a))


def hoa_rms_um(coeffs_um) -> float:
    """RMS of the higher-order aberrations (radial order n >= 3): ``sqrt(sum_{j >= 6} c_j^2)``.

    The OSA basis is orthonormal over the pupil, so the RMS of a sum is the root sum of squares.

    Parameters
    ----------
    coeffs_um : array_like
        OSA coefficients from j = 0.

    Returns
    -------
    float
        In the units of the coefficients.

    References
    ----------
    Thibos et al., J. Refract. Surg. 18, S652 (2002).
    """
    c = np.asarray(coeffs_um, dtype=float).ravel()
    return float(np.sqrt(np.sum(c[6:] ** 2))) if c.size > 6 else 0.0
