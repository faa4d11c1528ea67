"""Single-layer prefiltering on a conventional display (thesis ch. 4).

A conventional display seen by a defocused eye is blurred by the circle of confusion at the
display (thesis Eqs. 3.9, 4.11): a uniform disk of diameter ``c = a |1 - d_o / d_f|`` on the
display plane (:func:`vcsim.optics.circle_of_confusion_mm`). Prefiltering shows a deconvolved
image ``l`` so that ``k * l`` approximates the target ``i``; because a display cannot emit
negative light, ``l`` is then mapped to [0, 1] by min-max normalisation (Eq. 4.5), which costs
contrast. The methods:

=================== ==========================================================================
``inverse``         inverse filter with a threshold (Eq. 4.2): gain 1 / K where |K| >= delta,
                    capped at 1 / delta near the MTF's zeros
``wiener``          Wiener filter (Eq. 4.4): conj(K) / (|K|^2 + 1 / SNR)
``richardson-lucy`` Richardson-Lucy iterations (Eq. 4.7), non-negative by construction
``gradient-prior``  deconvolution with a gradient prior lambda sum |grad l|^alpha (Eq. 4.8):
                    alpha = 2 in closed form; alpha <= 1 (sparse) by half-quadratic splitting
                    (Krishnan & Fergus 2009), each x-step solved in the Fourier domain
=================== ==========================================================================

``negative_light=True`` skips the normalisation, giving the pattern a display able to emit
negative light would show (its ringing is what normalisation turns into lost contrast).

The image is computed at the light-field resolution (one value per pinhole cell, pitch k p) so
it can be compared cell for cell with light-field prefiltering; any other pitch may be given.

Approximations: geometric optics (no diffraction), a thin-lens eye with a uniform circular pupil,
hence a shift-invariant uniform-disk PSF (no aberrations beyond defocus, no vignetting). The disk
is integrated exactly over each display pixel (:func:`vcsim.optics.disk_rect_area`). The
deconvolutions are circular FFT filters on the target padded by symmetric reflection (twice the
blur radius), then cropped; the perceived image (:func:`perceived`) is the linear convolution of
the displayed image with the disk, black outside the display.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numpy as np
import scipy.fft
import scipy.signal
from scipy.special import j1

from vcsim.config import DisplayConfig
from vcsim.errors import VcsimError
from vcsim.optics import circle_of_confusion_mm, disk_rect_area

METHODS = ("inverse", "wiener", "richardson-lucy", "gradient-prior")
DEFAULTS = {"threshold": 0.05, "snr": 100.0, "iterations": 30, "weight": 2e-3, "alpha": 0.8}
GAIN_FLAG = 100.0  # a prefilter amplifying some frequency more than this is flagged


# ---- the disk PSF and its MTF ------------------------------------------------------------

def blur_diameter_px(cfg: DisplayConfig, pitch_mm: float | None = None) -> float:
    """Circle of confusion at the display (Eqs. 3.9, 4.11) in pixels of ``pitch_mm``.

    ``pitch_mm`` defaults to the light-field (pinhole) pitch k p, the resolution at which the
    thesis compares conventional and light-field displays.
    """
    pitch = cfg.pinhole_pitch_mm if pitch_mm is None else pitch_mm
    if not pitch > 0:
        raise VcsimError(f"pixel pitch must be > 0 (got {pitch})")
    return circle_of_confusion_mm(cfg.eye) / pitch


def jinc_mtf(rho, diameter):
    """Closed-form MTF of a uniform disk of diameter ``diameter`` (Eq. 4.12).

    ``2 J1(pi c rho) / (pi c rho)`` for radial frequency ``rho`` in cycles per unit of ``c``;
    1 at rho = 0, first zero at rho = 1.2197 / c. Signed (negative lobes are phase reversals).
    """
    x = np.pi * np.asarray(diameter, dtype=np.float64) * np.asarray(rho, dtype=np.float64)
    safe = np.where(np.abs(x) < 1e-8, 1.0, x)
    return np.where(np.abs(x) < 1e-8, 1.0 - x * x / 8.0, 2.0 * j1(safe) / safe)


def disk_kernel(diameter_px: float) -> np.ndarray:
    """The disk PSF on the pixel grid: each pixel's exact overlap with the disk, summing to 1.

    Odd-sized, centred; a diameter of 0 is the identity (a single 1).
    """
    if not np.isfinite(diameter_px) or diameter_px < 0:
        raise VcsimError(f"blur diameter must be a finite number >= 0 (got {diameter_px})")
    radius = diameter_px / 2.0
    if radius < 1e-9:
        return np.ones((1, 1))
    half = int(math.ceil(radius + 0.5))
    edges = np.arange(-half, half + 2) - 0.5
    lo, hi = edges[:-1], edges[1:]
    area = disk_rect_area(radius, lo[None, :], hi[None, :], lo[:, None], hi[:, None])
    return area / area.sum()


def otf(kernel: np.ndarray, shape: tuple[int, int]) -> np.ndarray:
    """Optical transfer function of a centred kernel on a periodic grid of ``shape`` (psf2otf)."""
    kh, kw = kernel.shape
    if kh > shape[0] or kw > shape[1]:
        raise VcsimError(f"blur kernel {kw}x{kh} is larger than the image {shape[1]}x{shape[0]}")
    padded = np.zeros(shape)
    padded[:kh, :kw] = kernel
    padded = np.roll(padded, (-(kh // 2), -(kw // 2)), axis=(0, 1))
    return scipy.fft.fft2(padded)


def perceived(image: np.ndarray, diameter_px: float, kernel: np.ndarray | None = None) -> np.ndarray:
    """What the defocused eye sees of a conventional display showing ``image``.

    Linear convolution with the disk PSF of ``diameter_px`` (or with ``kernel``, a PSF sampled on
    the display grid, odd-sized, summing to 1), black outside the display; (h, w) or (h, w, C).
    """
    image = np.asarray(image, dtype=np.float64)
    kernel = disk_kernel(diameter_px) if kernel is None else np.asarray(kernel, dtype=np.float64)
    if image.ndim == 3:
        kernel = kernel[:, :, None]
    out = scipy.signal.fftconvolve(image, kernel, mode="same", axes=(0, 1))
    return np.maximum(out, 0.0) if image.min() >= 0 else out   # FFT round-off below 0


# ---- the filters ---------------------------------------------------------------------------

@dataclass
class SingleLayerResult:
    """A conventional-display image and what the defocused eye sees of it.

    ``pattern``: the image to show on the conventional display (light-field resolution unless
    another pitch was asked for); ``perceived``: its image through the defocused eye;
    ``target``: what was aimed at; ``gain``: the largest amplification of any frequency (linear
    filters; NaN for Richardson-Lucy); ``flags``: regimes worth knowing about.
    """

    pattern: np.ndarray
    perceived: np.ndarray
    target: np.ndarray
    method: str
    diameter_px: float
    normalized: bool
    gain: float
    seconds: float
    flags: list[str] = field(default_factory=list)


def _fft(a):
    return scipy.fft.fft2(a, axes=(0, 1))


def _ifft(a):
    return scipy.fft.ifft2(a, axes=(0, 1)).real


def _gradient_otfs(shape):
    """OTFs of the forward differences along x (columns) and y (rows), periodic."""
    fy = np.fft.fftfreq(shape[0])[:, None]
    fx = np.fft.fftfreq(shape[1])[None, :]
    return 1.0 - np.exp(-2j * np.pi * fx), 1.0 - np.exp(-2j * np.pi * fy)


def _expand(a, ndim):
    return a[:, :, None] if ndim == 3 else a


def _inverse(I, K, threshold):
    """Eq. 4.2: 1 / K, with |K| floored at the threshold (keeping K's phase)."""
    if not threshold > 0:
        raise VcsimError(f"inverse-filter threshold must be > 0 (got {threshold})")
    mag = np.abs(K)
    phase = np.where(mag > 0, K / np.where(mag > 0, mag, 1.0), 1.0)
    gain = 1.0 / (phase * np.maximum(mag, threshold))
    return gain, I * _expand(gain, I.ndim)


def _wiener(I, K, snr):
    """Eq. 4.4: conj(K) / (|K|^2 + 1 / SNR)."""
    if not (np.isfinite(snr) and snr > 0):
        raise VcsimError(f"Wiener SNR must be a finite number > 0 (got {snr})")
    gain = np.conj(K) / (np.abs(K) ** 2 + 1.0 / snr)
    return gain, I * _expand(gain, I.ndim)


def _richardson_lucy(target, K, iterations):
    """Eq. 4.7: l <- l . (k~ * (i / (k * l))), from a flat start; non-negative throughout."""
    if iterations < 1:
        raise VcsimError(f"Richardson-Lucy needs >= 1 iteration (got {iterations})")
    Kx = _expand(K, target.ndim)
    x = np.full_like(target, max(float(target.mean()), 1e-6))
    eps = 1e-12
    for _ in range(int(iterations)):
        blurred = np.maximum(_ifft(_fft(x) * Kx), eps)
        x = np.maximum(x * _ifft(_fft(target / blurred) * np.conj(Kx)), 0.0)
    return x


def _gradient_prior(I, K, weight, alpha, iterations):
    """Eq. 4.8: min ||k * l - i||^2 + weight sum |grad l|^alpha (per gradient component).

    alpha = 2: closed form. alpha <= 1: half-quadratic splitting with w ~ grad l, the penalty
    beta doubling from ``weight`` each outer iteration; the w-step is soft thresholding
    (alpha = 1) or its generalised p-shrinkage (alpha < 1, Chartrand 2009, an approximation of
    the exact scalar minimiser); the l-step is diagonal in the Fourier domain.
    """
    if not (np.isfinite(weight) and weight > 0):
        raise VcsimError(f"gradient-prior weight must be a finite number > 0 (got {weight})")
    if not (0 < alpha <= 2):
        raise VcsimError(f"gradient-prior exponent alpha must be in (0, 2] (got {alpha})")
    Dx, Dy = _gradient_otfs(K.shape)
    nd = I.ndim
    Kx, Dxx, Dyy = _expand(K, nd), _expand(Dx, nd), _expand(Dy, nd)
    grad2 = np.abs(Dxx) ** 2 + np.abs(Dyy) ** 2
    if alpha == 2:
        return _ifft(np.conj(Kx) * I / (np.abs(Kx) ** 2 + weight * grad2))
    KtI = np.conj(Kx) * I
    x = _ifft(KtI / (np.abs(Kx) ** 2 + weight * grad2))       # smooth start
    beta = weight
    def shrink(v, tau):
        mag = np.abs(v)
        cut = tau if alpha == 1 else tau ** (2 - alpha) * np.maximum(mag, 1e-12) ** (alpha - 1)
        return np.sign(v) * np.maximum(mag - cut, 0.0)

    for _ in range(max(int(iterations), 1)):
        X = _fft(x)
        vx, vy = _ifft(Dxx * X), _ifft(Dyy * X)
        tau = weight / (2.0 * beta)
        wx, wy = shrink(vx, tau), shrink(vy, tau)
        num = KtI + beta * (np.conj(Dxx) * _fft(wx) + np.conj(Dyy) * _fft(wy))
        x = _ifft(num / (np.abs(Kx) ** 2 + beta * grad2))
        beta *= 2.0
    return x


def normalize(pattern: np.ndarray) -> tuple[np.ndarray, bool]:
    """Eq. 4.5: (l - min l) / (max l - min l) over the whole image (all channels together).

    Returns ``(image, ok)``; a (numerically) constant image cannot be stretched and is clipped
    to [0, 1] instead (``ok`` False).
    """
    lo, hi = float(pattern.min()), float(pattern.max())
    if hi - lo <= 1e-12 * max(1.0, abs(hi), abs(lo)):
        return np.clip(pattern, 0.0, 1.0), False
    return (pattern - lo) / (hi - lo), True


def prefilter(target: np.ndarray, diameter_px: float, method: str = "wiener", *,
              negative_light: bool = False, threshold: float = DEFAULTS["threshold"],
              snr: float = DEFAULTS["snr"], iterations: int = DEFAULTS["iterations"],
              weight: float = DEFAULTS["weight"], alpha: float = DEFAULTS["alpha"],
              kernel: np.ndarray | None = None) -> SingleLayerResult:
    """Single-layer prefilter of ``target`` for a disk blur of ``diameter_px`` pixels (or for ``kernel``).

    Parameters
    ----------
    target : (h, w) or (h, w, C) linear radiance in [0, 1].
    diameter_px : circle of confusion in pixels of the display grid (:func:`blur_diameter_px`).
    method : one of :data:`METHODS`.
    negative_light : skip the min-max normalisation of Eq. 4.5 (a display that could emit
        negative light); the pattern is then outside [0, 1].
    threshold : inverse filter's floor on |K| (Eq. 4.2), > 0.
    snr : Wiener signal-to-noise ratio (Eq. 4.4), finite > 0.
    iterations : Richardson-Lucy iterations (Eq. 4.7), or half-quadratic outer iterations for
        the sparse gradient prior.
    weight, alpha : gradient-prior weight lambda and exponent (Eq. 4.8; alpha = 2 smooth,
        alpha <= 1 sparse).
    kernel : an aberrated eye's PSF sampled on the display grid (odd-sized, summing to 1), in place
        of the disk (e.g. :func:`vcsim.eyes.geometric_psf` at the display's pixel pitch).

    Returns
    -------
    SingleLayerResult
        With every value finite; normalised patterns lie in [0, 1].
    """
    start = time.perf_counter()
    if method not in METHODS:
        raise VcsimError(f"unknown single-layer method {method!r} (known: {', '.join(METHODS)})")
    target = np.asarray(target, dtype=np.float64)
    if target.ndim not in (2, 3) or not np.all(np.isfinite(target)):
        raise VcsimError("target must be a finite (h, w) or (h, w, C) image")
    disk = kernel is None                      # the defocus disk, not an aberrated eye's PSF
    kernel = disk_kernel(diameter_px) if disk else np.asarray(kernel, dtype=np.float64)
    pad = 2 * (kernel.shape[0] // 2) + 2
    h, w = target.shape[:2]
    widths = ((pad, pad), (pad, pad)) + (((0, 0),) if target.ndim == 3 else ())
    padded = np.pad(target, widths, mode="symmetric")
    shape = tuple(scipy.fft.next_fast_len(n) for n in padded.shape[:2])
    extra = ((0, shape[0] - padded.shape[0]), (0, shape[1] - padded.shape[1]))
    padded = np.pad(padded, extra + (((0, 0),) if target.ndim == 3 else ()), mode="symmetric")
    K = otf(kernel, shape)
    raw, gain = _filtered(padded, K, method, threshold=threshold, snr=snr, iterations=iterations, weight=weight,
                          alpha=alpha)
    raw = raw[pad:pad + h, pad:pad + w]
    flags = []
    if not np.all(np.isfinite(raw)):
        flags.append(f"{method}: non-finite values replaced by 0 (overflow)")
        raw = np.nan_to_num(raw, nan=0.0, posinf=0.0, neginf=0.0)
    pattern = _displayable(raw, target, method, negative_light, flags)
    if np.isfinite(gain) and gain > GAIN_FLAG:
        near_zero = float(np.mean(np.abs(K) < 1.0 / GAIN_FLAG))
        flags.append(f"ill-conditioned: {method} gain up to {gain:.3g}x at MTF zeros "
                     f"({100 * near_zero:.1f}% of frequencies have |MTF| < {1 / GAIN_FLAG:g})")
    if method == "richardson-lucy" and iterations > 200:
        flags.append(f"richardson-lucy: {iterations} iterations amplify ringing (pattern range "
                     f"{float(raw.max() - raw.min()):.3g})")
    if disk and diameter_px < 1.0 - 1e-6:
        flags.append(f"blur {diameter_px:.2f} px is below one pixel: little to correct")
    seen = perceived(pattern, diameter_px, kernel)
    return SingleLayerResult(pattern, seen, target, method, float(diameter_px), not negative_light,
                             gain, time.perf_counter() - start, flags)


def _filtered(padded: np.ndarray, K: np.ndarray, method: str, *, threshold: float, snr: float, iterations: int,
              weight: float, alpha: float) -> tuple[np.ndarray, float]:
    """The unnormalised prefiltered (padded) image by ``method``, and the filter's largest gain
    (NaN for the iterative methods)."""
    gain = float("nan")
    with np.errstate(over="ignore", invalid="ignore"):
        if method == "richardson-lucy":
            return _richardson_lucy(padded, K, iterations), gain
        I = _fft(padded)
        if method == "gradient-prior":
            return _gradient_prior(I, K, weight, alpha, iterations), gain
        G, X = _inverse(I, K, threshold) if method == "inverse" else _wiener(I, K, snr)
        return _ifft(X), float(np.abs(G).max())


def _displayable(raw: np.ndarray, target: np.ndarray, method: str, negative_light: bool, flags: list) -> np.ndarray:
    """The pattern as shown: min-max normalised into [0, 1] (Eq. 4.5), or with ``negative_light``
    as it is; the flags say when that fails or costs the contrast."""
    lo, hi = float(raw.min()), float(raw.max())
    if negative_light:
        if lo < 0 or hi > 1:
            flags.append(f"negative light: pattern spans [{lo:.3g}, {hi:.3g}], not displayable")
        return raw
    pattern, ok = normalize(raw)
    if not ok:
        flags.append(f"{method}: pattern is constant, min-max normalisation impossible (clipped)")
    elif hi - lo > 4.0 * max(float(target.max() - target.min()), 1e-12):
        flags.append(f"low contrast: normalisation compresses a pattern range of {hi - lo:.3g} to 1 (Eq. 4.5)")
    return pattern


def solve_conventional(cfg: DisplayConfig, target: np.ndarray, method: str = "wiener", *,
                       pitch_mm: float | None = None, **options) -> SingleLayerResult:
    """:func:`prefilter` for the conventional display and eye of ``cfg``.

    The blur is the circle of confusion of ``cfg.eye`` in pixels of ``pitch_mm`` (default: the
    light-field pitch, so ``target`` is at the light-field resolution).
    """
    return prefilter(target, blur_diameter_px(cfg, pitch_mm), method, **options)
