"""Single-layer prefiltering on a conventional display (thesis ch. 4): physics and failure modes."""

import numpy as np
import pytest

from vcsim.config import load_config
from vcsim.errors import VcsimError
from vcsim.images.metrics import michelson_contrast
from vcsim.images.targets import make_target
from vcsim.optics import JINC_FIRST_ZERO, circle_of_confusion_mm
from vcsim.solvers.singlelayer import METHODS, blur_diameter_px, disk_kernel, jinc_mtf, otf, perceived, prefilter


def interior(shape, margin):
    mask = np.zeros(shape, dtype=bool)
    mask[margin:shape[0] - margin, margin:shape[1] - margin] = True
    return mask


def test_blur_is_the_circle_of_confusion_in_lightfield_pixels():
    cfg = load_config("ipod-touch4")
    assert blur_diameter_px(cfg) == pytest.approx(circle_of_confusion_mm(cfg.eye) / 0.39)
    assert blur_diameter_px(cfg) == pytest.approx(6.84, abs=0.01)          # the README's table
    assert blur_diameter_px(cfg, cfg.panel.pitch_mm) == pytest.approx(34.19, abs=0.01)


def test_disk_kernel_is_the_exact_pixel_integrated_disk():
    c = 6.84
    k = disk_kernel(c)
    assert k.sum() == pytest.approx(1.0, abs=1e-12)
    # pixels wholly inside the disk carry area 1 / (pi r^2); the corners, wholly outside, nothing
    r = c / 2
    assert k[k.shape[0] // 2, k.shape[1] // 2] == pytest.approx(1 / (np.pi * r * r), rel=1e-9)
    assert k[0, 0] == 0.0
    np.testing.assert_allclose(k, k.T, atol=1e-15)
    assert disk_kernel(0.0).shape == (1, 1)


@pytest.mark.parametrize("c", [6.84, 12.0])
def test_mtf_of_the_disk_psf_matches_the_jinc_closed_form(c):
    n = 256
    K = otf(disk_kernel(c), (n, n))
    assert np.abs(K.imag).max() < 1e-12                                    # symmetric PSF: real OTF
    rho = np.arange(n // 2 + 1) / n
    sampled = K.real[0, : n // 2 + 1]
    # pixel integration multiplies the jinc by the pixel's sinc (Eq. 4.12 x box); aliasing is small
    closed = jinc_mtf(rho, c) * np.sinc(rho)
    low = rho <= 0.25
    assert np.abs(sampled[low] - closed[low]).max() < 0.025
    # the first zero sits at 1.2197 / c
    crossing = np.flatnonzero(np.diff(np.sign(sampled)) != 0)[0]
    zero = rho[crossing] - sampled[crossing] * (rho[crossing + 1] - rho[crossing]) / (
        sampled[crossing + 1] - sampled[crossing])
    assert zero == pytest.approx(JINC_FIRST_ZERO / c, rel=0.02)
    assert abs(jinc_mtf(JINC_FIRST_ZERO / c, c)) < 1e-9


def test_negative_light_inverse_filter_reproduces_the_target_exactly():
    # a 1.5 px blur has no MTF zero below Nyquist (first at 0.81 cycles/px): exact inversion
    target = make_target("camera", 48, 40)
    r = prefilter(target, 1.5, "inverse", threshold=1e-3, negative_light=True)
    mask = interior(target.shape, 3)
    np.testing.assert_allclose(r.perceived[mask], target[mask], atol=1e-9)
    assert r.pattern.min() < 0 or r.pattern.max() > 1                      # it needs negative light ...
    assert any("negative light" in f for f in r.flags)
    # ... and the displayable version is the same image, affinely compressed (Eq. 4.5)
    n = prefilter(target, 1.5, "inverse", threshold=1e-3)
    lo, hi = r.pattern.min(), r.pattern.max()
    np.testing.assert_allclose(n.perceived[mask], (target[mask] - lo) / (hi - lo), atol=1e-9)
    assert michelson_contrast(n.perceived, mask) < michelson_contrast(target, mask)


@pytest.mark.parametrize("method", METHODS)
def test_every_method_returns_a_displayable_image(method):
    target = make_target("siemens", 40, 32)
    r = prefilter(target, 5.0, method)
    assert r.pattern.shape == target.shape and np.all(np.isfinite(r.pattern))
    assert r.pattern.min() == pytest.approx(0.0, abs=1e-12) and r.pattern.max() == pytest.approx(1.0)
    assert np.all(np.isfinite(r.perceived))


def test_colour_channels_are_filtered_independently():
    rgb = make_target("astronaut", 32, 24)
    r = prefilter(rgb, 4.0, "wiener", negative_light=True)
    g = prefilter(rgb[..., 1], 4.0, "wiener", negative_light=True)
    np.testing.assert_allclose(r.pattern[..., 1], g.pattern, atol=1e-12)


def test_stability_regimes_stay_finite_in_range_and_are_flagged():
    target = make_target("camera", 48, 40)
    c = 6.84                                                              # 3 jinc zeros below Nyquist
    cases = {
        "inverse at MTF zeros": prefilter(target, c, "inverse", threshold=1e-12),
        "wiener, SNR 1e12": prefilter(target, c, "wiener", snr=1e12),
        "wiener, SNR 1e-12": prefilter(target, c, "wiener", snr=1e-12),
        "richardson-lucy, 1000 iterations": prefilter(target, c, "richardson-lucy", iterations=1000),
        "sparse gradient prior, tiny weight": prefilter(target, c, "gradient-prior", weight=1e-9),
    }
    for name, r in cases.items():
        assert np.all(np.isfinite(r.pattern)) and np.all(np.isfinite(r.perceived)), name
        assert r.pattern.min() >= 0.0 and r.pattern.max() <= 1.0, name
        assert r.flags, f"{name}: the regime is not flagged"
    assert any("ill-conditioned" in f for f in cases["inverse at MTF zeros"].flags)
    assert cases["inverse at MTF zeros"].gain > 1e3
    assert any("ill-conditioned" in f for f in cases["wiener, SNR 1e12"].flags)
    assert any("normalisation impossible" in f for f in cases["wiener, SNR 1e-12"].flags)
    assert any("iterations" in f for f in cases["richardson-lucy, 1000 iterations"].flags)
    # a sane Wiener filter is not called ill-conditioned
    assert not any("ill-conditioned" in f for f in prefilter(target, c, "wiener", snr=100).flags)


def test_bad_parameters_are_one_line_errors():
    target = np.zeros((16, 16))
    for kwargs in ({"method": "inverse", "threshold": 0}, {"method": "wiener", "snr": 0},
                   {"method": "wiener", "snr": np.inf}, {"method": "richardson-lucy", "iterations": 0},
                   {"method": "gradient-prior", "weight": -1}, {"method": "deblur"}):
        with pytest.raises(VcsimError):
            prefilter(target, 3.0, **kwargs)
    with pytest.raises(VcsimError):
        disk_kernel(-1.0)


@pytest.mark.parametrize("method", ["inverse", "wiener"])
def test_single_layer_contrast_falls_as_blur_grows(method):
    target = make_target("camera", 64, 48)
    mask = interior(target.shape, 6)
    contrasts = [michelson_contrast(prefilter(target, c, method).perceived, mask) for c in (2.0, 4.0, 8.0)]
    assert contrasts[0] > contrasts[1] > contrasts[2], contrasts
    assert contrasts[2] < 0.5 * contrasts[0]


def test_smooth_prior_trades_ringing_for_sharpness():
    target = make_target("checker", 40, 40)
    ranges = [np.ptp(prefilter(target, 5.0, "gradient-prior", alpha=2.0, weight=w, negative_light=True).pattern)
              for w in (1e-4, 1e-2, 1.0)]
    assert ranges[0] > ranges[1] > ranges[2]


def test_perceived_is_the_disk_blur_with_a_black_surround():
    image = np.ones((20, 20))
    seen = perceived(image, 4.0)
    assert seen[10, 10] == pytest.approx(1.0)
    assert seen[0, 0] < 0.5                                                 # the bezel is dark


def test_a_blur_below_one_pixel_is_flagged():
    """A 0.5 px defocus disk leaves little to correct, and the result says so; an eye's own PSF kernel
    (any size) is not a defocus disk and gets no such flag."""
    target = np.random.default_rng(3).random((24, 24))
    assert any("below one pixel" in flag for flag in prefilter(target, 0.5, "wiener").flags)
    assert not any("below one pixel" in flag for flag in prefilter(target, 3.0, "wiener").flags)
    psf = disk_kernel(3.0)
    assert not any("below one pixel" in flag for flag in prefilter(target, 0.5, "wiener", kernel=psf).flags)
