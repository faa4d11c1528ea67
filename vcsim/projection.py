"""The analytic light-field operator P: panel pattern -> perceived image (thesis Eq. 7.4).

The contract (geometric optics, thin-lens eye, no diffraction):

* the mask plane holds a w x h grid of pinholes at pitch k p, pinhole (i, j) centred over panel
  pixels k i ... k i + k - 1 (columns) and k j ... k j + k - 1 (rows); row 0 is the top (+y),
  column 0 the left (-x); the display is centred on the optical axis;
* the panel lies a gap g behind the mask, in a medium of index n; a ray from pupil point A
  through hole point X refracts by Snell's law and carries the radiance of the pixel it lands
  on (0 outside the panel);
* the pupil is a uniform disk of diameter a at distance d_o, centred at E; the eye, focused at
  d_f, sees the ray at P = X - (A - E)(1 - d_o / d_f) on the display plane;
* each perceived cell (one per pinhole) integrates the rays whose P falls in it, over pupil area
  x hole area, normalised so that an all-ones pattern gives exactly 1 in interior cells.

Other eye models (``eye.model``, :func:`vcsim.config.eye_model`): a wavefront W over the pupil
adds its slope, P = X - (A - E)(1 - d_o / d_f) + d_o grad W(A - E) (:meth:`vcsim.eyes.Eye.landing`;
the OSA orientation is handled there); the refraction in the spacer depends on the geometric ray
A -> X only. A schematic (ray-traced) eye enters in its isoplanatic reduced form, its on-axis
wavefront (:class:`ReducedEye`: the reduced model ignores the field dependence).

How it is computed. The integrand is a product of indicators: pupil disk x hole x "P in cell" x
"ray lands in pixel". Along each axis the last three only involve that axis' coordinates, so on a
grid of pupil cells the 4-D integral factorises into per-axis 1-D overlaps: for each pinhole
column (row), each pupil-cell coordinate and each (cell, pixel) pair, the length of the part of
the hole that is both seen in that cell and lands in that pixel (closed form: an intersection of
three intervals, averaged over sub-samples of the pupil cell). The pupil cells are weighted by
their exact overlap with the disk (:func:`vcsim.optics.disk_rect_area`); one matrix product then
gives every pinhole's (cell, pixel) weights. The integral is exact for pupil cells inside the disk
and for the sum over cells (hence the all-ones identity); the only approximation is that a pupil
cell cut by the pupil's rim is weighted by its area inside the disk.

An aberrated eye (:func:`reduced_eye`): defocus c(2,0) and 0/90 deg astigmatism c(2,2) only change
the blur factor, per axis (beta_x != beta_y), and factorise exactly. The rest of the wavefront
(oblique astigmatism, coma, trefoil, spherical, ...) couples x and y: its landing L(A) is added on
blocks of the pupil grid (``Quadrature.aberration_cells`` across the pupil). The x table then
holds each pupil column once per block row ("virtual" cells), each sub-sample displaced by the
exact L_x at its own x and, alternately, the lower/upper quartile of the block row's y; the y
table likewise; each pupil cell's weight joins its two virtual cells. The all-ones identity still
holds exactly (the displacements only move the cell a ray is seen in); the approximation is the
x-y correlation of the displacements within a block (0.1 % interior RMS for strong aberrations at
the default 16 blocks, ``tests/test_projection_eyes.py``).

Diffraction (``[optics] diffraction = "wave"``, :mod:`vcsim.diffraction`): each ray's "lands in
pixel" indicator becomes the pixel's emitting interval blurred by the hole's Wigner distribution
(scalar, paraxial at the hole, incoherent pixels and holes, geometric eye), per axis and per strip
of the square hole (``Quadrature.diffraction_strips``), in closed form (:func:`_wave_overlaps`).
The contract holds: all-ones gives exactly 1 in the interior (the kernel has unit mass and its
truncated tail is renormalised), the adjoint is exact, and as lambda -> 0 the weights tend to the
geometric ones (linearly in lambda). Diffraction lets every pixel under a cell's blur reach it,
so the explicit matrix is dense across the blur; the operator is kept instead as a sum of
Kronecker products of per-axis 1-D operators (:class:`_KroneckerTerms`, exact), built in about
twice the geometric time. An eye whose wavefront couples x and y is assembled explicitly.

Approximations beyond the contract, tested in ``tests/test_projection.py`` (and, for the eye
models, ``tests/test_projection_eyes.py``) against brute-force Monte Carlo with exact 3-D Snell
refraction:

* refraction is applied per axis: the landing offset along x uses the exact Snell map of the
  ray's x-slope (and likewise y), which drops the cross-axis term of 3-D refraction (zero in air,
  0.02 pixel at the iPod's corner with acrylic);
* within one pinhole (75 um) the landing position is linear in the hole coordinate.

Usage::

    P = LightFieldProjection(load_config("ipod-touch4"))
    perceived = P.apply(pattern)          # (k h, k w[, C]) -> (h, w[, C])
"""

from __future__ import annotations

import math
import os
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp

from vcsim import memory
from vcsim.config import DisplayConfig
from vcsim.diffraction import sinc2_potential, strip_widths, tail_margin_mm, wavenumber_per_mm
from vcsim.errors import VcsimError
from vcsim.optics import (
    blur_factor,
    circle_of_confusion_mm,
    disk_rect_area,
    pinhole_area_mm2,
    refracted_offset,
    refracted_offset_slope,
)


@dataclass(frozen=True)
class Quadrature:
    """Resolution of the deterministic pupil (and round-hole) integration.

    ================ ====================================================== =======
    name             meaning                                                 default
    ================ ====================================================== =======
    pupil_cells      pupil grid cells across the pupil diameter              32
    subsamples       sub-samples per pupil cell along an axis (1-D overlaps) 8
    hole_cells       hole grid cells across a round pinhole (square: exact)  6
    aberration_cells blocks across the pupil for the part of an eye's        16
                     wavefront that couples x and y (oblique astigmatism,
                     coma, spherical, ...): within a block its x-y
                     correlation is dropped (at most pupil_cells; the
                     thin lens, defocus and 0/90 deg astigmatism do not
                     use it). Build time grows about linearly with it.
    diffraction_     strips across a square hole, per axis, for the wave     4
    strips           model (``optics.diffraction = "wave"``): each strip
                     spreads its light by its own share of the hole's
                     Wigner distribution (even; 2 = one Fraunhofer kernel
                     for the whole hole)
    diffraction_tail the fraction of a hole's diffraction kernel left out    0.02
                     beyond the pixels kept (its 1/t^2 tails), returned to
                     the kept part so that white stays white
    ================ ====================================================== =======
    """

    pupil_cells: int = 32
    subsamples: int = 8
    hole_cells: int = 6
    aberration_cells: int = 16
    diffraction_strips: int = 4
    diffraction_tail: float = 0.02


@dataclass
class _AxisTable:
    """Per-axis overlaps of one pinhole row or column with its cells and pixels."""

    length: np.ndarray  # (holes, pairs, pupil cells, hole cells) mm of hole, pupil-sub-averaged
    cell: np.ndarray    # (holes, pairs) perceived-cell index along the axis
    pixel: np.ndarray   # (holes, pairs) panel-pixel index along the axis
    valid: np.ndarray   # (holes, pairs) pair exists and both indices are inside the display


SCHEMATIC_TERMS = 66   # the schematic eye's on-axis wavefront fit: OSA j = 0..65, radial orders <= 10


@dataclass(frozen=True)
class ReducedEye:
    """An eye model in the isoplanatic form the analytic operator integrates.

    The perceived position of the ray from pupil point A (relative to the pupil centre E) through
    display point X is ``P = X - (A_x beta_x, A_y beta_y) + L(A)``: an astigmatic thin lens along the
    display axes (defocus and 0/90 deg astigmatism, which factorise per axis), plus the landing
    ``L(A) = d_o grad W_r(A)`` of the rest of the wavefront, ``W_r`` (every other Zernike term, which
    couples x and y; ``residual`` is None where there is none).

    ============ =================================================================================
    attribute    meaning
    ============ =================================================================================
    model        ``eye.model`` it was reduced from
    pupil_mm     entrance-pupil diameter a
    beta         (beta_x, beta_y): ``1 - d_o/d_f`` of the thin lens plus the c(2,0), c(2,2) terms
    residual     :class:`vcsim.eyes.ZernikeEye` of ``W_r`` focused on the display (``landing(A, 0)``
                 is ``L(A)``), or None
    spread_mm    (x, y): the largest ``|L_x|``, ``|L_y|`` over the pupil (the blur beyond the lens)
    zernike_um   the OSA coefficients (um over the pupil radius) of the whole reduced wavefront
                 relative to the display, defocus included
    field        how the model depends on the display point: ``"exact"`` (thin-lens, zernike: the
                 models are isoplanatic) or ``"ignored"`` (schematic: reduced to its on-axis wavefront)
    note         one line saying what the reduction keeps and drops
    ============ =================================================================================

    A schematic (ray-traced) eye is reduced to its on-axis wavefront, the Zernike fit
    (:data:`SCHEMATIC_TERMS` terms) of the exact trace for the display point on its axis at
    ``distance_mm``, which carries its paraxial focus and its on-axis aberrations: **the reduced
    model ignores the field dependence** (off-axis astigmatism, coma, field curvature, distortion) of
    the traced eye. Measured for the Navarro eye focused at 450 mm on the iPod optics (random
    per-pixel patterns, exact-trace Monte Carlo): its defocused blur's centroid moves towards the
    axis by 0.7 % of the field (0.02 mm at 3 mm), so already 2 % interior RMS within 5 mm of the
    axis; 8 % at the display's edge (8.5 deg), 13 % with the edge's 0.56 mm distortion.
    """

    model: str
    pupil_mm: float
    beta: tuple[float, float]
    residual: object
    spread_mm: tuple[float, float]
    zernike_um: tuple[float, ...]
    field: str
    note: str

    @property
    def blur_radius_mm(self) -> tuple[float, float]:
        """(x, y): the largest perceived offset from the chief ray, ``a/2 |beta| + spread``."""
        r = self.pupil_mm / 2
        return (r * abs(self.beta[0]) + self.spread_mm[0], r * abs(self.beta[1]) + self.spread_mm[1])

    def describe(self) -> dict:
        """Plain summary for reports."""
        return {"model": self.model, "beta_x": self.beta[0], "beta_y": self.beta[1],
                "aberration_spread_mm": list(self.spread_mm), "blur_radius_mm": list(self.blur_radius_mm),
                "coupled_terms": self.residual is not None, "field_dependence": self.field, "note": self.note,
                "zernike_um": list(self.zernike_um)}


_REDUCED: dict[str, ReducedEye] = {}


def reduced_eye(eye) -> ReducedEye:
    """:class:`ReducedEye` of a configuration's ``[eye]`` (:class:`vcsim.config.Eye`), cached.

    The split uses only the eye package's own landing functions (OSA orientation is handled there):
    ``beta_x = -(P_x((1, 0), 0) - L_x((1, 0)))`` for a 1 mm pupil offset, likewise ``beta_y``, with
    ``L`` the landing of the wavefront less its c(2,0) and c(2,2) terms.
    """
    key = repr(eye)
    if key not in _REDUCED:
        if len(_REDUCED) > 64:
            _REDUCED.clear()
        _REDUCED[key] = _reduce(eye)
    return _REDUCED[key]


def _reduce(eye) -> ReducedEye:
    from vcsim.config import eye_model
    from vcsim.eyes import ZernikeEye
    model = eye_model(eye)
    if eye.model == "schematic":
        total = model.zernike_um(SCHEMATIC_TERMS)
        lens = ZernikeEye(model.pupil_mm, model.distance_mm, zernike_um=total, reference_nm=model.wavelength_nm)
        plate = total
        name = getattr(model, "name", "schematic")
        field, note = "ignored", (f"isoplanatic reduction of the {name} eye: its on-axis wavefront "
                                  f"({SCHEMATIC_TERMS} Zernike terms fitted to the exact trace, paraxial "
                                  "focus included); the field dependence of the traced eye is ignored")
    else:
        lens = model
        plate = getattr(model, "wavefront_um", np.zeros(0))
        field, note = "exact", f"the {eye.model} model is isoplanatic: reduced exactly"
    rest = np.array(plate, dtype=float)
    rest[4:6] = 0.0                                              # c(2,0), c(2,2): factorised into beta
    residual = (ZernikeEye(lens.pupil_mm, lens.distance_mm, zernike_um=rest, reference_nm=lens.wavelength_nm)
                if np.any(rest) else None)
    unit, origin = np.eye(2), np.zeros((2, 2))
    linear = lens.landing(unit, origin) - (0.0 if residual is None else residual.landing(unit, origin))
    beta = (float(-linear[0, 0]), float(-linear[1, 1]))
    spread = (0.0, 0.0)
    if residual is not None:                                     # max |L| over the closed pupil disk
        r = lens.pupil_radius_mm * np.sqrt(np.linspace(0.0, 1.0, 97))[:, None]
        t = np.linspace(0.0, 2 * np.pi, 361)[None, :]
        grid = np.stack([r * np.cos(t), r * np.sin(t)], axis=-1).reshape(-1, 2)
        land = np.abs(residual.landing(grid, np.zeros_like(grid)))
        spread = tuple(float(v) * 1.02 + 1e-9 for v in land.max(axis=0))  # 2 %: between the samples
    coefficients = tuple(float(v) for v in lens.zernike_um(max(28, len(plate))))
    return ReducedEye(eye.model, lens.pupil_mm, beta, residual, spread, coefficients, field, note)


def _aberration_shifts(red: ReducedEye, cfg: DisplayConfig, quad: Quadrature,
                       pupil_weight: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The perceived displacement the coupled aberration adds to each table sub-sample.

    The pupil's ``pupil_cells`` columns (rows) are grouped into ``B = aberration_cells`` blocks.
    The x table holds every pupil column once per block row ("virtual" cells); its sub-samples at
    pupil x-coordinate ``a_x`` take the exact displacement ``L_x(a_x, a_y)`` with ``a_y`` at the
    lower and upper quartile of the block row's pupil area in that column (disk-weighted, uniform
    within each pupil cell), alternately. Each table's own coordinate is thus sampled exactly and
    the other one stratified over the block; what is lost is only the correlation of the x and y
    displacements within a block. Likewise the y table (its rows run downwards: ``a_y`` is minus
    the table coordinate, the displacement too). Points are clamped to the pupil disk, so every
    displacement is a value of ``L`` on the pupil (bounded by :attr:`ReducedEye.spread_mm`).

    Returns
    -------
    (extra_x, extra_y, block): (B, pupil_cells, subsamples) displacements in mm (each table's
    frame) and the (pupil_cells,) block index of each pupil column / row.
    """
    n, m = quad.pupil_cells, quad.subsamples
    n_blocks = max(1, min(quad.aberration_cells, n))
    n_q = min(2, m)                                                   # quartiles (one: the median)
    a = cfg.eye.pupil_mm
    cell_w = a / n
    edges = np.linspace(-a / 2, a / 2, n + 1)
    own = -a / 2 + cell_w * (np.arange(n)[:, None] + (np.arange(m)[None, :] + 0.5) / m)      # (n, m)
    block = (np.arange(n) * n_blocks) // n
    members = (block[None, :] == np.arange(n_blocks)[:, None]).astype(float)               # (B, n)
    pick = np.arange(m) % n_q                                         # sub-sample -> its quantile

    def quantiles(wb):               # (B, own, other) cell weights -> (B, own, m) other-coordinate
        cdf = np.cumsum(wb, axis=2)
        total = cdf[..., -1:]
        cdf = np.divide(cdf, total, out=np.zeros_like(cdf), where=total > 0)
        t = ((pick + 0.5) / n_q)[:, None]                                                  # (m, 1)
        cell = np.minimum((cdf[..., None, :] < t).sum(axis=-1), n - 1)                     # (B, own, m)
        prev = np.where(cell > 0, np.take_along_axis(cdf, np.maximum(cell - 1, 0), axis=2), 0.0)
        here = np.take_along_axis(cdf, cell, axis=2)
        frac = np.divide(t[:, 0] - prev, here - prev, out=np.full(cell.shape, 0.5), where=here > prev)
        return edges[cell] + frac * cell_w

    def landing(ax, ay):                     # L at display-frame pupil points, clamped to the disk
        pts = np.stack(np.broadcast_arrays(ax, ay), axis=-1)
        rad = np.hypot(pts[..., 0], pts[..., 1])
        pts = pts * np.minimum(1.0, (a / 2) / np.maximum(rad, 1e-300))[..., None]
        return red.residual.landing(pts, np.zeros_like(pts))

    w = pupil_weight                                                                        # (ix, iy)
    other_x = quantiles(members[:, None, :] * w[None, :, :])      # (B, ix, m): row coordinate (down)
    extra_x = landing(own[None], -other_x)[..., 0]
    other_y = quantiles(members[:, None, :] * w.T[None, :, :])    # (B, iy, m): a_x
    extra_y = -landing(other_y, -own[None])[..., 1]
    return extra_x, extra_y, block


def _block_weight(weight: np.ndarray, block: np.ndarray, n_cells: int, n_blocks: int,
                  holes: int) -> sp.csr_matrix:
    """The (y virtual cells, x virtual cells) pupil x hole weights of the blocked tables.

    ``weight[(ix, hx), (iy, hy)]`` moves to row ``(block(ix), iy, hy)`` (the y table's virtual cell:
    pupil row iy seen from the block of column ix) and column ``(block(iy), ix, hx)``.
    """
    rows, cols = np.nonzero(weight)
    ix, hx = np.divmod(rows, holes)
    iy, hy = np.divmod(cols, holes)
    vy = (block[ix] * n_cells + iy) * holes + hy
    vx = (block[iy] * n_cells + ix) * holes + hx
    size = n_blocks * n_cells * holes
    return sp.csr_matrix((weight[rows, cols], (vy, vx)), shape=(size, size))


def _axis_table(cfg: DisplayConfig, n_px: int, eye_offset: float, quad: Quadrature,
                hole_edges: np.ndarray, beta: float | None = None,
                extra: np.ndarray | None = None, wave: _Wave | None = None) -> _AxisTable:
    """1-D overlaps along one axis (coordinate increasing with the pixel index).

    ``beta``: this axis' blur factor (default the thin lens's, :func:`~vcsim.optics.blur_factor`).
    ``extra``: None (thin lens, astigmatism along the axes), or the (blocks, pupil cells,
    subsamples) displacement of the perceived position along this axis that the aberration adds
    in each block of the other axis' pupil coordinate (:func:`_aberration_shifts`); the table's
    pupil cells are then the blocks x cells "virtual" cells, block-major.
    ``wave``: None (geometric optics), or the hole's diffraction (:func:`_wave_overlaps`).
    """
    p, k = cfg.panel.pitch_mm, cfg.mask.pixels_per_pinhole
    kp, s = k * p, cfg.mask.pinhole_size_mm
    d_o, beta = cfg.eye.distance_mm, blur_factor(cfg.eye) if beta is None else beta
    gap, n = cfg.spacer.gap_mm, cfg.spacer.index
    n_holes = n_px // k
    half_emit = 0.5 * p * math.sqrt(cfg.panel.fill_factor)
    samples = quad.pupil_cells * quad.subsamples if extra is None else extra.size
    memory.require(5 * 8 * n_holes * samples, f"the projection of a {n_px}-pixel panel row")

    # ---- pupil sub-samples (relative to the pupil centre) and chief landing per sample ----
    a = cfg.eye.pupil_mm
    cell_w = a / quad.pupil_cells
    alpha = (-a / 2 + cell_w * (np.arange(quad.pupil_cells)[:, None]
                                + (np.arange(quad.subsamples)[None, :] + 0.5) / quad.subsamples))
    if extra is not None:                       # the same pupil cells once per block of the other axis
        alpha = np.broadcast_to(alpha, extra.shape).reshape(-1, quad.subsamples)
    hole_x = (np.arange(n_holes) + 0.5) * kp                       # (holes,)
    slope = (hole_x[:, None, None] - (n_px * p / 2 + eye_offset + alpha)) / d_o
    land0 = hole_x[:, None, None] + refracted_offset(slope, gap, n)  # (holes, cells, subs)
    land1 = 1.0 + refracted_offset_slope(slope, gap, n) / d_o       # dL/dX within the hole

    # ---- the box of (cell, pixel) pairs each pinhole can reach ----
    reach = land1 * s / 2
    px_lo = np.floor((land0 - reach).min(axis=(1, 2)) / p).astype(int)
    px_hi = np.floor((land0 + reach).max(axis=(1, 2)) / p).astype(int)
    if wave is not None:                                             # the diffraction kernel's reach
        px_lo, px_hi = px_lo - wave.margin_px, px_hi + wave.margin_px
    shift = alpha * beta                                             # P = X + xi - alpha beta
    if extra is not None:                                            # ... + the aberration's shift
        shift = shift - extra.reshape(shift.shape)
    cell_lo = np.floor((hole_x - s / 2 - shift.max()) / kp).astype(int)
    cell_hi = np.floor((hole_x + s / 2 - shift.min()) / kp).astype(int)
    n_pix = int((px_hi - px_lo).max()) + 1
    n_cell = int((cell_hi - cell_lo).max()) + 1
    memory.require(8.0 * n_holes * n_pix * samples * (hole_edges.size - 1) * (4 + n_cell / quad.subsamples),
                   f"the projection ({n_pix} panel pixels x {n_cell} cells reached per pinhole, e.g. from "
                   f"a {cfg.eye.pupil_mm:g} mm pupil at {cfg.eye.distance_mm:g} mm)")

    # ---- closed-form overlap: hole sub-interval ∩ "seen in cell" ∩ "lands in pixel" ----
    if wave is not None:                 # ... with "lands in pixel" blurred by the hole's diffraction
        length = _wave_overlaps(shift, land0, land1, slope, gap, n, hole_x, cell_lo, px_lo, n_cell, n_pix,
                                kp, p, s, half_emit, wave)
        cell = np.repeat(cell_lo[:, None] + np.arange(n_cell), n_pix, axis=1)    # dc-major pairs
        pixel = np.tile(px_lo[:, None] + np.arange(n_pix), (1, n_cell))
    elif extra is None:
        pix = px_lo[:, None] + np.arange(n_pix)                      # (holes, n_pix)
        pix_lo = ((pix * p + p / 2 - half_emit)[:, :, None, None] - land0[:, None]) / land1[:, None]
        pix_hi = ((pix * p + p / 2 + half_emit)[:, :, None, None] - land0[:, None]) / land1[:, None]
        lengths, cells, pixels = [], [], []
        for dc in range(n_cell):                                     # ~10 cell offsets
            cell = cell_lo + dc
            seen_lo = (cell * kp - hole_x)[:, None, None] + shift    # (holes, cells, subs)
            seen_hi = seen_lo + kp
            lo = np.maximum(np.maximum(seen_lo[:, None], pix_lo)[..., None], hole_edges[:-1])
            hi = np.minimum(np.minimum(seen_hi[:, None], pix_hi)[..., None], hole_edges[1:])
            lengths.append(np.maximum(hi - lo, 0.0).mean(axis=3))   # (holes, n_pix, cells, hole)
            cells.append(np.broadcast_to(cell[:, None], pix.shape))
            pixels.append(pix)
        length = np.concatenate(lengths, axis=1)
        cell = np.concatenate(cells, axis=1)
        pixel = np.concatenate(pixels, axis=1)
    else:                # many virtual cells, each reaching few (cell, pixel) pairs: only those
        length = _local_overlaps(shift, land0, land1, reach, hole_x, hole_edges, cell_lo, px_lo,
                                 n_cell, n_pix, kp, p, s, half_emit)
        cell = np.repeat(cell_lo[:, None] + np.arange(n_cell), n_pix, axis=1)    # dc-major pairs
        pixel = np.tile(px_lo[:, None] + np.arange(n_pix), (1, n_cell))

    # ---- keep the pairs that carry light, padded to a common count ----
    inside = (cell >= 0) & (cell < n_holes) & (pixel >= 0) & (pixel < n_px)
    used = (np.abs(length).max(axis=(2, 3)) > 0) & inside          # (a wave weight may dip below 0)
    n_pairs = max(int(used.sum(axis=1).max()), 1)
    order = np.argsort(~used, axis=1, kind="stable")[:, :n_pairs]
    take = lambda arr: np.take_along_axis(arr, order, axis=1)  # noqa: E731
    length = np.take_along_axis(length, order[:, :, None, None], axis=1)
    valid = take(used)
    length[~valid] = 0.0
    return _AxisTable(length, np.where(valid, take(cell), 0), np.where(valid, take(pixel), 0), valid)


@dataclass(frozen=True)
class _Wave:
    """The wave model's inputs to :func:`_axis_table` (:mod:`vcsim.diffraction`)."""

    k: float                             # wavenumber, rad / mm
    edges: np.ndarray                    # strip edges across the hole, mm (symmetric)
    widths: list                         # (w0, w1) chord widths per strip
    margin_px: int                       # pixels kept past a hole's geometric reach, each side

    @classmethod
    def of(cls, cfg: DisplayConfig, quad: Quadrature) -> _Wave | None:
        if cfg.optics.diffraction == "none":
            return None
        strips = quad.diffraction_strips
        if strips < 2 or strips % 2:
            raise VcsimError(f"the wave model needs an even number of hole strips >= 2 (got {strips})")
        s, nm = cfg.mask.pinhole_size_mm, cfg.eye.wavelength_nm
        edges = np.linspace(-s / 2, s / 2, strips + 1)
        reach = tail_margin_mm(nm, s, cfg.spacer.gap_mm / cfg.spacer.index, quad.diffraction_tail)
        return cls(wavenumber_per_mm(nm), edges, strip_widths(edges, s), int(math.ceil(reach / cfg.panel.pitch_mm)))

    def reach_mm(self, cfg: DisplayConfig) -> float:
        """How far past the geometric landing the kept kernel reaches on the panel."""
        return self.margin_px * cfg.panel.pitch_mm


def _wave_overlaps(shift, land0, land1, slope, gap: float, index: float, hole_x, cell_lo, px_lo, n_cell: int,
                   n_pix: int, kp: float, p: float, s: float, half_emit: float, wave: _Wave) -> np.ndarray:
    """:func:`_axis_table`'s weights with the hole's diffraction (:mod:`vcsim.diffraction`).

    For each pupil sub-sample the hole splits at the one cell boundary inside it (holes are
    narrower than their pitch) into a part seen in cell ``c`` and one seen in ``c + 1``; each
    part's weight for pixel i is the second difference of the strips' kernel potentials at the
    part's ends and the pixel's emitting edges (all in hole coordinates, where the kernel's scale
    is ``kappa = k cos^3(theta) (dL/dx) / (dL/dt)``: direction sines per unit landing, mapped to
    the hole). The kernel is kept over the ``n_pix`` pixels of the hole's box and renormalised to
    the part's length there (white stays white; the dropped tail is at most ``diffraction_tail``).
    Returns (holes, n_cell * n_pix, pupil cells, 1), pairs cell-major, like :func:`_local_overlaps`.
    """
    n_holes, n_v = land0.shape[:2]
    lever = refracted_offset_slope(slope, gap, index)                      # dL/dt at fixed x
    kappa = wave.k * land1 / lever / (1.0 + slope * slope) ** 1.5         # (holes, cells, subs)
    memory.require(8.0 * land0.size * (n_pix + 3) * (len(wave.widths) + 6),
                   f"the wave projection ({n_pix} panel pixels x {n_v} pupil cells per pinhole)")
    # ---- the panel edges that matter, in hole coordinates: box | emitting edges | box ----
    pix = px_lo[:, None] + np.arange(n_pix)
    if half_emit * 2 < p:
        emit = np.stack([pix * p + p / 2 - half_emit, pix * p + p / 2 + half_emit], axis=2).reshape(n_holes, -1)
        lo_i, hi_i = np.arange(1, 2 * n_pix, 2), np.arange(2, 2 * n_pix + 1, 2)
    else:                                                                  # pixels tile: shared edges
        emit = np.concatenate([pix * p, (pix[:, -1:] + 1) * p], axis=1)
        lo_i, hi_i = np.arange(1, n_pix + 1), np.arange(2, n_pix + 2)
    panel = np.concatenate([px_lo[:, None] * p, emit, (px_lo[:, None] + n_pix) * p], axis=1)
    edge = (panel[:, :, None, None] - land0[:, None]) / land1[:, None]     # (holes, edges, cells, subs)
    scale = kappa[:, None]

    # ---- the cut: the cell of the hole's left end, and where its right neighbour starts ----
    pos = hole_x[:, None, None] - shift                                    # perceived hole centre
    c_left = np.floor((pos - s / 2) / kp)
    cut = np.clip((c_left + 1) * kp - pos, -s / 2, s / 2)
    dc_left = (c_left - cell_lo[:, None, None]).astype(np.int64)

    # ---- potentials: the whole hole's, and its left part's (strips left of the cut, + the cut) ----
    whole = np.zeros_like(edge)
    left = np.zeros_like(edge)
    cache: dict[tuple[int, float], np.ndarray] = {}

    def potential(i: int, w: float) -> np.ndarray:                        # Psi(kappa w (X - e_i))
        if (i, w) not in cache:
            cache[(i, w)] = sinc2_potential(scale * w * (edge - wave.edges[i])) if w > 0 else 0.0
        return cache[(i, w)]

    def strip_at_edge(i: int, w0: float, w1: float) -> np.ndarray:        # a strip's potential about e_i
        return (potential(i, w0) - potential(i, w1)) / (w0 - w1)

    w0_cut, w1_cut = np.zeros_like(cut), np.zeros_like(cut)
    for j, (w0, w1) in enumerate(wave.widths):
        lo, hi = wave.edges[j], wave.edges[j + 1]
        start = strip_at_edge(j, w0, w1)
        strip = start - strip_at_edge(j + 1, w0, w1)
        whole += strip
        left += np.where((cut >= hi)[:, None], strip, 0.0)
        inside = (cut > lo) & (cut < hi)
        w0_cut, w1_cut = np.where(inside, w0, w0_cut), np.where(inside, w1, w1_cut)
        left += np.where(inside[:, None], start, 0.0)
    split = w0_cut > 0                                                     # the cut is inside the hole
    at_cut = np.where(split[:, None], sinc2_potential(scale * w0_cut[:, None] * (edge - cut[:, None]))
                      - sinc2_potential(scale * w1_cut[:, None] * (edge - cut[:, None])), 0.0)
    left -= at_cut / np.where(split, w0_cut - w1_cut, 1.0)[:, None]
    right = whole - left

    # ---- per pixel: a difference across its edges; renormalised over the box; sorted by cell ----
    out = np.zeros((n_holes, n_cell, n_pix, n_v))
    for part, length, dc in ((left, cut + s / 2, dc_left), (right, s / 2 - cut, dc_left + 1)):
        weight = (part[:, hi_i] - part[:, lo_i]) / scale                  # (holes, pixels, cells, subs)
        box = (part[:, -1] - part[:, 0]) / kappa
        weight *= np.divide(length, box, out=np.zeros_like(box), where=(length > 0) & (box > 0))[:, None]
        for c in range(n_cell):
            out[:, c] += np.where((dc == c)[:, None], weight, 0.0).mean(axis=3)
    return out.reshape(n_holes, n_cell * n_pix, n_v, 1)


def _local_overlaps(shift, land0, land1, reach, hole_x, hole_edges, cell_lo, px_lo, n_cell: int, n_pix: int,
                    kp: float, p: float, s: float, half_emit: float) -> np.ndarray:
    """:func:`_axis_table`'s overlaps, each pupil cell looping over the few cells/pixels it reaches.

    The same closed form as the thin-lens loop, evaluated per (hole, pupil cell) only on the
    cells and pixels its own sub-samples can reach (a few, where the loop over the whole box of a
    blurred, aberrated eye visits ~10 x ~5), and written into the box's (cell, pixel) slots.
    Returns (holes, n_cell * n_pix, pupil cells, hole cells), pairs cell-major.
    """
    n_holes, n_v = land0.shape[:2]
    n_h = hole_edges.size - 1
    c_lo = np.floor((hole_x[:, None] - s / 2 - shift.max(axis=1)) / kp).astype(int)       # (holes, cells)
    c_hi = np.floor((hole_x[:, None] + s / 2 - shift.min(axis=1)) / kp).astype(int)
    q_lo = np.floor((land0 - reach).min(axis=2) / p).astype(int)
    q_hi = np.floor((land0 + reach).max(axis=2) / p).astype(int)
    n_lc, n_lp = int((c_hi - c_lo).max()) + 1, int((q_hi - q_lo).max()) + 1
    memory.require(8.0 * n_holes * (n_cell + n_lc) * (n_pix + n_lp) * n_v * n_h + 40.0 * land0.size * n_h,
                   f"the aberrated projection ({n_v} virtual pupil cells x {n_cell} cells x {n_pix} pixels)")
    out = np.zeros((n_holes, n_cell + n_lc, n_pix + n_lp, n_v, n_h))   # pads take the (zero) overshoot
    hole_i, cell_i = np.arange(n_holes)[:, None], np.arange(n_v)[None, :]
    for dq in range(n_lp):
        pix = q_lo + dq                                                  # (holes, cells)
        pix_lo = ((pix * p + p / 2 - half_emit)[..., None] - land0) / land1  # (holes, cells, subs)
        pix_hi = ((pix * p + p / 2 + half_emit)[..., None] - land0) / land1
        for dc in range(n_lc):
            cell = c_lo + dc
            seen_lo = (cell * kp - hole_x[:, None])[..., None] + shift
            lo = np.maximum(np.maximum(seen_lo, pix_lo)[..., None], hole_edges[:-1])
            hi = np.minimum(np.minimum(seen_lo + kp, pix_hi)[..., None], hole_edges[1:])
            out[hole_i, cell - cell_lo[:, None], pix - px_lo[:, None], cell_i] = np.maximum(hi - lo, 0.0).mean(axis=2)
    return out[:, :n_cell, :n_pix].reshape(n_holes, n_cell * n_pix, n_v, n_h)


def _blocked_product(fy: np.ndarray, inner: np.ndarray, n_blocks: int, dtype) -> tuple[np.ndarray, np.ndarray]:
    """``fy @ inner`` for blocked tables, one block column of the pupil at a time.

    The rows of ``inner = W^T fx^T`` of block column b only reach the x pairs that b's pupil
    columns see (a few blocks each), and ``fy``'s columns of b are sparse; the x pairs are
    reordered by which blocks see them, so each block's partial product adds into a few
    contiguous column ranges (the blocks in a fixed order: the sums do not depend on threads).

    Returns
    -------
    (y pairs, x pairs) weights with the x pairs in the new order, and each x pair's position.
    """
    span = fy.shape[1] // n_blocks
    seen = (inner.reshape(n_blocks, span, -1) != 0).any(axis=1)                  # (blocks, x pairs)
    order = np.lexsort(seen[::-1])                                               # block 0's bit most significant
    inner, seen = inner[:, order], seen[:, order]
    out = np.zeros((fy.shape[0], inner.shape[1]), dtype=dtype)
    for b in range(n_blocks):
        cols = np.flatnonzero(seen[b])
        if cols.size == 0:
            continue
        part = sp.csr_matrix(fy[:, b * span:(b + 1) * span]) @ inner[b * span:(b + 1) * span, cols]
        cut = np.flatnonzero(np.diff(cols) > 1) + 1                              # contiguous runs of cols
        for lo, hi in zip(np.r_[0, cut], np.r_[cut, cols.size]):
            out[:, cols[lo]:cols[lo] + hi - lo] += part[:, lo:hi]
    position = np.empty_like(order)
    position[order] = np.arange(order.size)
    return out, position


def _group_size(table: _AxisTable, n_cells: int) -> int:
    """The most (hole, pair) entries landing in one cell: the width of :func:`_group_by_cell`."""
    cells = table.cell[table.valid]
    return max(int(np.bincount(cells, minlength=n_cells).max()), 1) if cells.size else 1


def _group_by_cell(table: _AxisTable, n_cells: int) -> np.ndarray:
    """(cells, G) flat indices of the (hole, pair) entries landing in each cell; -1 pads."""
    flat = np.flatnonzero(table.valid.ravel())
    cell = table.cell.ravel()[flat]
    order = np.argsort(cell, kind="stable")
    flat, cell = flat[order], cell[order]
    counts = np.bincount(cell, minlength=n_cells)
    start = np.concatenate([[0], np.cumsum(counts)[:-1]])
    rank = np.arange(flat.size) - start[cell]
    grouped = np.full((n_cells, max(int(counts.max()), 1)), -1, dtype=np.int32)
    grouped[cell, rank] = flat
    return grouped


_THREADS = max(1, min(os.cpu_count() or 1, 8))
_POOL = ThreadPoolExecutor(_THREADS) if _THREADS > 1 else None


def _row_blocks(matrix: sp.csr_matrix) -> list[sp.csr_matrix]:
    """Split a CSR matrix into one row block per core (SciPy's products release the GIL)."""
    cuts = np.searchsorted(matrix.indptr, np.linspace(0, matrix.nnz, _THREADS + 1))
    cuts = np.clip(cuts, 0, matrix.shape[0])
    cuts[0], cuts[-1] = 0, matrix.shape[0]
    blocks = []
    for a, b in zip(cuts[:-1], cuts[1:]):                # views into the matrix, no copies
        lo, hi = matrix.indptr[a], matrix.indptr[b]
        blocks.append(sp.csr_matrix((matrix.data[lo:hi], matrix.indices[lo:hi],
                                     matrix.indptr[a:b + 1] - lo), shape=(b - a, matrix.shape[1]),
                                    copy=False))
    return blocks


def _product(blocks: list[sp.csr_matrix], x: np.ndarray) -> np.ndarray:
    """Row-blocked sparse product, the blocks on parallel threads."""
    if _POOL is None or len(blocks) == 1:
        return np.concatenate([b @ x for b in blocks])
    return np.concatenate(list(_POOL.map(lambda b: b @ x, blocks)))


def _assemble(cfg: DisplayConfig, quad: Quadrature, tx: _AxisTable, ty: _AxisTable, weight: np.ndarray,
              hole_weight: np.ndarray, extra_x, block, dtype) -> sp.csr_matrix:
    """The explicit CSR matrix: one row per cell, entries grouped by the cell's x and y pairs."""
    h, w = cfg.lightfield_height, cfg.lightfield_width
    entries = float(h * w) * _group_size(tx, w) * _group_size(ty, h)
    inner_size = float(ty.length[0, 0].size) * tx.valid.size      # W^T fx^T, dense (+ fy, sparse)
    pairs = 4.0 * tx.valid.size * ty.valid.size * (1 if extra_x is None else 2)  # + a block's part
    memory.require(pairs + 40.0 * entries + 4.0 * inner_size + 12.0 * ty.length.size,
                   f"the projection matrix ({entries:.3g} non-zeros for {h}x{w} cells)")
    fx = tx.length.reshape(tx.valid.size, -1).astype(dtype)
    fy = ty.length.reshape(ty.valid.size, -1).astype(dtype)
    # (y pairs, x pairs) = fy W^T fx^T as sparse x dense products, not BLAS GEMMs: SciPy sums
    # each entry over the non-zeros in index order, so the weights (and every result built on
    # them) are bit-identical whatever the BLAS, its thread count or the CPU it picked kernels
    # for. OpenBLAS's float32 GEMM is not: its AVX2 kernels round differently with 1 thread (a
    # Dask worker: OPENBLAS_NUM_THREADS=1) and with several (tests/test_sweep.py). fy is sparse
    # (a pair is seen from few pupil cells), so this is as fast as the GEMM.
    if extra_x is None:
        inner = sp.csr_matrix(weight.T.astype(dtype)) @ np.ascontiguousarray(fx.T)
        pair_weight = sp.csr_matrix(fy) @ inner
    else:                                # each pupil cell's weight between its two virtual cells
        weight_t = _block_weight(weight, block, quad.pupil_cells, extra_x.shape[0], hole_weight.shape[0])
        inner = weight_t.astype(dtype) @ np.ascontiguousarray(fx.T)
        pair_weight, x_position = _blocked_product(fy, inner, extra_x.shape[0], dtype)

    # ---- assemble CSR: one row per cell, entries grouped by the cell's x and y pairs ----
    gx, gy = _group_by_cell(tx, w), _group_by_cell(ty, h)        # -1 pads -> zero weight
    padded = np.pad(pair_weight, ((0, 1), (0, 1)))
    nx = np.int32(padded.shape[1])
    px = gx if extra_x is None else np.where(gx >= 0, x_position[gx], -1).astype(np.int32)
    data = np.take(padded, gy[:, None, :, None] * nx + px[None, :, None, :])  # (h, w, Gy, Gx)
    col_x = np.append(tx.pixel.ravel(), 0).astype(np.int32)[gx]
    col_y = np.append(ty.pixel.ravel(), 0).astype(np.int32)[gy] * np.int32(cfg.panel.width_px)
    cols = col_y[:, None, :, None] + col_x[None, :, None, :]
    indptr = np.arange(h * w + 1, dtype=np.int32) * np.int32(gx.shape[1] * gy.shape[1])
    n_px = cfg.panel.width_px * cfg.panel.height_px
    matrix = sp.csr_matrix((data.ravel(), cols.ravel(), indptr), shape=(h * w, n_px))
    matrix.eliminate_zeros()
    return matrix



def kronecker_nnz_bound(ay_indptr: np.ndarray, ax_indptr: np.ndarray, h: int, w: int) -> int:
    """sum_r nnz(Ay_r) nnz(Ax_r), an upper bound on the explicit matrix's non-zeros, from the stacked
    factors' CSR row pointers (R blocks of h and of w rows). In int64: SciPy's int32 pointers
    overflow in the product from a 2560^2-pixel panel on (the tablet's wave operator)."""
    nnz_y = np.diff(np.asarray(ay_indptr)[::h]).astype(np.int64)
    nnz_x = np.diff(np.asarray(ax_indptr)[::w]).astype(np.int64)
    return int(np.dot(nnz_y, nnz_x))


class _KroneckerTerms:
    """The operator as ``P = sum_r Ay_r (x) Ax_r``: per-axis 1-D operators, for a separable light field.

    With square holes and no x-y coupling in the eye, ``pair_weight = fy W fx^T`` (pupil-cell
    weights W) factorises over the rows of W: grouping equal rows (a disk's rows pair up by its
    symmetry: 16 groups for 32 cells), term r has ``Ay_r`` = the y table summed over its group's
    pupil rows and ``Ax_r`` = the x table weighted by the group's row of W. Exact (no rank
    truncation); ``P l = sum_r Ay_r L Ax_r^T`` costs ``R (nnz(Ay) W_px + nnz(Ax) h)`` instead of the
    explicit matrix's non-zeros, which diffraction makes dense across each cell's blur (every
    pixel a cell's blur covers reaches it through some view).
    """

    def __init__(self, tx: _AxisTable, ty: _AxisTable, weight: np.ndarray, cfg: DisplayConfig, dtype):
        h, w = cfg.lightfield_height, cfg.lightfield_width
        self.shape_y, self.shape_x = (h, cfg.panel.height_px), (w, cfg.panel.width_px)
        rows, group = np.unique(weight.T, axis=0, return_inverse=True)           # (y inner, x inner)
        members = (group.reshape(-1)[:, None] == np.arange(rows.shape[0])[None, :]).astype(float)
        self.terms = rows.shape[0]
        # sparse x dense, summed in index order: bit-identical whatever the BLAS or its threads
        ay = sp.csr_matrix(ty.length.reshape(ty.valid.size, -1)) @ members     # (y pairs, R)
        ax = sp.csr_matrix(tx.length.reshape(tx.valid.size, -1)) @ rows.T       # (x pairs, R)
        self.ay = self._stack(ay, ty, self.shape_y, dtype)                     # (R h, H_px)
        self.ax = self._stack(ax, tx, self.shape_x, dtype)                     # (R w, W_px)
        self.nnz_bound = kronecker_nnz_bound(self.ay.indptr, self.ax.indptr, h, w)
        ax_cat = sp.hstack([self.ax[r * w:(r + 1) * w] for r in range(self.terms)], format="csr")
        self._apply = (_row_blocks(self.ay), _row_blocks(ax_cat))                 # Ay, [Ax_1 ... Ax_R]
        self._adjoint = (_row_blocks(ax_cat.T.tocsr()), _row_blocks(self.ay.T.tocsr()))  # [Ax_r^T], [Ay_r^T]

    def _stack(self, values: np.ndarray, table: _AxisTable, shape: tuple[int, int], dtype) -> sp.csr_matrix:
        """The R 1-D operators stacked: row ``r * cells + cell``, column the pixel, duplicates summed."""
        keep = table.valid.ravel()
        cell, pixel = table.cell.ravel()[keep], table.pixel.ravel()[keep]
        r = np.repeat(np.arange(self.terms), keep.sum())
        out = sp.csr_matrix((values[keep].T.ravel().astype(dtype), (r * shape[0] + np.tile(cell, self.terms),
                                                                   np.tile(pixel, self.terms))),
                            shape=(self.terms * shape[0], shape[1]))
        out.sum_duplicates()
        out.eliminate_zeros()
        return out

    def apply(self, pattern: np.ndarray) -> np.ndarray:
        """(H_px, W_px, C) -> (h, w, C): ``sum_r Ay_r L Ax_r^T``."""
        (h, n_y), (w, n_x), c = self.shape_y, self.shape_x, pattern.shape[2]
        t = _product(self._apply[0], pattern.reshape(n_y, n_x * c))                # (R h, W_px C): Ay_r L
        t = t.reshape(self.terms, h, n_x, c).transpose(0, 2, 1, 3).reshape(self.terms * n_x, h * c)
        return _product(self._apply[1], t).reshape(w, h, c).transpose(1, 0, 2)     # sum_r Ax_r (Ay_r L)^T

    def adjoint(self, perceived: np.ndarray) -> np.ndarray:
        """(h, w, C) -> (H_px, W_px, C): ``sum_r Ay_r^T Y Ax_r``."""
        (h, n_y), (w, n_x), c = self.shape_y, self.shape_x, perceived.shape[2]
        z = _product(self._adjoint[0], np.ascontiguousarray(perceived.transpose(1, 0, 2)).reshape(w, h * c))
        z = z.reshape(self.terms, n_x, h, c).transpose(0, 2, 1, 3).reshape(self.terms * h, n_x * c)  # Y Ax_r
        return _product(self._adjoint[1], z).reshape(n_y, n_x, c)

    def explicit(self) -> sp.csr_matrix:
        """``sum_r kron(Ay_r, Ax_r)`` as one CSR matrix (cells row-major, pixels row-major)."""
        (h, _), (w, _) = self.shape_y, self.shape_x
        memory.require(24.0 * self.nnz_bound,
                       f"the explicit wave projection matrix (up to {self.nnz_bound:.3g} non-zeros)")
        out = None
        for r in range(self.terms):
            part = sp.kron(self.ay[r * h:(r + 1) * h], self.ax[r * w:(r + 1) * w], format="csr")
            out = part if out is None else out + part
        return out


class LightFieldProjection:
    """The analytic projection P from a panel pattern to the perceived image.

    ========== ========================================================= ==========
    parameter  meaning                                                    default
    ========== ========================================================= ==========
    cfg        :class:`~vcsim.config.DisplayConfig` (display + eye)       required
    quadrature :class:`Quadrature` (pupil/hole integration resolution)    Quadrature()
    dtype      float type of the stored matrix (float32 for speed)        float32
    ========== ========================================================= ==========

    ``apply`` maps (k h, k w[, C]) patterns to (h, w[, C]) perceived images, ``adjoint`` back;
    ``matrix`` is the explicit (h w) x (k h k w) scipy.sparse CSR matrix (row-major pixels; for
    the wave model built on first use from its Kronecker terms). ``wave`` is None for geometric
    optics, else the diffraction model's inputs.
    ``eye`` is None for the thin lens (``eye.model = "thin-lens"``, the original code path), else
    the :class:`ReducedEye` integrated (its ``describe()`` says what the reduction keeps).
    """

    def __init__(self, cfg: DisplayConfig, quadrature: Quadrature | None = None,
                 dtype=np.float32):
        self.cfg = cfg
        self.quadrature = quad = quadrature or Quadrature()
        self.perceived_shape = (cfg.lightfield_height, cfg.lightfield_width)
        self.pattern_shape = (cfg.panel.height_px, cfg.panel.width_px)
        h, w = self.perceived_shape
        # the eye: the thin lens as it always was, any other model in its isoplanatic reduced form
        self.eye = red = None if cfg.eye.model == "thin-lens" else reduced_eye(cfg.eye)
        require_memory(cfg)

        # ---- hole and pupil integration weights (exact disk/rectangle overlaps) ----
        s, a = cfg.mask.pinhole_size_mm, cfg.eye.pupil_mm
        if cfg.mask.pinhole_shape == "square":
            hole_edges = np.array([-s / 2, s / 2])
            hole_weight = np.ones((1, 1))
        else:
            hole_edges = np.linspace(-s / 2, s / 2, quad.hole_cells + 1)
            du = hole_edges[1] - hole_edges[0]
            hole_weight = disk_rect_area(s / 2, hole_edges[:-1, None], hole_edges[1:, None],
                                         hole_edges[None, :-1], hole_edges[None, 1:]) / du**2
        pupil_edges = np.linspace(-a / 2, a / 2, quad.pupil_cells + 1)
        pupil_weight = disk_rect_area(a / 2, pupil_edges[:-1, None], pupil_edges[1:, None],
                                      pupil_edges[None, :-1], pupil_edges[None, 1:])
        norm = math.pi * a * a / 4 * pinhole_area_mm2(cfg.mask) * cfg.panel.fill_factor
        weight = np.kron(pupil_weight, hole_weight) / norm           # (x inner, y inner)

        # ---- the aberration's x-y coupling: per-block displacements (virtual pupil cells) ----
        beta_x = beta_y = extra_x = extra_y = block = None
        if red is not None:
            beta_x, beta_y = red.beta
            if red.residual is not None:
                n_blocks = max(1, min(quad.aberration_cells, quad.pupil_cells))
                memory.require(3 * 8.0 * quad.pupil_cells**2 * quad.subsamples * max(4, n_blocks),
                               f"the aberration's displacements on a {quad.pupil_cells}^2 pupil grid")
                extra_x, extra_y, block = _aberration_shifts(red, cfg, quad, pupil_weight)

        # ---- per-axis overlaps; y runs downwards (row index), so the eye's y flips ----
        self.wave = wave = _Wave.of(cfg, quad)
        tx = _axis_table(cfg, cfg.panel.width_px, cfg.eye.offset_x_mm, quad, hole_edges, beta_x, extra_x, wave)
        ty = _axis_table(cfg, cfg.panel.height_px, -cfg.eye.offset_y_mm, quad, hole_edges, beta_y, extra_y, wave)
        if wave is not None and extra_x is None:   # the diffracted operator: a sum of Kronecker products
            self._terms = _KroneckerTerms(tx, ty, weight, cfg, dtype)
            self._matrix = None
            seen = self._terms.nnz_bound > 0
        else:
            self._terms = None
            self._matrix = _assemble(cfg, quad, tx, ty, weight, hole_weight, extra_x, block, dtype)
            self._blocks = _row_blocks(self._matrix)
            self._blocks_t = _row_blocks(self._matrix.T.tocsr())
            seen = self._matrix.nnz > 0
        if not seen:
            raise VcsimError(f"the eye sees none of the display: no ray from the {cfg.eye.pupil_mm:g} mm pupil at "
                             f"({cfg.eye.offset_x_mm:g}, {cfg.eye.offset_y_mm:g}) mm through a pinhole reaches "
                             f"the {cfg.width_mm:g} x {cfg.height_mm:g} mm panel")

    # ---- operator interface ---------------------------------------------------------------
    @property
    def matrix(self) -> sp.csr_matrix:
        """The explicit (h w) x (k h k w) CSR matrix (for the wave model built on first use)."""
        if self._matrix is None:
            self._matrix = self._terms.explicit()
        return self._matrix

    @property
    def stored_values(self) -> int:
        """Values the operator holds: the matrix's non-zeros, or its Kronecker factors' (wave model)."""
        if self._terms is not None:
            return int(self._terms.ay.nnz + self._terms.ax.nnz)
        return int(self._matrix.nnz)

    @property
    def dtype(self):
        return (self._terms.ay if self._matrix is None else self._matrix).dtype

    def _flat(self, image: np.ndarray, shape: tuple[int, int], what: str) -> np.ndarray:
        image = np.asarray(image)
        if image.shape[:2] != shape or image.ndim not in (2, 3):
            raise VcsimError(f"{what} must be {shape[1]}x{shape[0]} (w x h), got "
                             f"{image.shape[1] if image.ndim > 1 else '?'}x{image.shape[0]}")
        return image.reshape(shape[0] * shape[1], -1).astype(self.dtype, copy=False)

    def apply(self, pattern: np.ndarray) -> np.ndarray:
        """Perceived image P l of a panel pattern (linear radiance)."""
        flat = self._flat(pattern, self.pattern_shape, "pattern")
        if self._terms is not None:
            out = self._terms.apply(flat.reshape(self.pattern_shape + (-1,)))
        else:
            out = _product(self._blocks, flat)
        return out.reshape(self.perceived_shape + np.shape(pattern)[2:])

    def adjoint(self, perceived: np.ndarray) -> np.ndarray:
        """P^T y: back-projection of a perceived-image-shaped array onto the panel."""
        flat = self._flat(perceived, self.perceived_shape, "perceived image")
        if self._terms is not None:
            out = self._terms.adjoint(flat.reshape(self.perceived_shape + (-1,)))
        else:
            out = _product(self._blocks_t, flat)
        return out.reshape(self.pattern_shape + np.shape(perceived)[2:])

    def column_sums(self) -> np.ndarray:
        """P^T 1 as a pattern-shaped array: each pixel's total weight in the perceived image."""
        return self.adjoint(np.ones(self.perceived_shape, dtype=self.dtype))

    def sparse(self) -> sp.csr_matrix:
        """The explicit matrix in canonical float64 CSR form (duplicates summed, sorted)."""
        out = self.matrix.astype(np.float64)
        out.sum_duplicates()
        return out

    def interior(self) -> np.ndarray:
        """Boolean (h, w) mask of the interior cells (:func:`interior_cells`)."""
        return interior_cells(self.cfg, self.quadrature)


def require_memory(cfg: DisplayConfig) -> None:
    """Refuse (one line, before any work) a projection whose matrix cannot fit in memory.

    A lower bound: each of the h w cells sees at least (blur / pinhole pitch)^2 pinholes, 40 bytes
    per non-zero while it is assembled (the exact per-axis estimates follow in the build). With
    the wave model and an eye that couples x and y the matrix is assembled explicitly and is
    dense across the blur: each cell reaches every one of the (blur / pixel pitch)^2 pixels.
    """
    h, w = cfg.lightfield_height, cfg.lightfield_width
    red = None if cfg.eye.model == "thin-lens" else reduced_eye(cfg.eye)
    blur_mm = circle_of_confusion_mm(cfg.eye) if red is None else 2 * max(red.blur_radius_mm)
    dense = cfg.optics.diffraction == "wave" and red is not None and red.residual is not None
    pitch, what = (cfg.panel.pitch_mm, "pixels (wave optics, an eye coupling x and y: dense)") if dense else \
        (cfg.pinhole_pitch_mm, "pinholes")
    blur = max(1.0, blur_mm / pitch)
    memory.require(40.0 * h * w * blur**2,
                   f"the projection matrix (at least {h * w * blur**2:.3g} non-zeros: {w}x{h} cells, "
                   f"each blurred over {blur:.3g}^2 {what})")


def interior_cells(cfg: DisplayConfig, quadrature: Quadrature | None = None) -> np.ndarray:
    """Boolean (h, w) mask of cells farther than the blur radius from the display edge.

    The margin adds the largest chief-ray landing offset (rays from edge pinholes can land
    beyond the panel), one pinhole pitch and, for the wave model, the reach of the kept
    diffraction kernel on the panel (:class:`_Wave`). All-ones patterns give 1 exactly here. The
    blur radius is the thin lens's ``a |1 - d_o/d_f| / 2``; for another eye model, per axis, that
    of its :class:`ReducedEye` (astigmatic lens plus the aberration's largest landing offset).
    """
    kp = cfg.pinhole_pitch_mm
    half = np.array([cfg.width_mm, cfg.height_mm]) / 2
    eye = np.array([cfg.eye.offset_x_mm, cfg.eye.offset_y_mm])
    reach = (half + np.abs(eye) + cfg.eye.pupil_mm / 2) / cfg.eye.distance_mm
    landing = refracted_offset(reach, cfg.spacer.gap_mm, cfg.spacer.index).max()
    wave = _Wave.of(cfg, quadrature or Quadrature())
    landing += 0.0 if wave is None else wave.reach_mm(cfg)
    if cfg.eye.model == "thin-lens":
        margin_x = margin_y = circle_of_confusion_mm(cfg.eye) / 2 + landing + kp
    else:
        blur_x, blur_y = reduced_eye(cfg.eye).blur_radius_mm
        margin_x, margin_y = blur_x + landing + kp, blur_y + landing + kp
    h, w = cfg.lightfield_height, cfg.lightfield_width
    x = (np.arange(w) + 0.5) * kp
    y = (np.arange(h) + 0.5) * kp
    ok_x = (x > margin_x) & (x < w * kp - margin_x)
    ok_y = (y > margin_y) & (y < h * kp - margin_y)
    return ok_y[:, None] & ok_x[None, :]


def row_operator(cfg: DisplayConfig, quadrature: Quadrature | None = None) -> sp.csr_matrix:
    """The 1-D operator of one display row, for a square pupil (side ``eye.pupil_mm``): (w, W_px).

    With square holes and a square pupil the light field separates exactly, P = P_y (x) P_x, and
    this is P_x: the x table of :class:`LightFieldProjection` (same quadrature, same wave model)
    with every pupil column weighted alike, normalised so an all-ones row gives 1 in the interior.
    A thin-lens eye only (a wavefront couples the axes). Cheap: the tests compare it with a
    brute-force 1-D diffraction simulation of a whole display row.
    """
    if cfg.eye.model != "thin-lens" or cfg.mask.pinhole_shape != "square":
        raise VcsimError("the row operator is the separable case: a thin-lens eye and square pinholes")
    quad = quadrature or Quadrature()
    s = cfg.mask.pinhole_size_mm
    table = _axis_table(cfg, cfg.panel.width_px, cfg.eye.offset_x_mm, quad, np.array([-s / 2, s / 2]),
                        wave=_Wave.of(cfg, quad))
    weight = (cfg.eye.pupil_mm / quad.pupil_cells) / (cfg.eye.pupil_mm * s * math.sqrt(cfg.panel.fill_factor))
    keep = table.valid.ravel()
    values = table.length.reshape(table.valid.size, -1).sum(axis=1)[keep] * weight
    out = sp.csr_matrix((values, (table.cell.ravel()[keep], table.pixel.ravel()[keep])),
                        shape=(cfg.lightfield_width, cfg.panel.width_px))
    out.sum_duplicates()
    return out


MIN_JUDGED_CELLS = 3   # SSIM's smallest window


def judged_cells(source) -> np.ndarray:
    """The cells every metric is computed on: the interior, checked to be large enough to judge.

    Parameters
    ----------
    source : LightFieldProjection, StackedProjection or DisplayConfig
        An operator (its ``interior()``) or a configuration (:func:`interior_cells`).

    Returns
    -------
    (h, w) bool array. A display whose interior is narrower than :data:`MIN_JUDGED_CELLS` on a
    side (too small for its blur) is refused with a one-line :class:`VcsimError`.
    """
    mask = source.interior() if hasattr(source, "interior") else interior_cells(source)
    rows, cols = int(mask.any(axis=1).sum()), int(mask.any(axis=0).sum())
    if min(rows, cols) < MIN_JUDGED_CELLS:
        shape = mask.shape
        raise VcsimError(f"the display's interior (cells farther than the blur radius from its edges) is "
                         f"{cols}x{rows} of its {shape[1]}x{shape[0]} cells, too small to judge (at least "
                         f"{MIN_JUDGED_CELLS}x{MIN_JUDGED_CELLS}): use a larger panel or less defocus")
    return mask
