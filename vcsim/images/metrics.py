"""Image-quality figures: Michelson contrast (the seed's), RMS contrast, PSNR, SSIM (scikit-image),
FLIP; and the per-cell Z-test of a render against an expectation (:func:`cell_z_test`).

All take linear-radiance images in [0, 1], shape (h, w) or (h, w, C), and an optional boolean
(h, w) ``mask`` of the cells to judge (by default all).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from skimage.metrics import structural_similarity

from vcsim.errors import VcsimError


def _pair(image, reference, mask):
    image = np.asarray(image, dtype=np.float64)
    reference = np.asarray(reference, dtype=np.float64)
    if image.shape != reference.shape:
        raise VcsimError(f"image and reference differ in shape: {image.shape} vs {reference.shape}")
    if mask is None:
        mask = np.ones(image.shape[:2], dtype=bool)
    return image, reference, mask


def michelson_contrast(image, mask=None) -> float:
    """(I_max - I_min) / (I_max + I_min) over the masked cells (thesis ch. 7's contrast)."""
    image, _, mask = _pair(image, image, mask)
    values = image[mask]
    hi, lo = float(values.max()), float(values.min())
    return 0.0 if hi + lo <= 0 else (hi - lo) / (hi + lo)


def rms_contrast(image, mask=None) -> float:
    """RMS contrast: the standard deviation of the luminance over its mean, over the masked cells.

    Unlike the Michelson contrast, which two extreme cells decide (and which is therefore close
    to 1 for any photograph holding one near-black and one near-white cell), it weighs every
    cell, so it falls as blur flattens an image and rises as prefiltering restores it.

    Parameters
    ----------
    image : array_like, shape (h, w) or (h, w, C)
        Linear radiance. An RGB image is judged by its mean over channels.
    mask : array_like of bool, shape (h, w), optional
        The cells to judge (default: all).

    Returns
    -------
    float
        ``std(I) / mean(I)`` (population standard deviation, ``ddof = 0``) over the masked cells;
        0 for an image whose masked mean is not positive.

    Notes
    -----
    A sinusoidal grating ``I = m (1 + A sin(2 pi f x))`` sampled over whole periods has RMS
    contrast ``A / sqrt(2)`` and Michelson contrast ``A``.

    Examples
    --------
    >>> x = np.arange(64) / 64
    >>> round(rms_contrast(0.5 * (1 + 0.4 * np.sin(2 * np.pi * 4 * x))[None, :]), 6)
    0.282843
    """
    image, _, mask = _pair(image, image, mask)
    values = image[mask]
    if values.ndim == 2:
        values = values.mean(axis=1)
    mean = float(values.mean())
    return 0.0 if mean <= 0 else float(values.std()) / mean


OCTAVE_EDGES = tuple(0.5 / 2.0 ** k for k in range(5, -1, -1))   # 1/64 ... 1/2 cycles per cell


def band_contrast(image, mask=None, edges=OCTAVE_EDGES) -> np.ndarray:
    """RMS contrast per band of spatial frequency: how much of the image's contrast each band holds.

    The image over the masked cells' bounding box (its mean over channels, if RGB) is weighted by
    a 2-D Hann window, its windowed mean ``mu`` removed, and its power spectrum split into radial
    frequency bands ``[edges[i], edges[i + 1])``; a band's contrast is the square root of its
    power (normalised by the window's energy) over ``mu``. The bands partition the RMS contrast:
    ``sum(band_contrast(I, edges=all) ** 2)`` is the squared windowed :func:`rms_contrast`.

    Parameters
    ----------
    image : array_like, shape (h, w) or (h, w, C)
        Linear radiance.
    mask : array_like of bool, shape (h, w), optional
        The cells to judge (default: all); their bounding box is analysed.
    edges : sequence of float, optional
        Increasing band edges in cycles per cell (per sample); the sampling limit is 0.5. The
        default is five octaves, 1/64 to 1/2.

    Returns
    -------
    numpy.ndarray, shape (len(edges) - 1,)
        The contrast of each band (0 where the windowed mean is not positive).

    Notes
    -----
    A sinusoidal grating ``I = m (1 + A sin(2 pi f x))`` has contrast ``A / sqrt(2)`` (its RMS
    contrast) in the band holding ``f`` and about 0 in the others. A blur's transfer function
    at a band is the ratio of the blurred image's band contrast to the sharp one's: unlike the
    Michelson contrast, this separates a display that keeps fine detail from one that does not.

    Examples
    --------
    >>> x = np.arange(256)
    >>> grating = 0.5 * (1 + 0.4 * np.sin(2 * np.pi * 0.1 * x)) * np.ones((128, 1))
    >>> np.round(band_contrast(grating), 3)
    array([0.   , 0.   , 0.283, 0.   , 0.   ])
    """
    image, _, mask = _pair(image, image, mask)
    edges = np.asarray(edges, dtype=np.float64)
    if edges.ndim != 1 or len(edges) < 2 or np.any(np.diff(edges) <= 0) or edges[0] < 0:
        raise VcsimError(f"band edges must increase from >= 0 (got {edges.tolist()})")
    rows, cols = np.flatnonzero(mask.any(axis=1)), np.flatnonzero(mask.any(axis=0))
    box = image[rows[0]:rows[-1] + 1, cols[0]:cols[-1] + 1]
    if box.ndim == 3:
        box = box.mean(axis=2)
    h, w = box.shape
    window = np.outer(np.hanning(h + 2)[1:-1], np.hanning(w + 2)[1:-1])
    mean = float((window * box).sum() / window.sum())
    if mean <= 0:
        return np.zeros(len(edges) - 1)
    power = np.abs(np.fft.fft2(window * (box - mean))) ** 2 / (box.size * float((window ** 2).sum()))
    radius = np.hypot(*np.meshgrid(np.fft.fftfreq(h), np.fft.fftfreq(w), indexing="ij"))
    band = np.digitize(radius, edges) - 1                       # -1 below the first edge
    inside = (band >= 0) & (band < len(edges) - 1)
    sums = np.bincount(band[inside], weights=power[inside], minlength=len(edges) - 1)
    return np.sqrt(sums) / mean


def db_of_mse(mse: float, peak: float = 1.0) -> float:
    """A mean squared error as a PSNR in dB: 10 log10(peak^2 / MSE) (+inf for MSE 0)."""
    return float("inf") if mse <= 0 else float(10.0 * np.log10(peak * peak / mse))


def psnr_db(image, reference, mask=None, peak: float = 1.0) -> float:
    """Peak signal-to-noise ratio in dB, 10 log10(peak^2 / MSE) over the masked cells."""
    image, reference, mask = _pair(image, reference, mask)
    return db_of_mse(float(np.mean((image[mask] - reference[mask]) ** 2)), peak)


def ssim(image, reference, mask=None) -> float:
    """Mean structural similarity (scikit-image, data range 1) over the masked cells' bounding box."""
    image, reference, mask = _pair(image, reference, mask)
    rows, cols = np.flatnonzero(mask.any(axis=1)), np.flatnonzero(mask.any(axis=0))
    box = (slice(rows[0], rows[-1] + 1), slice(cols[0], cols[-1] + 1))
    a, b = image[box], reference[box]
    size = min(7, *(n if n % 2 else n - 1 for n in a.shape[:2]))
    return float(structural_similarity(a, b, data_range=1.0, win_size=max(size, 3),
                                       channel_axis=2 if a.ndim == 3 else None))


def report(image, reference, mask=None) -> dict[str, float]:
    """The three figures as a dict: ``contrast``, ``psnr_db``, ``ssim``."""
    return {"contrast": michelson_contrast(image, mask), "psnr_db": psnr_db(image, reference, mask),
            "ssim": ssim(image, reference, mask)}


def flip_score(image, reference, mask=None, ppd: float = 67.0) -> float:
    """Perceptual score 1 - mean FLIP error (NVIDIA FLIP, ``flip-evaluator``); higher is better.

    Stands in for the thesis' HDR-VDP2. FLIP (Andersson et al. 2020) compares an image with a
    reference as a viewer flipping between them would, at ``ppd`` pixels per degree of visual
    angle (FLIP's default 67; :func:`pixels_per_degree` gives a display's own). Both images are
    linear radiance in [0, 1], sRGB-encoded and compared in FLIP's LDR mode (grey images as
    equal RGB channels), over the masked cells' bounding box. 1 means identical; 0 means
    maximally different everywhere. The per-cell map is :func:`flip_error_map`.
    """
    return 1.0 - float(np.nanmean(flip_error_map(image, reference, mask, ppd)))


def flip_error_map(image, reference, mask=None, ppd: float = 67.0) -> np.ndarray:
    """Per-cell FLIP error in [0, 1] (0: no visible difference) of ``image`` against ``reference``.

    Computed as :func:`flip_score` computes it (LDR, sRGB-encoded, over the masked cells'
    bounding box, at ``ppd`` pixels per degree); cells outside the bounding box are NaN. The
    map's mean over the box is FLIP's mean error, 1 - :func:`flip_score`.
    """
    import flip_evaluator

    image, reference, mask = _pair(image, reference, mask)
    if not (np.all(np.isfinite(image)) and np.all(np.isfinite(reference))):
        raise VcsimError("flip_score: images must be finite")
    if not (np.isfinite(ppd) and ppd > 0):
        raise VcsimError(f"flip_score: pixels per degree must be > 0 (got {ppd})")
    from vcsim.images.io import linear_to_srgb
    rows, cols = np.flatnonzero(mask.any(axis=1)), np.flatnonzero(mask.any(axis=0))
    box = (slice(rows[0], rows[-1] + 1), slice(cols[0], cols[-1] + 1))

    def rgb(a):
        a = linear_to_srgb(a[box])
        a = np.repeat(a[..., None], 3, axis=2) if a.ndim == 2 else a
        return np.ascontiguousarray(a, dtype=np.float32)

    error, _, _ = flip_evaluator.evaluate(rgb(reference), rgb(image), "LDR", inputsRGB=True,
                                          applyMagma=False, computeMeanError=False,
                                          parameters={"ppd": float(ppd)})
    out = np.full(image.shape[:2], np.nan)
    out[box] = np.asarray(error, dtype=np.float64).reshape(out[box].shape)
    return out


def pixels_per_degree(pitch_mm: float, distance_mm: float) -> float:
    """Pixels of pitch ``pitch_mm`` per degree of visual angle seen from ``distance_mm``."""
    return distance_mm * np.pi / 180.0 / pitch_mm


# ---- per-cell Z-test ----------------------------------------------------------------------

ALPHA = 0.01
MAX_FAILING_FRACTION = 0.002
GLOBAL_Z = 4.0


@dataclass
class ZTest:
    """Outcome of :func:`cell_z_test`."""

    passed: bool
    failing_fraction: float     # share of the tested cells with p < level
    global_z: float             # the mean difference in standard errors (see cell_z_test)
    p_values: np.ndarray        # per cell, shape of the image (NaN outside the mask)
    z: np.ndarray               # per cell, shape of the image (NaN outside the mask)
    level: float                # the Sidak-corrected per-cell level alpha_s
    z_threshold: float          # |z| beyond which a cell fails (p < alpha_s)
    cells: int                  # cells tested
    dof: int | None             # Student-t degrees of freedom of z; None: standard normal
    untested: int = 0           # masked cells left out: zero variance, yet not equal (see cell_z_test)

    def summary(self) -> dict:
        return {"passed": self.passed, "failing_fraction": self.failing_fraction, "global_z": self.global_z,
                "cells": self.cells}


def channel_mask(mask, shape) -> np.ndarray:
    """An (h, w) cell mask broadcast to an image of ``shape``: (h, w) or, for colour, (h, w, 3)."""
    mask = np.asarray(mask, dtype=bool)
    return np.broadcast_to(mask.reshape(mask.shape + (1,) * (len(shape) - mask.ndim)), shape)


def worst_channel(z: np.ndarray) -> np.ndarray:
    """An (h, w) map of a per-channel map: each cell's channel of largest |value| (NaN-aware), so a
    colour z map is drawn and circled like a grey one."""
    if z.ndim == 2:
        return z
    filled = np.where(np.isnan(z), 0.0, np.abs(z))
    pick = np.take_along_axis(z, filled.argmax(axis=2)[..., None], axis=2)[..., 0]
    return np.where(np.all(np.isnan(z), axis=2), np.nan, pick)


def cell_z_test(test, expected, variance, mask=None, *, dof: int | None = None, alpha: float = ALPHA,
                max_failing_fraction: float = MAX_FAILING_FRACTION, global_z: float = GLOBAL_Z,
                exact_tolerance: float | None = None) -> ZTest:
    """Per-cell Z-test of ``test`` against ``expected`` given the variance of ``test - expected``.

    ``z = (test - expected) / sqrt(variance)`` and ``p = 2 (1 - Phi(|z|))`` per masked cell (with
    ``dof``: the Student-t distribution of that many degrees of freedom instead of Phi, for a
    variance estimated from ``dof + 1`` independent passes). With m cells the Sidak-corrected
    level is ``alpha_s = 1 - (1 - alpha)^(1/m)``. It passes when at most
    ``max_failing_fraction`` of the cells have p < alpha_s (local errors) and the mean z stays
    within ``global_z`` standard errors, ``|mean z| sqrt(m) <= global_z`` (global errors no
    single cell shows). With ``dof`` -- a variance estimated from the same passes as ``test`` --
    the global statistic is instead the z of the summed difference, ``sum(test - expected) /
    sqrt(sum(variance))``: a cell's mean and its estimated variance are correlated (a pass that
    caught a bright ray raises both), which biases the mean of the per-cell ratios, not the sum.

    A cell of zero variance is refused, unless ``exact_tolerance`` is given (a variance up to its
    square then counts as zero: the round-off of passes that all saw the same): then it has z = 0
    when ``|test - expected| <= exact_tolerance`` (e.g. a black cell that every ray saw black),
    and otherwise it is left out of the per-cell test (``untested``; its z is NaN): a variance
    estimated as 0 from a few passes that all missed a faint light says nothing about the
    cell's noise. Its difference still counts in the global statistic.

    Used by :mod:`vcsim.validate.regress` (against references) and :mod:`vcsim.validate` (renders against
    the analytic predictions).
    """
    from scipy.stats import norm
    from scipy.stats import t as student_t

    test = np.asarray(test, dtype=np.float64)
    expected = np.asarray(expected, dtype=np.float64)
    variance = np.asarray(variance, dtype=np.float64)
    if not test.shape == expected.shape == variance.shape:
        raise VcsimError(f"Z-test: shapes differ: {test.shape}, {expected.shape}, {variance.shape}")
    mask = np.ones(test.shape, dtype=bool) if mask is None else channel_mask(mask, test.shape)
    if not mask.any():
        raise VcsimError("Z-test: no cells to test")
    if not np.all(np.isfinite(variance[mask])) or np.any(variance[mask] < 0) or (
            exact_tolerance is None and np.any(variance[mask] <= 0)):
        raise VcsimError("Z-test: the variance has non-positive or non-finite cells")
    diff = test[mask] - expected[mask]
    var = variance[mask]
    zero = var <= (exact_tolerance or 0.0) ** 2          # round-off of equal passes counts as zero
    untested = zero & (np.abs(diff) > (exact_tolerance or 0.0))
    z = np.full(test.shape, np.nan)
    z[mask] = np.where(zero, np.where(untested, np.nan, 0.0), diff / np.sqrt(np.where(zero, 1.0, var)))
    tested = mask.copy()
    tested[mask] = ~untested
    if not tested.any():
        raise VcsimError("Z-test: no cell has a variance estimate")
    distribution = norm if dof is None else student_t(dof)
    p = np.full(test.shape, np.nan)
    p[tested] = 2.0 * distribution.sf(np.abs(z[tested]))
    m = int(tested.sum())
    level = 1.0 - (1.0 - alpha) ** (1.0 / m)
    threshold = float(distribution.isf(level / 2))
    failing = float(np.mean(p[tested] < level))
    if dof is None:
        mean_z = float(z[tested].mean() * math.sqrt(m))
    else:
        total = float(var.sum())
        mean_z = (float(diff.sum()) / math.sqrt(total) if total > 0 else
                  0.0 if not untested.any() else math.copysign(math.inf, float(diff.sum())))
    return ZTest(failing <= max_failing_fraction and abs(mean_z) <= global_z, failing, mean_z, p, z, level,
                 threshold, m, dof, int(untested.sum()))


def noise_floor_psnr_db(variance, mask) -> float:
    """PSNR an exact model would reach against a render with this per-cell variance."""
    return db_of_mse(float(np.mean(np.asarray(variance)[mask])))


CENTRE_FRACTION = 0.25      # the centre: cells within this fraction of the half-size of the display
EDGE_FRACTION = 0.75        # the edges: judged cells beyond this fraction of it
RINGS = 6                   # eccentricity rings across the judged cells


def _agreement(rendered, predicted, variance, cells) -> dict:
    return ({"cells": int(cells.sum()), "agreement_psnr_db": psnr_db(rendered, predicted, cells),
             "noise_floor_psnr_db": noise_floor_psnr_db(variance, cells)} if cells.any() else {"cells": 0})


def field_agreement(rendered: np.ndarray, predicted: np.ndarray, variance: np.ndarray, mask: np.ndarray,
                    eccentricity_deg: np.ndarray | None = None) -> dict:
    """Agreement (PSNR, dB) and noise floor across the field: at the display's centre, at its edges
    and, given each cell's eccentricity (its angle from the eye's line of sight), per ring.

    A reduced (isoplanatic) eye model ignores how the eye's aberrations change across the field:
    its error against an exact-eye render grows away from the axis; a traced one should agree
    alike everywhere. Centre: judged cells whose larger normalised coordinate
    max(|x| / (w/2), |y| / (h/2)) is below :data:`CENTRE_FRACTION`; edges: above
    :data:`EDGE_FRACTION`; rings: :data:`RINGS` of equal width from 0 to the largest eccentricity
    of a judged cell.
    """
    h, w = mask.shape
    y, x = np.mgrid[0:h, 0:w]
    radius = np.maximum(np.abs(x + 0.5 - w / 2) / (w / 2), np.abs(y + 0.5 - h / 2) / (h / 2))
    regions = (("centre", mask & (radius < CENTRE_FRACTION)), ("edges", mask & (radius > EDGE_FRACTION)))
    out = {region: _agreement(rendered, predicted, variance, cells) for region, cells in regions}
    if eccentricity_deg is not None and mask.any():
        edges = np.linspace(0.0, float(eccentricity_deg[mask].max()) * (1 + 1e-9), RINGS + 1)
        out["rings"] = [{"from_deg": float(lo), "to_deg": float(hi),
                         **_agreement(rendered, predicted, variance,
                                      mask & (eccentricity_deg >= lo) & (eccentricity_deg < hi))}
                        for lo, hi in zip(edges[:-1], edges[1:])]
    return out
