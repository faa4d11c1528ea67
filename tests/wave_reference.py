"""Independent brute-force scalar-diffraction reference for the pinhole display (a test oracle).

Written from the physical description only: it imports nothing from ``vcsim`` but reads the fields
of a :class:`vcsim.config.DisplayConfig`. All lengths are millimetres.

Model (scalar, paraxial Fresnel). Every point ``u`` of an emitting pixel square is an independent
(mutually incoherent) point source at z = -g in index n. Its field is Fresnel-propagated (wavenumber
n k) to the mask, multiplied by the mask transmission (1 in the square holes), Fresnel-propagated
in air over d_o to the pupil, multiplied by the pupil (and ``exp(i k OPD)``), and Fresnel
*back*-propagated over d_f (kernel ``exp(-i k (A - Q)^2 / (2 d_f))``): the field on the plane the
retina is conjugate to. ``|U(Q)|^2`` is integrated over each perceived cell, in the perceived
coordinate P = E + (Q - E) d_o / d_f, and summed over sources. Within one source all holes add
coherently (the default; ``coherent=False`` in :func:`row_matrix` adds per-hole intensities).

How the integrals are done (no approximation beyond the paraxial model except the sampling steps
below, each with a convergence test in ``test_wave_reference.py``):

* mask integral, exact: with sigma = n u / g + A / d_o the mask-to-pupil field of one source is
  ``exp(i k A^2 / 2 d_o) T(sigma)`` with ``T(sigma) = int t(X) exp(i alpha X^2 - i k sigma X) dX``,
  alpha = k (n / g + 1 / d_o) / 2, which over each square hole is a difference of complex Fresnel
  integrals (``scipy.special.fresnel``), summed over *all* holes of the axis;
* pupil integral: midpoint sum on a grid of step dA = a / N_A aligned with the pupil edges
  (dA <= ``pupil_step_mm``). By Poisson summation this is the exact integral up to aliasing of the
  retinal field with period L_P = lambda d_o / dA (in P); with edge-aligned samples the edge
  aliasing is second order. Default 1-D step: the display plus the blur plus 2 pinholes each side
  fit in one period;
* retinal intensity: the pupil sum is evaluated by FFT on a P grid of M >= 2 N_A - 1 points, which
  determines the trigonometric polynomial ``|U(P)|^2`` exactly, so the cell integrals are exact;
* sources: about ``sources_per_pixel`` nodes per pixel and axis on a lattice of step
  dA g / (n d_o) (moving a source one lattice step moves sigma one pupil step, so every source
  reads one table of ``T`` at shifted indices), integrated by a second-order rule with positive
  weights (trapezoid plus linearly extrapolated end gaps) over the exact emitting width
  p sqrt(fill_factor).

2-D (:func:`patch_matrix`): square holes on a square grid, the Fresnel kernels and a square source
grid are all separable, so the pupil field of one source through one hole is exactly
``f_x(A_x) f_y(A_y)`` and a pixel's pupil mutual intensity through one hole is ``J_x (x) J_y``.
Holes are added incoherently there (cross terms measured negligible in 1-D, see
:func:`patch_matrix`). Each 1-D ``J`` is diagonalised (SVD of its weighted source fields); the
2-D pupil function (disk, anti-aliased by its exact cell coverage, times ``exp(i k OPD)``) is
expanded exactly as ``sum_t alpha_t(A_x) beta_t(A_y)`` by an SVD; then the cell integral of
``|FFT2(phi (x) psi . pupil)|^2`` is ``sum_tt' X_tt'(phi, cell x) Y_tt'(psi, cell y)`` with 1-D
Gram matrices X, Y of FFTs, which makes the 2-D operator cheap without approximating it. Mode
products are kept in decreasing weight until the dropped weight is below ``mode_tol`` of the
pixel's total (a bound on the light they can carry).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import scipy.fft as sfft
from scipy.special import fresnel

from vcsim.config import DisplayConfig

DEFAULT_SOURCES = 48        # source nodes per pixel and axis (requested)
DEFAULT_MODE_TOL = 1e-4     # dropped fraction of a pixel's mutual-intensity weight (2-D)
_BATCH_BYTES = 64 * 2**20   # working-set size of one FFT batch


# ---------------------------------------------------------------------------------------------
# geometry
# ---------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class _Axis:
    """One display axis, in a coordinate that increases with the pixel index (y is flipped)."""

    n_px: int
    pitch: float
    k: int
    hole: float
    emit: float
    eye: float          # eye-pupil centre along this axis, in this axis' coordinate

    @property
    def width(self) -> float:
        return self.n_px * self.pitch

    @property
    def n_cells(self) -> int:
        return self.n_px // self.k

    @property
    def pixel_centres(self) -> np.ndarray:
        return (np.arange(self.n_px) + 0.5) * self.pitch - self.width / 2

    @property
    def hole_centres(self) -> np.ndarray:
        return (np.arange(self.n_cells) + 0.5) * self.k * self.pitch - self.width / 2

    @property
    def cell_edges(self) -> np.ndarray:
        return np.arange(self.n_cells + 1) * self.k * self.pitch - self.width / 2


@dataclass(frozen=True)
class _Optics:
    lam: float          # wavelength, mm
    n: float
    g: float
    d_o: float
    d_f: float
    a: float

    @property
    def kw(self) -> float:
        return 2 * math.pi / self.lam

    @property
    def blur(self) -> float:
        """Geometric blur diameter in P: a |1 - d_o / d_f|."""
        return self.a * abs(1 - self.d_o / self.d_f)


def _setup(cfg: DisplayConfig, wavelength_nm):
    if cfg.mask.pinhole_shape != "square":
        raise ValueError(f"wave_reference models square pinholes only, not {cfg.mask.pinhole_shape!r}")
    lam_nm = cfg.eye.wavelength_nm if wavelength_nm is None else float(wavelength_nm)
    if not lam_nm > 0:
        raise ValueError(f"wavelength must be positive, got {lam_nm!r} nm")
    p, k = cfg.panel.pitch_mm, cfg.mask.pixels_per_pinhole
    emit = p * math.sqrt(cfg.panel.fill_factor)
    s = cfg.mask.pinhole_size_mm
    ax = _Axis(cfg.panel.width_px, p, k, s, emit, cfg.eye.offset_x_mm)
    ay = _Axis(cfg.panel.height_px, p, k, s, emit, -cfg.eye.offset_y_mm)
    opt = _Optics(lam_nm * 1e-6, cfg.spacer.index, cfg.spacer.gap_mm, cfg.eye.distance_mm,
                  cfg.eye.focus_mm, cfg.eye.pupil_mm)
    return ax, ay, opt


def _interior(axis: _Axis, opt: _Optics) -> np.ndarray:
    """Cells whose centre is farther than blur/2 + 2 pinholes from both ends of the axis."""
    edges = axis.cell_edges
    centres = (edges[:-1] + edges[1:]) / 2
    margin = opt.blur / 2 + 2 * axis.k * axis.pitch
    return (centres - (-axis.width / 2) > margin) & (axis.width / 2 - centres > margin)


def _centre_cells(n: int) -> np.ndarray:
    sel = np.zeros(n, bool)
    sel[(n - 1) // 2: n // 2 + 1] = True
    return sel


def _norm_cells(opt: _Optics, ay: _Axis | None, ax: _Axis) -> np.ndarray:
    """Cells whose all-ones response is normalised to 1 on average: the interior, else the centre."""
    if ay is None:
        inner = _interior(ax, opt)
        return inner if inner.any() else _centre_cells(ax.n_cells)
    inner = np.outer(_interior(ay, opt), _interior(ax, opt)).ravel()
    if not inner.any():
        inner = np.outer(_centre_cells(ay.n_cells), _centre_cells(ax.n_cells)).ravel()
    return inner


# ---------------------------------------------------------------------------------------------
# sampling
# ---------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class _Sampling:
    dA: float           # pupil step; the pupil grid is edge-aligned: A_j = E - a/2 + (j + 1/2) dA
    n_A: int            # pupil samples per axis (n_A dA = a)
    du_lat: float       # source lattice step: moving a source by it moves sigma by one pupil step
    q: int              # source spacing, in lattice steps
    n_src: int          # requested sources per pixel and axis
    M: int              # FFT length (>= 2 n_A - 1)
    L_P: float          # P period of the sampled retinal field, lambda d_o / dA

    def pupil_grid(self, centre: float, a: float) -> np.ndarray:
        return centre - a / 2 + (np.arange(self.n_A) + 0.5) * self.dA


def _sampling(axes, opt: _Optics, sources_per_pixel: int, pupil_step_mm) -> _Sampling:
    if int(sources_per_pixel) < 1:
        raise ValueError("sources_per_pixel must be >= 1")
    ax0 = axes[0]
    if pupil_step_mm is None:
        window = max(x.width for x in axes) + opt.blur + 4 * ax0.k * ax0.pitch
        pupil_step_mm = opt.lam * opt.d_o / window
    n_A = max(2, int(math.ceil(opt.a / pupil_step_mm - 1e-9)))
    dA = opt.a / n_A
    du_lat = dA * opt.g / (opt.n * opt.d_o)
    q = max(1, int(round(ax0.emit / (int(sources_per_pixel) * du_lat))))
    M = sfft.next_fast_len(2 * n_A - 1)
    return _Sampling(dA, n_A, du_lat, q, int(sources_per_pixel), M, opt.lam * opt.d_o / dA)


def _mask_transform(sigma: np.ndarray, axis: _Axis, opt: _Optics, holes=None) -> np.ndarray:
    """T(sigma) = sum over holes of int_hole exp(i alpha X^2 - i k sigma X) dX (exact, / sqrt(pi/2alpha)).

    ``holes``: indices of the holes to include (all by default). Returns complex128, same shape.
    """
    kw = opt.kw
    b0 = opt.n / opt.g + 1 / opt.d_o
    c = math.sqrt(kw * b0 / math.pi)             # sqrt(2 alpha / pi)
    x_star = sigma / b0                           # stationary point on the mask
    centres = axis.hole_centres if holes is None else axis.hole_centres[np.atleast_1d(holes)]
    acc = np.zeros(sigma.shape, complex)
    for h in centres:
        s1, c1 = fresnel(c * (h - axis.hole / 2 - x_star))
        s2, c2 = fresnel(c * (h + axis.hole / 2 - x_star))
        acc += (c2 - c1) + 1j * (s2 - s1)
    return acc * np.exp(-1j * (kw / (2 * b0)) * sigma**2)


def _source_rule(lo: np.ndarray, hi: np.ndarray, u_ref: float, du_lat: float, q: int):
    """Lattice indices and positive weights of a second-order rule for int_lo^hi f du, per interval.

    ``lo``, ``hi``: the emitting interval of every pixel (all of one width). Nodes: every q-th lattice
    point u_ref + l du_lat inside [lo, hi], centred; the trapezoid rule between the first and last
    node plus the two end gaps integrated by linear extrapolation. Returns (n_px, n) indices and
    weights.
    """
    step = q * du_lat
    width = float(np.max(hi - lo))
    n = int(math.floor(width / step + 1e-9)) + 1
    first = lo + (width - (n - 1) * step) / 2            # centred node set (off the lattice)
    l0 = np.floor((first - u_ref) / du_lat + 0.5)
    l0 = np.minimum(np.maximum(l0, np.ceil((lo - u_ref) / du_lat - 1e-9)),
                    np.floor((hi - (n - 1) * step - u_ref) / du_lat + 1e-9)).astype(int)
    idx = l0[:, None] + q * np.arange(n)
    if n == 1:
        return idx, np.full((len(lo), 1), width)
    u = u_ref + idx * du_lat
    w = np.full(idx.shape, step)
    w[:, 0] = w[:, -1] = step / 2
    tl, tr = (u[:, 0] - lo) / step, (hi - u[:, -1]) / step
    w[:, 0] += step * tl * (1 + tl / 2)
    w[:, 1] -= step * tl**2 / 2
    w[:, -1] += step * tr * (1 + tr / 2)
    w[:, -2] -= step * tr**2 / 2
    return idx, w


class _AxisFields:
    """Pupil fields, on one edge-aligned pupil grid, of every source of every pixel of one axis."""

    def __init__(self, axis: _Axis, opt: _Optics, smp: _Sampling, P_start: float):
        self.axis, self.opt, self.smp = axis, opt, smp
        kw, d_o, d_f = opt.kw, opt.d_o, opt.d_f
        A = smp.pupil_grid(axis.eye, opt.a)
        self.A = A
        j = np.arange(smp.n_A)
        # A-dependent factors: air propagation chirp, eye back-propagation, P = E + (Q-E) d_o/d_f
        # and the shift of the FFT grid to start at P_start
        phase = kw * (A**2 * (1 / d_o - 1 / d_f) / 2 + A * axis.eye / d_f
                      + j * smp.dA * (P_start - axis.eye) / d_o)
        self.cA = np.exp(1j * phase)
        self.u_ref = -axis.width / 2 - smp.du_lat
        x = axis.pixel_centres
        self.lat, self.weights = _source_rule(x - axis.emit / 2, x + axis.emit / 2, self.u_ref, smp.du_lat, smp.q)
        # sigma = n u / g + A / d_o = sigma_ref + (lattice index + j) * dA / d_o
        self.sigma_ref = opt.n * self.u_ref / opt.g + A[0] / d_o
        self.length = int(self.lat.max()) + smp.n_A
        self._table = {}

    def _tab(self, holes):
        key = None if holes is None else int(holes)
        if key not in self._table:
            sigma = self.sigma_ref + np.arange(self.length) * (self.smp.dA / self.opt.d_o)
            self._table[key] = _mask_transform(sigma, self.axis, self.opt, holes)
        return self._table[key]

    def fields(self, pixels: np.ndarray, holes=None) -> np.ndarray:
        """(len(pixels), sources, n_A) pupil fields (per-source constant phases dropped)."""
        tab = self._tab(holes)
        idx = self.lat[np.asarray(pixels)][:, :, None] + np.arange(self.smp.n_A)
        return tab[idx] * self.cA


def _cell_weights(edges: np.ndarray, smp: _Sampling, P_start: float) -> np.ndarray:
    """(M, n_cells): exact cell integrals of the trig polynomial sampled at P_start + m L_P / M."""
    nu = np.arange(-(smp.n_A - 1), smp.n_A)
    beta = 2 * np.pi * nu / smp.L_P
    lo, hi = edges[:-1] - P_start, edges[1:] - P_start
    with np.errstate(invalid="ignore", divide="ignore"):
        K = (np.exp(1j * np.outer(beta, hi)) - np.exp(1j * np.outer(beta, lo))) / (1j * beta[:, None])
    K[nu == 0] = hi - lo
    full = np.zeros((smp.M, len(edges) - 1), complex)
    full[nu % smp.M] = K                     # frequency nu at FFT index nu mod M
    return sfft.fft(full, axis=0, workers=2).real / smp.M


def _normalise(mat: np.ndarray, interior: np.ndarray) -> np.ndarray:
    resp = mat.sum(axis=1)
    return mat / resp[interior].mean()


# ---------------------------------------------------------------------------------------------
# 1-D: one display row, square pupil
# ---------------------------------------------------------------------------------------------
def row_matrix(cfg: DisplayConfig, *, wavelength_nm: float | None = None,
               sources_per_pixel: int = DEFAULT_SOURCES, coherent: bool = True,
               pupil_step_mm: float | None = None) -> np.ndarray:
    """Brute-force wave operator of one display row: (cells along x, width_px).

    Square holes and a square pupil (a slit of width ``pupil_mm`` along x; y factors out). Entry
    [c, i] is perceived cell c's value for pixel i at 1 and all others 0. The whole matrix is
    divided by one scalar so that its row sums (the all-ones response) average exactly 1 over the
    interior cells (centre farther than a |1 - d_o/d_f| / 2 + 2 k p from both ends of the row);
    if there are none, over the centre cell(s) (the middle one or two).

    ``coherent=False`` adds each hole's intensity separately (no cross terms between holes).
    ``sources_per_pixel``: source nodes across a pixel's emitting width (about; at least one per
    source-lattice step); ``pupil_step_mm``: largest pupil-sample step (default
    lambda d_o / (W + blur + 4 k p)); see the module docstring. Cost on 2 shared cores: the 200 px
    iPod row (N_A = 858, M = 1715, 48 sources per pixel) takes about 1.5 s.
    """
    ax, _, opt = _setup(cfg, wavelength_nm)
    smp = _sampling([ax], opt, sources_per_pixel, pupil_step_mm)
    P_start = -smp.L_P / 2
    af = _AxisFields(ax, opt, smp, P_start)
    Wc = _cell_weights(ax.cell_edges, smp, P_start)
    hole_sets = [None] if coherent else list(range(ax.n_cells))
    per_field = smp.M * 16 * (af.lat.shape[1] + 1)
    chunk = max(1, _BATCH_BYTES // per_field)
    out = np.zeros((ax.n_cells, ax.n_px))
    for start in range(0, ax.n_px, chunk):
        pix = np.arange(start, min(ax.n_px, start + chunk))
        inten = np.zeros((len(pix), smp.M))
        w = af.weights[pix][:, :, None]
        for holes in hole_sets:
            U = sfft.ifft(af.fields(pix, holes), n=smp.M, axis=-1, norm="forward", workers=2)
            inten += (w * (U.real**2 + U.imag**2)).sum(axis=1)
        out[:, pix] = (inten @ Wc).T
    return _normalise(out, _norm_cells(opt, None, ax))


# ---------------------------------------------------------------------------------------------
# 2-D: a small patch, round (or square) pupil
# ---------------------------------------------------------------------------------------------
class _HoleModes:
    """Per axis: for every (pixel, hole) the coherent modes of that hole's pupil mutual intensity.

    ``modes[h]``: (n_px, r, n_A) modes scaled by the square root of their weight, ``eig[h]``:
    (n_px, r) weights (0 for padding and for modes below 1e-12 of that pixel's strongest through
    the hole). Each hole's light is perceived near the hole (within the blur), so its retinal field
    is sampled on a local P window of length L_P centred on the hole; ``cells[h]`` (M, n_cells) are
    exact cell integrals for the cells lying wholly inside that window (0 for the others).
    """

    def __init__(self, axis: _Axis, opt: _Optics, smp: _Sampling):
        self.axis = axis
        base = _AxisFields(axis, opt, smp, 0.0)
        j = np.arange(smp.n_A)
        self.modes, self.eig, self.cells = [], [], []
        edges = axis.cell_edges
        for h, xh in enumerate(axis.hole_centres):
            start = xh - smp.L_P / 2
            shift = np.exp(1j * opt.kw * j * smp.dA * start / opt.d_o)      # FFT grid from `start`
            f = base.fields(np.arange(axis.n_px), holes=h) * shift          # (n_px, sources, n_A)
            u, sv, _ = np.linalg.svd(np.swapaxes(f * np.sqrt(base.weights)[:, :, None], 1, 2),
                                     full_matrices=False)                     # batched over pixels
            eig = sv**2
            eig[eig <= 1e-12 * eig[:, :1]] = 0.0
            r = max(1, int(np.max(np.count_nonzero(eig, axis=1))))
            self.modes.append(np.swapaxes(u[:, :, :r] * sv[:, None, :r], 1, 2))
            self.eig.append(eig[:, :r])
            W = _cell_weights(edges, smp, start)
            inside = (edges[:-1] >= start - 1e-12) & (edges[1:] <= start + smp.L_P + 1e-12)
            W[:, ~inside] = 0.0
            self.cells.append(W)
        self.A = base.A

    def flat(self):
        """(n_px, L) weights of every (hole, mode) of every pixel, and the (L,) hole and mode indices."""
        w = np.concatenate(self.eig, axis=1)
        hole = np.concatenate([np.full(e.shape[1], h) for h, e in enumerate(self.eig)])
        mode = np.concatenate([np.arange(e.shape[1]) for e in self.eig])
        return w, hole, mode


def _disk_coverage(x: np.ndarray, y: np.ndarray, radius: float, step: float, sub: int = 32) -> np.ndarray:
    """Fraction of each grid cell (centres x[i], y[j], side ``step``) inside the disk (anti-aliased)."""
    r = np.hypot(x[:, None], y[None, :])
    cov = (r < radius).astype(float)
    edge = np.abs(r - radius) < step * 0.7072
    ii, jj = np.nonzero(edge)
    off = (np.arange(sub) + 0.5) / sub - 0.5
    sx = x[ii][:, None, None] + step * off[None, :, None]
    sy = y[jj][:, None, None] + step * off[None, None, :]
    cov[ii, jj] = (sx**2 + sy**2 < radius**2).mean(axis=(1, 2))
    return cov


def _grams(hm: _HoleModes, keys: np.ndarray, factors: np.ndarray, M: int, sign: int):
    """Packed Gram matrices of the modes ``keys`` (pixel, hole, mode) against the pupil factors.

    For a mode phi and the pupil's separable factors f_t (columns of ``factors``), a_t = FFT(phi f_t)
    and X_tt'(c) = sum_P W_c(P) a_t(P) conj(a_t'(P)) over the hole's local cells c. X is Hermitian;
    it is packed into a real vector so that the dot product of an x pack (sign +1) with a y pack
    (sign -1) is sum_tt' X_tt' Y_tt'. Returns (len(keys), n_local, R*R) float32 and, per hole, the
    global indices of its local cells (padded with the dummy index n_cells).
    """
    R = factors.shape[1]
    n_loc = max(int(np.count_nonzero(np.any(W != 0, axis=0))) for W in hm.cells)
    idx = np.full((len(hm.cells), n_loc), hm.axis.n_cells)
    wloc = np.zeros((len(hm.cells), M, n_loc))
    for h, W in enumerate(hm.cells):
        cols = np.flatnonzero(np.any(W != 0, axis=0))
        idx[h, :len(cols)] = cols
        wloc[h, :, :len(cols)] = W[:, cols]
    iu, il = np.triu_indices(R, 1), np.tril_indices(R, -1)
    packs = np.zeros((len(keys), n_loc, R * R), np.float32)
    chunk = max(1, _BATCH_BYTES // (16 * R * M * (n_loc + 1)))
    for h in np.unique(keys[:, 1]):
        rows = np.flatnonzero(keys[:, 1] == h)
        for start in range(0, len(rows), chunk):
            sel = rows[start:start + chunk]
            vecs = hm.modes[h][keys[sel, 0], keys[sel, 2]]
            A = sfft.ifft(vecs[:, None, :] * factors.T[None], n=M, axis=-1, norm="forward", workers=2)
            X = np.matmul(A[:, None] * wloc[h].T[None, :, None, :], np.conj(A).transpose(0, 2, 1)[:, None])
            P = X.real.copy()
            P[..., iu[0], iu[1]] *= math.sqrt(2)
            P[..., il[0], il[1]] = sign * math.sqrt(2) * X.imag[..., il[0], il[1]]
            packs[sel] = P.reshape(len(sel), n_loc, R * R)
    return packs, idx


def patch_matrix(cfg: DisplayConfig, *, wavelength_nm: float | None = None,
                 sources_per_pixel: int = DEFAULT_SOURCES, zernike_opd=None, pupil: str = "round",
                 mode_tol: float = DEFAULT_MODE_TOL, pupil_step_mm: float | None = None) -> np.ndarray:
    """Brute-force wave operator of a small patch: (h*w cells, height_px*width_px pixels).

    Row-major on both sides (cell = row * w + col, pixel = row * width_px + col, rows from the top).
    Square holes, a ``round`` pupil (disk of diameter ``pupil_mm``; ``pupil="square"`` gives the
    separable case, equal to the Kronecker product of two incoherent :func:`row_matrix` operators
    up to the local-window truncation), ``zernike_opd``: optional callable (ax, ay) -> OPD in mm on
    arrays of pupil coordinates relative to E (display frame, y up), applied as exp(i k OPD).

    Holes add incoherently (per-hole intensities). Justification, measured with
    :func:`row_matrix` (coherent vs ``coherent=False``) on the 200 px row of ``ipod-touch4``, air and
    ``spacer.index=1.49``: the cross terms change no entry by more than 2.6e-4 / 2.8e-4 of the
    largest entry and random patterns by 3e-5 RMS over the interior cells (the test asserts < 0.3 %
    on a 100 px row). Each hole's retinal field is computed on a local P window of length
    L_P = lambda d_o / dA centred on the hole (default 1.5 (blur + 4 k p)); cells not wholly inside
    it get nothing from that hole (diffraction tails; the square-pupil case matches the Kronecker
    product of full-window rows to 2e-4 of the largest entry). ``mode_tol``: per pixel,
    (hole x, hole y, mode x, mode y) products are kept in decreasing weight until the dropped
    weight is below this fraction of the pixel's total. Cost: 40 x 40 px, 6 mm pupil focused at
    300 mm (N_A = 167, M = 336) about 15-17 s on 2 shared cores, ~350 MB.

    Normalisation: one scalar so that the all-ones response averages 1 over the 2-D interior cells
    (farther than a |1 - d_o/d_f| / 2 + 2 k p from every edge); if that interior is empty, the
    centre cell(s) (the middle one or two along each axis) are used instead.
    """
    if pupil not in ("round", "square"):
        raise ValueError(f"pupil must be 'round' or 'square', not {pupil!r}")
    ax, ay, opt = _setup(cfg, wavelength_nm)
    if pupil_step_mm is None:
        pupil_step_mm = opt.lam * opt.d_o / (1.5 * (opt.blur + 4 * ax.k * ax.pitch))
    smp = _sampling([ax, ay], opt, sources_per_pixel, pupil_step_mm)
    hx, hy = _HoleModes(ax, opt, smp), _HoleModes(ay, opt, smp)
    # 2-D pupil: aperture x OPD phase, on (x index, y index); pupil coordinates in the display frame
    rx = (hx.A - ax.eye)[:, None]
    ry = -(hy.A - ay.eye)[None, :]
    if pupil == "round":
        aperture = _disk_coverage(rx[:, 0], ry[0], opt.a / 2, smp.dA)
    else:
        aperture = np.ones((smp.n_A, smp.n_A))
    pupil2 = aperture.astype(complex)
    if zernike_opd is not None:
        shape = aperture.shape
        opd = np.asarray(zernike_opd(np.broadcast_to(rx, shape), np.broadcast_to(ry, shape)), float)
        pupil2 = pupil2 * np.exp(1j * opt.kw * opd)
    # separable expansion of the 2-D pupil function (exact up to 1e-9 of its largest singular value)
    u_, s_, vh = np.linalg.svd(pupil2)
    rank = int(np.sum(s_ > 1e-9 * s_[0]))
    alpha, beta = u_[:, :rank] * s_[:rank], vh[:rank].T          # pupil2 = alpha @ beta.T

    # the work list: per pixel, (hole x, hole y, mode x, mode y) in decreasing weight, pruned
    wx, hole_x, mode_x = hx.flat()
    wy, hole_y, mode_y = hy.flat()
    items = []
    for iy in range(ay.n_px):       # one row of pixels at a time, vectorised over its columns
        w = (wx[:, :, None] * wy[iy][None, None, :]).reshape(ax.n_px, -1)
        order = np.argsort(w, axis=1)[:, ::-1]
        ws = np.take_along_axis(w, order, axis=1)
        cum = np.cumsum(ws, axis=1)
        before = cum - ws                               # weight kept before each entry
        keep = (before < (1 - mode_tol) * cum[:, -1:]) & (ws > 0)
        ix, t = np.nonzero(keep)
        kx, ky = np.divmod(order[ix, t], wy.shape[1])
        items.append(np.column_stack([np.full(len(ix), iy), ix, hole_x[kx], hole_y[ky], mode_x[kx], mode_y[ky]]))
    items = np.concatenate(items)                     # columns: iy, ix, hole x, hole y, mode x, mode y
    xm, xid = np.unique(items[:, [1, 2, 4]], axis=0, return_inverse=True)     # (pixel, hole, mode) x
    ym, yid = np.unique(items[:, [0, 3, 5]], axis=0, return_inverse=True)
    gx, cx_idx = _grams(hx, xm, alpha, smp.M, +1)
    gy, cy_idx = _grams(hy, ym, beta, smp.M, -1)

    # cell values: sum_{t,t'} X_tt'(x-mode, cell x) Y_tt'(y-mode, cell y), grouped by y-mode
    out = np.zeros((ay.n_px * ax.n_px, ay.n_cells + 1, ax.n_cells + 1))     # last row/col: padding
    order = np.argsort(yid, kind="stable")
    bounds = np.flatnonzero(np.diff(yid[order])) + 1
    for grp in np.split(order, bounds):
        y = yid[grp[0]]
        vals = np.matmul(gx[xid[grp]], gy[y].T)                               # (B, cells x, cells y)
        pix = items[grp, 0] * ax.n_px + items[grp, 1]
        cyi = cy_idx[items[grp[0], 3]]
        cxi = cx_idx[items[grp, 2]]
        np.add.at(out, (pix[:, None, None], cyi[None, None, :], cxi[:, :, None]), vals.astype(np.float64))
    out = out[:, :-1, :-1]

    mat = out.reshape(ay.n_px * ax.n_px, -1).T
    return _normalise(mat, _norm_cells(opt, ay, ax))


# ---------------------------------------------------------------------------------------------
# geometric (ray) counterparts, for the lambda -> 0 limit
# ---------------------------------------------------------------------------------------------
def _ray_axis(axis: _Axis, opt: _Optics, A: np.ndarray, snell: str = "paraxial") -> np.ndarray:
    """(len(A), n_cells, n_px): length of hole points X seen from pupil point A in cell c landing on pixel i.

    Exact in X (interval overlaps); paraxial landing u = X + (X - A) g / (n d_o), or exact Snell
    (1-D, solved by Newton's method for the preimage of each pixel edge).
    """
    gam = opt.g / (opt.n * opt.d_o)
    shift = (A - axis.eye) * (1 - opt.d_o / opt.d_f)       # P = X - shift
    pe = axis.pixel_centres
    e_lo, e_hi = pe - axis.emit / 2, pe + axis.emit / 2
    cells = axis.cell_edges

    def preimage(u):            # X with landing(X; A) = u, for every A: (len(A), len(u))
        X = (u[None, :] + gam * A[:, None]) / (1 + gam)
        if snell == "paraxial":
            return X
        for _ in range(30):
            t = X - A[:, None]
            sa = t / np.sqrt(t**2 + opt.d_o**2)
            sg = sa / opt.n
            land = X + opt.g * sg / np.sqrt(1 - sg**2)
            dsa = opt.d_o**2 / (t**2 + opt.d_o**2) ** 1.5
            dland = 1 + opt.g * dsa / opt.n / (1 - sg**2) ** 1.5
            step = (land - u[None, :]) / dland
            X = X - step
            if np.max(np.abs(step)) < 1e-13:
                break
        return X

    x_lo, x_hi = preimage(e_lo), preimage(e_hi)            # (nA, n_px)
    out = np.zeros((len(A), axis.n_cells, axis.n_px))
    for h in axis.hole_centres:
        h1, h2 = h - axis.hole / 2, h + axis.hole / 2
        lo = np.maximum(x_lo, h1)
        hi = np.minimum(x_hi, h2)
        pix = np.nonzero(np.any(hi > lo, axis=0))[0]
        if pix.size == 0:
            continue
        lo, hi = lo[:, pix], hi[:, pix]
        c_lo = cells[:-1][None, :] + shift[:, None]            # (nA, n_cells)
        c_hi = cells[1:][None, :] + shift[:, None]
        cl = np.nonzero(np.any((c_hi > h1) & (c_lo < h2), axis=0))[0]
        seg = (np.minimum(hi[:, None, :], c_hi[:, cl, None]) - np.maximum(lo[:, None, :], c_lo[:, cl, None]))
        out[:, cl[:, None], pix[None, :]] += np.clip(seg, 0, None)
    return out


def _ray_pupil(centre: float, a: float, n: int) -> np.ndarray:
    return centre - a / 2 + (np.arange(n) + 0.5) * a / n


def ray_row_matrix(cfg: DisplayConfig, *, pupil_samples: int = 4000, snell: str = "paraxial") -> np.ndarray:
    """Geometric counterpart of :func:`row_matrix` (square pupil, one row), same normalisation.

    Rays from ``pupil_samples`` midpoint pupil points through every point of every hole (the hole
    integral is exact: interval overlaps), perceived at P = X - (A - E)(1 - d_o/d_f), carrying the
    value of the pixel they land on (0 between emitting squares). ``snell``: ``paraxial`` (the
    lambda -> 0 limit of the paraxial wave model) or ``exact``.
    """
    if snell not in ("paraxial", "exact"):
        raise ValueError(f"snell must be 'paraxial' or 'exact', not {snell!r}")
    ax, _, opt = _setup(cfg, None)
    A = _ray_pupil(ax.eye, opt.a, pupil_samples)
    out = np.zeros((ax.n_cells, ax.n_px))
    for start in range(0, len(A), 256):
        out += _ray_axis(ax, opt, A[start:start + 256], snell).sum(axis=0)
    return _normalise(out, _norm_cells(opt, None, ax))


def ray_patch_matrix(cfg: DisplayConfig, *, pupil_samples: int = 600, pupil: str = "round") -> np.ndarray:
    """Geometric counterpart of :func:`patch_matrix` (paraxial), same layout and normalisation.

    Pupil points on a ``pupil_samples``^2 midpoint grid inside the disk (or square); for each, the
    x and y hole integrals are exact and separate, so the count is sum_A D(A) L_x(A_x) L_y(A_y).
    """
    ax, ay, opt = _setup(cfg, None)
    Ax = _ray_pupil(ax.eye, opt.a, pupil_samples)
    Ay = _ray_pupil(ay.eye, opt.a, pupil_samples)
    Lx = _ray_axis(ax, opt, Ax)        # (nA, cx, ix)
    Ly = _ray_axis(ay, opt, Ay)        # (nA, cy, iy)
    if pupil == "round":
        D = ((Ax - ax.eye)[:, None] ** 2 + (Ay - ay.eye)[None, :] ** 2 < (opt.a / 2) ** 2).astype(float)
    else:
        D = np.ones((len(Ax), len(Ay)))
    T = np.einsum("ab,bdj->adj", D, Ly)                   # (nAx, cy, iy)
    val = np.einsum("aci,adj->dcji", Lx, T)                 # (cy, cx, iy, ix)
    out = val.reshape(ay.n_cells * ax.n_cells, ay.n_px * ax.n_px)
    return _normalise(out, _norm_cells(opt, ay, ax))
