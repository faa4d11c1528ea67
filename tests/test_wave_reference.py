"""Self-checks of the brute-force wave reference (tests/wave_reference.py): sampling convergence,
the geometric (lambda -> 0) limit, flatness, hole cross terms, and 2-D against 1-D and rays."""

import numpy as np
import pytest
from wave_reference import (
    _interior,
    _norm_cells,
    _sampling,
    _setup,
    patch_matrix,
    ray_patch_matrix,
    ray_row_matrix,
    row_matrix,
)

from vcsim.config import load_config

ROW = ["panel.width_px=200", "panel.height_px=40"]          # a 40 x 8 pinhole strip of the prototype
MEDIA = {"air": [], "acrylic": ["spacer.index=1.49"]}


def _cfg(*overrides):
    return load_config("ipod-touch4", list(overrides))


def _rms(a, b, cells):
    """RMS of a - b over ``cells``, relative to the mean of b there."""
    d = (a - b)[cells]
    return float(np.sqrt(np.mean(d**2)) / np.mean(b[cells]))


def _patterns(n, count=8, seed=0):
    return np.random.default_rng(seed).random((n, count))


@pytest.fixture(scope="module", params=list(MEDIA))
def row(request):
    cfg = _cfg(*ROW, *MEDIA[request.param])
    ax, _, opt = _setup(cfg, None)
    return request.param, cfg, row_matrix(cfg), _interior(ax, opt)


# ---- (a) convergence in the sampling parameters ----------------------------------------------
def test_row_shape(row):
    _, cfg, R, inner = row
    assert R.shape == (cfg.lightfield_width, cfg.panel.width_px)
    assert inner.sum() == 30 and np.all(R >= 0)


def test_row_converges_in_pupil_step(row):
    name, cfg, R, inner = row
    ax, _, opt = _setup(cfg, None)
    step = _sampling([ax], opt, 48, None).dA
    fine = row_matrix(cfg, pupil_step_mm=step / 2)
    x = _patterns(cfg.panel.width_px)
    # measured: max entry change 1.4e-4 (air) / 1.9e-4 (acrylic) of the largest entry
    assert np.abs(fine - R).max() / R.max() < 1e-3, name
    assert _rms(fine @ x, R @ x, inner) < 1e-3, name


def test_row_converges_in_sources(row):
    name, cfg, R, inner = row
    fine = row_matrix(cfg, sources_per_pixel=96)
    x = _patterns(cfg.panel.width_px)
    # measured: 2.2e-4 (air) / 3.8e-4 (acrylic) of the largest entry
    assert np.abs(fine - R).max() / R.max() < 1e-3, name
    assert _rms(fine @ x, R @ x, inner) < 1e-3, name


# ---- (c) flatness of the all-ones response ---------------------------------------------------
def test_row_all_ones_flat_over_interior(row):
    name, _, R, inner = row
    resp = R.sum(axis=1)
    assert resp[inner].mean() == pytest.approx(1.0, abs=1e-12)
    # measured: 0.9989 ... 1.0003 (air), 0.9991 ... 1.0003 (acrylic): far-hole diffraction tails
    assert np.abs(resp[inner] - 1).max() < 5e-3, name


# ---- (b) geometric limit ----------------------------------------------------------------------
def test_row_tends_to_ray_model():
    cfg = _cfg("panel.width_px=60", "panel.height_px=40", "eye.focus_mm=300", "spacer.index=1.49")
    ax, _, opt = _setup(cfg, None)
    inner = _interior(ax, opt)
    assert inner.sum() == 6
    ray = ray_row_matrix(cfg)
    assert np.abs(ray_row_matrix(cfg, pupil_samples=8000) - ray).max() < 1e-6 * ray.max()
    x = _patterns(cfg.panel.width_px)
    rms = {lam: _rms(row_matrix(cfg, wavelength_nm=lam) @ x, ray @ x, inner) for lam in (50.0, 10.0)}
    print(f"wave vs ray, RMS over interior cells: {rms}")
    # measured: 555 nm 2.5 %, 50 nm 0.23 %, 10 nm ~0.05 % (5 nm 0.026 %): ~ proportional to lambda
    assert rms[10.0] < rms[50.0] * 0.5
    assert rms[10.0] < 0.02


def test_ray_row_snell_exact_is_close_to_paraxial():
    cfg = _cfg(*ROW, "spacer.index=1.49")
    a, b = ray_row_matrix(cfg, pupil_samples=1000), ray_row_matrix(cfg, pupil_samples=1000, snell="exact")
    assert np.abs(a - b).max() / a.max() < 3e-3       # measured 5.6e-4


# ---- (d) coherent vs incoherent holes -----------------------------------------------------------
@pytest.mark.parametrize("medium", list(MEDIA))
def test_hole_cross_terms_are_negligible(medium):
    cfg = _cfg("panel.width_px=100", "panel.height_px=40", *MEDIA[medium])
    ax, _, opt = _setup(cfg, None)
    inner = _interior(ax, opt)
    coh, inc = row_matrix(cfg), row_matrix(cfg, coherent=False)
    x = _patterns(cfg.panel.width_px)
    rms = _rms(inc @ x, coh @ x, inner)
    print(f"{medium}: incoherent vs coherent holes, RMS {rms:.2e}, max entry {np.abs(inc - coh).max() / coh.max():.2e}")
    # measured on the 200 px row: RMS 3e-5, max entry 2.6e-4 (air) / 2.8e-4 (acrylic) of the largest
    assert rms < 3e-3
    assert np.abs(inc - coh).max() / coh.max() < 3e-3


# ---- (e) 2-D patch ---------------------------------------------------------------------------
SMALL = ["panel.width_px=25", "panel.height_px=20", "eye.focus_mm=300", "panel.fill_factor=0.8",
         "eye.offset_x_mm=0.3", "eye.offset_y_mm=0.5"]


def test_square_pupil_patch_is_kron_of_rows():
    cfg = _cfg(*SMALL)
    S = patch_matrix(cfg, pupil="square")
    assert S.shape == (cfg.lightfield_height * cfg.lightfield_width, cfg.panel.height_px * cfg.panel.width_px)
    rx = row_matrix(cfg, coherent=False)
    # the y axis (rows from the top) is the x axis of a transposed display with the offset mirrored
    cy = _cfg("panel.width_px=20", "panel.height_px=25", "eye.focus_mm=300", "panel.fill_factor=0.8",
              "eye.offset_x_mm=-0.5")
    K = np.kron(row_matrix(cy, coherent=False), rx)
    ax, ay, opt = _setup(cfg, None)
    K /= K.sum(axis=1)[_norm_cells(opt, ay, ax)].mean()
    assert np.abs(S - K).max() / K.max() < 1e-3        # measured 2.3e-4 (local-window truncation)
    cw = _cfg("panel.width_px=20", "panel.height_px=25", "eye.focus_mm=300", "panel.fill_factor=0.8",
              "eye.offset_x_mm=0.5")
    wrong = np.kron(row_matrix(cw, coherent=False), rx)
    wrong /= wrong.sum(axis=1)[_norm_cells(opt, ay, ax)].mean()
    assert np.abs(S - wrong).max() / K.max() > 0.05   # the y orientation is tested, not assumed


def test_patch_converges_in_window_and_modes():
    cfg = _cfg("panel.width_px=15", "panel.height_px=15", "eye.focus_mm=300", "eye.offset_x_mm=0.25")
    ax, ay, opt = _setup(cfg, None)
    step = opt.lam * opt.d_o / (1.5 * (opt.blur + 4 * ax.k * ax.pitch))
    P = patch_matrix(cfg)
    x = _patterns(225)
    cells = np.ones(9, bool)
    for other in (patch_matrix(cfg, pupil_step_mm=step / 1.33), patch_matrix(cfg, mode_tol=1e-6)):
        # measured: window x1.33 changes entries by 2.7e-4 of the largest; mode_tol 1e-6 by 7e-5
        assert np.abs(other - P).max() / P.max() < 1e-3
        assert _rms(other @ x, P @ x, cells) < 1e-3


def test_patch_all_ones_flat_over_interior():
    cfg = _cfg("panel.width_px=40", "panel.height_px=40", "eye.focus_mm=300", "eye.pupil_mm=3",
               "eye.offset_x_mm=0.2", "eye.offset_y_mm=-0.1")
    ax, ay, opt = _setup(cfg, None)
    inner = np.outer(_interior(ay, opt), _interior(ax, opt)).ravel()
    assert inner.sum() == 4
    resp = patch_matrix(cfg).sum(axis=1)
    assert resp[inner].mean() == pytest.approx(1.0, abs=1e-12)
    assert np.abs(resp[inner] - 1).max() < 5e-3


def test_patch_tends_to_2d_ray_count():
    cfg = _cfg("panel.width_px=15", "panel.height_px=15", "eye.focus_mm=300")
    ray = ray_patch_matrix(cfg)
    assert np.abs(ray_patch_matrix(cfg, pupil_samples=1200) - ray).max() < 1e-3 * ray.max()
    x = _patterns(225)
    cells = np.ones(9, bool)
    rms = {lam: _rms(patch_matrix(cfg, wavelength_nm=lam) @ x, ray @ x, cells) for lam in (555.0, 300.0)}
    print(f"2-D wave vs ray, RMS over all cells: {rms}")
    # measured: 555 nm 3.2 %, 300 nm 1.7 %, 150 nm 0.78 %
    assert rms[300.0] < 0.7 * rms[555.0]
    assert rms[300.0] < 0.025


def test_patch_defocus_opd_equals_refocus():
    base = ["panel.width_px=15", "panel.height_px=15", "eye.offset_x_mm=0.4", "eye.offset_y_mm=-0.2"]
    near, far = _cfg(*base, "eye.focus_mm=300"), _cfg(*base, "eye.focus_mm=340")
    dv = 1 / 340 - 1 / 300
    step = 0.03
    P = patch_matrix(near, zernike_opd=lambda ax, ay: -(ax**2 + ay**2) * dv / 2, pupil_step_mm=step)
    Q = patch_matrix(far, pupil_step_mm=step)
    assert np.abs(P - Q).max() / Q.max() < 1e-9      # measured 1.4e-13: the same field, exactly


def test_refuses_round_pinholes_and_bad_wavelength():
    with pytest.raises(ValueError, match="square"):
        row_matrix(_cfg("panel.width_px=20", "panel.height_px=20", "mask.pinhole_shape=circle"))
    with pytest.raises(ValueError, match="positive"):
        row_matrix(_cfg("panel.width_px=20", "panel.height_px=20"), wavelength_nm=-1)
