"""Point spread functions of any eye: geometric (ray-traced spot diagram) and Fourier optics.

Both are returned on the **display plane** (what the viewer perceives, mm at ``distance_mm``; angles
are ``mm / distance_mm``), in vcsim's image convention: ``intensity[row, col]`` with row 0 at the
top (+y) and column 0 at the left (-x), centred on the display point, summing to 1.

* :func:`geometric_psf` — rays from one display point through a uniform sampling of the entrance
  pupil, landed with :meth:`Eye.landing <vcsim.eyes.base.Eye.landing>` and binned (geometric optics,
  no diffraction; exact for the schematic eye's real rays).
* :func:`fourier_psf` — thesis Eq. 3.4: the incoherent PSF is the squared modulus of the Fourier
  transform of the pupil function ``P(x, y) exp(i 2 pi W(x, y) / lambda)`` (Fraunhofer diffraction,
  scalar, isoplanatic, small angles), with the pupil's diffraction. The phase sign is chosen so that
  the stationary-phase limit puts the light at ``theta = grad W``: the same place as the geometric
  landing ``P = X + d_o grad W`` (thesis Eq. 3.4 writes ``exp(-i...)`` on both factors; with
  ``|.|^2`` the two conventions differ only by the mirror ``theta -> -theta``).

References: thesis Sec. 3.1.2 (Eqs. 3.3-3.4) and Sec. 8.2 (ray-traced PSFs); Goodman, *Introduction
to Fourier Optics* (3rd ed.), ch. 6 (incoherent imaging); Born & Wolf, *Principles of Optics*,
Sec. 9.1 (Strehl ratio, Marechal criterion).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from vcsim.errors import VcsimError
from vcsim.eyes import zernike as zk
from vcsim.eyes.base import Eye, check_positive
from vcsim.eyes.chromatic_aberration import check_wavelength_nm

__all__ = ["PSF", "airy_first_zero_rad", "encircled_energy", "eye_fourier_psf", "fourier_psf",
           "geometric_psf", "strehl_marechal"]

AIRY_FIRST_ZERO = 1.2196698912665045  # first zero of 2 J1(pi v)/(pi v), in units of lambda / D


def airy_first_zero_rad(wavelength_nm: float, pupil_mm: float) -> float:
    """Angular radius ``1.22 lambda / D`` of the Airy pattern's first dark ring.

    Parameters
    ----------
    wavelength_nm, pupil_mm : float

    Returns
    -------
    float
        Radians.

    References
    ----------
    Born & Wolf, *Principles of Optics*, Sec. 8.5.2; thesis Sec. 3.1.2.
    """
    return AIRY_FIRST_ZERO * wavelength_nm * 1e-6 / pupil_mm


def strehl_marechal(rms_um: float, wavelength_nm: float) -> float:
    """Marechal's approximation ``exp(-(2 pi sigma / lambda)^2)`` of the Strehl ratio.

    Parameters
    ----------
    rms_um : float
        Wavefront RMS (piston and tilt removed), micrometres.
    wavelength_nm : float

    Returns
    -------
    float

    References
    ----------
    Born & Wolf, *Principles of Optics*, Sec. 9.1.3; Mahajan, JOSA 72, 1258 (1982).
    """
    return math.exp(-(2.0 * math.pi * rms_um * 1e3 / wavelength_nm) ** 2)


@dataclass
class PSF:
    """A PSF sampled on the display plane.

    Attributes
    ----------
    intensity : ndarray, shape (n, n)
        Normalised to sum 1; row 0 = top (+y), column 0 = left (-x); the centre sample
        ``[n // 2, n // 2]`` is the display point itself.
    step_mm : float
        Sample spacing on the display plane.
    distance_mm : float
        Pupil to display (angles = mm / distance).
    kind : str
        ``"fourier"`` or ``"geometric"``.
    strehl : float or None
        Peak / diffraction-limited peak (Fourier PSFs).
    samples_mm : ndarray or None
        Ray offsets ``P - X`` (geometric PSFs), for exact encircled energy.
    lost : float
        Fraction of rays that did not reach the image (geometric PSFs).
    """

    intensity: np.ndarray
    step_mm: float
    distance_mm: float
    kind: str
    strehl: float | None = None
    samples_mm: np.ndarray | None = None
    lost: float = 0.0

    @property
    def step_rad(self) -> float:
        """Angular sample spacing (radians)."""
        return self.step_mm / self.distance_mm

    @property
    def coords_mm(self) -> np.ndarray:
        """Sample coordinates along x (columns, increasing) — rows run the same values from +y down."""
        n = self.intensity.shape[1]
        return (np.arange(n) - n // 2) * self.step_mm

    def encircled_energy(self, radii_mm, centre=(0.0, 0.0)) -> np.ndarray:
        """Encircled energy, see :func:`encircled_energy`.

        Parameters
        ----------
        radii_mm : array_like
        centre : tuple of float, optional

        Returns
        -------
        ndarray
        """
        return encircled_energy(self, radii_mm, centre)


def _grid_offsets(n: int, step: float):
    c = (np.arange(n) - n // 2) * step
    x = c[None, :]
    y = -c[:, None]          # row 0 at the top
    return x, y


def encircled_energy(psf: PSF, radii_mm, centre=(0.0, 0.0)) -> np.ndarray:
    """Fraction of the PSF's energy within each radius of ``centre`` (display-plane mm).

    Geometric PSFs use their ray samples (exact for the ray set); sampled intensities sum the samples
    whose centres lie inside (accurate to about one sample spacing in radius).

    Parameters
    ----------
    psf : PSF
    radii_mm : array_like
    centre : tuple of float, optional
        Relative to the display point.

    Returns
    -------
    ndarray
    """
    r = np.atleast_1d(np.asarray(radii_mm, dtype=float))
    cx, cy = centre
    if psf.samples_mm is not None:
        d = np.hypot(psf.samples_mm[:, 0] - cx, psf.samples_mm[:, 1] - cy)
        d.sort()
        total = d.size / max(1e-300, 1.0 - psf.lost)
        return np.searchsorted(d, r, side="right") / total
    x, y = _grid_offsets(psf.intensity.shape[0], psf.step_mm)
    d = np.hypot(x - cx, y - cy).ravel()
    order = np.argsort(d)
    cum = np.cumsum(psf.intensity.ravel()[order])
    k = np.searchsorted(d[order], r, side="right")
    return np.where(k > 0, cum[np.maximum(k - 1, 0)], 0.0)


def _pupil_amplitude(n: int, delta: float, radius: float, supersample: int = 4) -> np.ndarray:
    """Area fraction of each pupil-grid cell inside the disk (supersampled)."""
    c = (np.arange(n) - n // 2) * delta
    s = (np.arange(supersample) + 0.5) / supersample - 0.5
    sub = (c[:, None] + s[None, :] * delta).ravel()
    inside = (sub[:, None] ** 2 + sub[None, :] ** 2) <= radius * radius
    return inside.reshape(n, supersample, n, supersample).mean(axis=(1, 3))


def fourier_psf(zernike_um, pupil_mm: float, wavelength_nm: float, distance_mm: float, *,
                n_pupil: int = 128, pad: int = 4, step_mm: float | None = None,
                n_out: int | None = None) -> PSF:
    """Incoherent diffraction PSF of an OSA wavefront over a circular pupil (thesis Eq. 3.4).

    Parameters
    ----------
    zernike_um : array_like
        OSA coefficients (um) over the pupil radius ``pupil_mm / 2`` (OSA orientation).
    pupil_mm : float
        Pupil diameter D.
    wavelength_nm : float
        Wavelength.
    distance_mm : float
        Pupil to display (the PSF's plane).
    n_pupil : int, optional
        Samples across the pupil diameter (raise it for large aberrations: the wavefront must change
        by less than lambda/2 per sample).
    pad : int, optional
        FFT size / ``n_pupil``: the angular sample is ``lambda / (pad D)``.
    step_mm : float, optional
        Wanted display-plane sample spacing instead of ``pad`` (the pupil sampling is adjusted).
    n_out : int, optional
        Crop the output to ``n_out x n_out`` samples (odd); the intensity keeps its normalisation
        over the full grid, so a cropped PSF sums to the energy inside the crop.

    Returns
    -------
    PSF
        With ``strehl`` = peak / peak of the aberration-free pupil on the same grid.

    References
    ----------
    Thesis Eq. 3.4; Goodman (2005) Sec. 6.3; Born & Wolf Sec. 9.1.
    """
    d_pupil = check_positive("pupil_mm", pupil_mm)
    lam_mm = check_wavelength_nm(wavelength_nm) * 1e-6
    dist = check_positive("distance_mm", distance_mm)
    n_pupil = int(n_pupil)
    if n_pupil < 8:
        raise VcsimError("n_pupil must be >= 8")
    if step_mm is not None:
        dtheta = check_positive("step_mm", step_mm) / dist
        n = int(round(lam_mm * n_pupil / (dtheta * d_pupil)))
        if n < n_pupil:
            raise VcsimError(f"a {step_mm:g} mm step is coarser than this pupil's sampling allows "
                             f"(at most {lam_mm * dist / d_pupil:.4g} mm)")
        delta = lam_mm / (n * dtheta)
    else:
        n = int(pad) * n_pupil
        if n < n_pupil:
            raise VcsimError("pad must be >= 1")
        delta = d_pupil / n_pupil
    r = d_pupil / 2.0
    m = int(math.ceil(r / delta)) + 1
    if 2 * m + 1 > n:
        raise VcsimError(f"the FFT grid ({n} samples) is too small for the pupil; raise pad (>= 2)")
    amp_small = _pupil_amplitude(2 * m + 1, delta, r)
    c = np.arange(-m, m + 1) * delta
    shape = amp_small.shape
    ox, oy = zk.display_to_osa(np.broadcast_to(c[None, :] / r, shape), np.broadcast_to(c[:, None] / r, shape))
    coeffs = np.asarray(zernike_um, dtype=float).ravel()
    w_um = zk.wavefront(coeffs, ox, oy) if coeffs.size else np.zeros(shape)
    field = np.zeros((n, n), dtype=complex)
    k0 = n // 2                                      # pupil and PSF centres (fftshift convention)
    field[k0 - m:k0 + m + 1, k0 - m:k0 + m + 1] = amp_small * np.exp(2j * np.pi * w_um / (lam_mm * 1e3))
    spec = np.fft.fftshift(np.fft.fft2(np.fft.ifftshift(field)))
    inten = np.abs(spec) ** 2
    strehl = float(inten.max() / amp_small.sum() ** 2)
    inten /= inten.sum()
    if n % 2 == 0:                                   # symmetric odd grid centred on theta = 0
        inten = inten[1:, 1:]
    inten = inten[::-1, :]                           # row 0 = +y (top)
    if n_out is not None:
        h, c0 = int(n_out) // 2, inten.shape[0] // 2
        if int(n_out) % 2 == 0 or h > c0:
            raise VcsimError(f"n_out must be odd and at most {inten.shape[0]}, not {n_out}")
        inten = inten[c0 - h:c0 + h + 1, c0 - h:c0 + h + 1]
    return PSF(intensity=inten, step_mm=lam_mm / (n * delta) * dist, distance_mm=dist, kind="fourier",
               strehl=strehl)


def eye_fourier_psf(eye: Eye, *, n_terms: int = 28, **kwargs) -> PSF:
    """:func:`fourier_psf` of an eye's on-axis wavefront (isoplanatic: one PSF for every display point).

    Parameters
    ----------
    eye : Eye
        Its ``zernike_um(n_terms)``, pupil, wavelength and display distance are used.
    n_terms : int, optional
        Zernike terms of the wavefront (the schematic eye's fit; up to 66).
    **kwargs
        Passed to :func:`fourier_psf` (``n_pupil``, ``pad``, ``step_mm``, ``n_out``).

    Returns
    -------
    PSF

    References
    ----------
    Thesis Eq. 3.4.
    """
    return fourier_psf(eye.zernike_um(n_terms), eye.pupil_mm, eye.wavelength_nm, eye.distance_mm, **kwargs)


def blur_radius_mm(eye: Eye, samples: int = 128) -> float:
    """The largest |P - X| of the rays from the display point on the axis (mm on the display).

    Over ``samples`` points of the pupil's rim, as many at half its radius, and its centre (rays
    the model cannot trace are left out): the half-width a PSF grid or kernel must span.
    """
    t = np.linspace(0, 2 * np.pi, int(samples), endpoint=False)
    rim = eye.pupil_radius_mm * np.stack([np.cos(t), np.sin(t)], axis=1)
    pupil = np.concatenate([rim, 0.5 * rim, [[0.0, 0.0]]])
    landed = eye.landing(pupil, np.zeros_like(pupil))
    return float(np.nanmax(np.hypot(landed[:, 0], landed[:, 1])))


def _disk_samples(n: int, radius: float) -> np.ndarray:
    """``n`` points uniformly covering a disk (Vogel / sunflower spiral: equal areas)."""
    i = np.arange(n) + 0.5
    rr = radius * np.sqrt(i / n)
    t = i * math.pi * (3.0 - math.sqrt(5.0))
    return np.stack([rr * np.cos(t), rr * np.sin(t)], axis=-1)


def geometric_psf(eye: Eye, *, display_xy=(0.0, 0.0), step_mm: float, n_out: int = 101,
                  n_rays: int = 200_000) -> PSF:
    """Ray-traced spot diagram of one display point, binned on the display plane.

    Parameters
    ----------
    eye : Eye
        Any model.
    display_xy : tuple of float, optional
        The display point X (mm).
    step_mm : float
        Bin width on the display plane.
    n_out : int, optional
        Odd number of bins per side; the centre bin is X.
    n_rays : int, optional
        Rays uniformly over the entrance pupil (Vogel spiral).

    Returns
    -------
    PSF
        ``samples_mm`` holds the ray offsets ``P - X``; rays outside the grid are counted in the
        normalisation (the intensity sums to the fraction inside the grid) and ``lost`` is the
        fraction that did not reach the image.

    References
    ----------
    Thesis Sec. 8.2 (ray-traced PSFs) and Sec. 3.1.2 (their difference from Eq. 3.4).
    """
    step = check_positive("step_mm", step_mm)
    n_out = int(n_out)
    if n_out < 1 or n_out % 2 == 0:
        raise VcsimError("n_out must be a positive odd number")
    a = _disk_samples(int(n_rays), eye.pupil_radius_mm)
    x = np.broadcast_to(np.asarray(display_xy, dtype=float), a.shape)
    p, valid = eye.landing_valid(a, x)
    off = (p - x)[valid]
    h = n_out // 2
    edges = (np.arange(-h, h + 2) - 0.5) * step
    hist, _, _ = np.histogram2d(off[:, 1], off[:, 0], bins=[edges, edges])
    inten = hist[::-1, :] / a.shape[0]
    return PSF(intensity=inten, step_mm=step, distance_mm=eye.distance_mm, kind="geometric",
               samples_mm=off, lost=float(1.0 - valid.mean()))
