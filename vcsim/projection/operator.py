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

Other eye models (``eye.model``, :func:`vcsim.eyes.eye_model`): a wavefront W over the pupil
adds its slope, P = X - (A - E)(1 - d_o / d_f) + d_o grad W(A - E) (:meth:`vcsim.eyes.Eye.landing`;
the OSA orientation is handled there); the refraction in the spacer depends on the geometric ray
A -> X only. A schematic (ray-traced) eye is traced at every pinhole, its real pupil included
(:mod:`vcsim.projection.field_tables`), or, with ``eye.field = "on-axis"``, enters in its
isoplanatic reduced form, its on-axis wavefront (:class:`ReducedEye`: it ignores the field).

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

Diffraction (``[optics] diffraction = "wave"``, :mod:`vcsim.optics.wave`): each ray's "lands in
pixel" indicator becomes the pixel's emitting interval blurred by the hole's Wigner distribution
(scalar, paraxial at the hole, incoherent pixels and holes, geometric eye), per axis and per strip
of the square hole (``Quadrature.diffraction_strips``), in closed form (:func:`_wave_overlaps`).
The contract holds: all-ones gives exactly 1 in the interior (the kernel has unit mass and its
truncated tail is renormalised), the adjoint is exact, and as lambda -> 0 the weights tend to the
geometric ones (linearly in lambda). Diffraction lets every pixel under a cell's blur reach it,
so the explicit matrix is dense across the blur; the operator is kept instead as a sum of
Kronecker products of per-axis 1-D operators (:class:`KroneckerTerms`), built in about twice the
geometric time: exact for an eye that does not couple x and y, and for one that does truncated
to ``Quadrature.coupling_tolerance`` of the pair weights (optimal in their Frobenius norm), each
cell's row rescaled to its exact sum so white stays white (:meth:`KroneckerTerms.coupled`).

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
from functools import partial

import numpy as np
import scipy.sparse as sp

from vcsim.errors import VcsimError
from vcsim.hardware import build_hardware
from vcsim.optics import (
    disk_rect_area,
    pinhole_area_mm2,
)
from vcsim.projection.assembly import KroneckerTerms, assemble, product, row_blocks
from vcsim.projection.cells import interior_cells
from vcsim.projection.field_tables import traced_matrix
from vcsim.projection.quadrature import Quadrature
from vcsim.projection.tables import aberration_shifts, axis_table, block_weight
from vcsim.projection.wave_tables import Wave
from vcsim.util import memory


class LightFieldProjection:
    """The analytic projection P from a panel pattern to the perceived image.

    ========== ========================================================= ==========
    parameter  meaning                                                    default
    ========== ========================================================= ==========
    cfg        :class:`~vcsim.config.DisplayConfig` (display + eye)       required
    quadrature :class:`Quadrature` (pupil/hole integration resolution)    Quadrature()
    dtype      float type of the stored matrix (float32 for speed)        float32
    explicit   build the explicit matrix now; False: on first use, for   True
               an operator that factorises per axis (:meth:`factorised`)
    ========== ========================================================= ==========

    ``apply`` maps (k h, k w[, C]) patterns to (h, w[, C]) perceived images, ``adjoint`` back;
    ``matrix`` is the explicit (h w) x (k h k w) scipy.sparse CSR matrix (row-major pixels; for
    the wave model built on first use from its Kronecker terms). ``wave`` is None for geometric
    optics, else the diffraction model's inputs.
    ``eye`` is None for the thin lens (``eye.model = "thin-lens"``, the original code path), else
    the :class:`ReducedEye` integrated (its ``describe()`` says what the reduction keeps); for a
    schematic eye traced across the field (``eye.field = "traced"``, the default) it is None and
    ``field`` the :class:`vcsim.eyes.field.FieldLanding` integrated (:mod:`vcsim.projection.field_tables`).
    """

    def __init__(self, source, quadrature: Quadrature | None = None, dtype=np.float32, explicit: bool = True):
        self.hardware = hardware = build_hardware(source)
        self.cfg = cfg = hardware.cfg
        self.quadrature = quad = quadrature or Quadrature()
        self.perceived_shape = (cfg.lightfield_height, cfg.lightfield_width)
        self.pattern_shape = (cfg.panel.height_px, cfg.panel.width_px)
        self._dtype = np.dtype(dtype)
        self._factors = None                     # factorised()'s terms of the geometric operator, once built
        # explicit=False: an operator that factorises per axis keeps its terms and builds the explicit
        # matrix on first use (what the numba backend's solve needs is the terms alone)
        lazy = not explicit and hardware.field_landing is None and \
            (hardware.reduced is None or hardware.reduced.residual is None)
        if not lazy:
            require_memory(hardware)
        if hardware.field_landing is not None:   # an eye followed across the field, at every pinhole
            self.eye, self.field, self.wave, self._terms = None, hardware.field_landing, None, None
            self._matrix, self._tables = traced_matrix(hardware, quad, dtype), None
            self._hold_blocks()
            return
        # the eye: the thin lens as it always was, any other model in its isoplanatic reduced form
        self.eye, self.field = hardware.reduced, None
        red = self.eye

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
                extra_x, extra_y, block = aberration_shifts(red, cfg, quad, pupil_weight)

        # ---- per-axis overlaps; y runs downwards (row index), so the eye's y flips ----
        self.wave = wave = Wave.of(hardware, quad)
        tx = axis_table(cfg, cfg.panel.width_px, cfg.eye.offset_x_mm, quad, hole_edges, beta_x, extra_x, wave)
        ty = axis_table(cfg, cfg.panel.height_px, -cfg.eye.offset_y_mm, quad, hole_edges, beta_y, extra_y, wave)
        if wave is not None:                        # the diffracted operator: a sum of Kronecker products
            self._terms = KroneckerTerms.separable(tx, ty, weight, cfg, dtype) if extra_x is None else \
                KroneckerTerms.coupled(tx, ty, block_weight(weight, block, quad.pupil_cells, extra_x.shape[0],
                                                            hole_weight.shape[0]), cfg, dtype, quad.coupling_tolerance)
            self._matrix = self._transposed = self._tables = None
            seen = self._terms.nnz_bound > 0
        else:
            self._terms, self._tables = None, (tx, ty, weight) if extra_x is None else None
            self._assemble = partial(assemble, cfg, quad, tx, ty, weight, hole_weight, extra_x, block, dtype)
            self._matrix = self._transposed = None
            if not lazy:
                self._explicit()
            seen = self._matrix.nnz > 0 if self._matrix is not None else self.factorised().nnz_bound > 0
        if not seen:
            raise VcsimError(f"the eye sees none of the display: no ray from the {cfg.eye.pupil_mm:g} mm pupil at "
                             f"({cfg.eye.offset_x_mm:g}, {cfg.eye.offset_y_mm:g}) mm through a pinhole reaches "
                             f"the {cfg.width_mm:g} x {cfg.height_mm:g} mm panel")

    def _hold_blocks(self) -> None:
        """The explicit matrix's transpose, and both in row blocks for the threaded products."""
        self._transposed = self._matrix.T.tocsr()
        self._blocks, self._blocks_t = row_blocks(self._matrix), row_blocks(self._transposed)

    def _explicit(self) -> sp.csr_matrix:
        """The geometric operator's explicit matrix, assembled now if it was deferred (``explicit=False``)."""
        if self._matrix is None:
            require_memory(self.hardware)
            self._matrix = self._assemble()
            self._hold_blocks()
        return self._matrix

    # ---- operator interface ---------------------------------------------------------------
    @property
    def matrix(self) -> sp.csr_matrix:
        """The explicit (h w) x (k h k w) CSR matrix (for the wave model, or with ``explicit=False``,
        built on first use)."""
        if self._matrix is None:
            self._matrix = self._terms.explicit() if self._terms is not None else self._explicit()
        return self._matrix

    @property
    def transposed(self) -> sp.csr_matrix:
        """The explicit matrix's transpose as CSR: the one the products use (the wave model's built on
        first use, like :attr:`matrix`)."""
        matrix = self.matrix
        if self._transposed is None:
            self._transposed = matrix.T.tocsr()
        return self._transposed

    @property
    def kronecker_terms(self):
        """The wave model's :class:`KroneckerTerms` (what ``apply`` and ``adjoint`` run), or None: an
        explicit matrix."""
        return self._terms

    def factorised(self):
        """The operator as :class:`KroneckerTerms` where it factorises per axis: the wave model's own
        terms, or for an eye that does not couple x and y under geometric optics the exact sum over
        the pupil rows (:meth:`KroneckerTerms.separable`, built on first use, the same operator as
        the explicit matrix in another order of its sums). None for an eye coupling x and y under
        geometric optics or traced across the field: only the explicit matrix holds those."""
        if self._terms is not None or self._tables is None:
            return self._terms
        if self._factors is None:
            self._factors = KroneckerTerms.separable(*self._tables, self.cfg, self.dtype)
        return self._factors

    @property
    def stored_values(self) -> int:
        """Values the operator holds: the matrix's non-zeros, or its Kronecker factors' (wave model)."""
        if self._terms is not None:
            return int(self._terms.ay.nnz + self._terms.ax.nnz)
        return int(self._explicit().nnz)

    @property
    def dtype(self):
        return self._dtype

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
            self._explicit()
            out = product(self._blocks, flat)
        return out.reshape(self.perceived_shape + np.shape(pattern)[2:])

    def adjoint(self, perceived: np.ndarray) -> np.ndarray:
        """P^T y: back-projection of a perceived-image-shaped array onto the panel."""
        flat = self._flat(perceived, self.perceived_shape, "perceived image")
        if self._terms is not None:
            out = self._terms.adjoint(flat.reshape(self.perceived_shape + (-1,)))
        else:
            self._explicit()
            out = product(self._blocks_t, flat)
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
        return interior_cells(self.hardware, self.quadrature)


def require_memory(source) -> None:
    """Refuse (one line, before any work) a projection whose matrix cannot fit in memory.

    A lower bound: each of the h w cells sees at least (blur / pinhole pitch)^2 pinholes, 40 bytes
    per non-zero while it is assembled (the exact per-axis estimates follow in the build: the
    tables', and for the wave model's explicit matrix, which only L-BFGS-B and the Dr.Jit backends
    ask for, its Kronecker terms' :meth:`KroneckerTerms.explicit`).
    ``source``: a :class:`~vcsim.hardware.Hardware` or what builds one (a configuration).
    """
    hardware = build_hardware(source)
    cfg = hardware.cfg
    h, w = cfg.lightfield_height, cfg.lightfield_width
    blur = max(1.0, 2 * max(hardware.blur_radius_mm) / cfg.pinhole_pitch_mm)
    memory.require(40.0 * h * w * blur**2,
                   f"the projection matrix (at least {h * w * blur**2:.3g} non-zeros: {w}x{h} cells, "
                   f"each blurred over {blur:.3g}^2 pinholes)")


def row_operator(source, quadrature: Quadrature | None = None) -> sp.csr_matrix:
    """The 1-D operator of one display row, for a square pupil (side ``eye.pupil_mm``): (w, W_px).

    With square holes and a square pupil the light field separates exactly, P = P_y (x) P_x, and
    this is P_x: the x table of :class:`LightFieldProjection` (same quadrature, same wave model)
    with every pupil column weighted alike, normalised so an all-ones row gives 1 in the interior.
    A thin-lens eye only (a wavefront couples the axes). Cheap: the tests compare it with a
    brute-force 1-D diffraction simulation of a whole display row.
    """
    hardware = build_hardware(source)
    cfg = hardware.cfg
    if cfg.eye.model != "thin-lens" or cfg.mask.pinhole_shape != "square":
        raise VcsimError("the row operator is the separable case: a thin-lens eye and square pinholes")
    quad = quadrature or Quadrature()
    s = cfg.mask.pinhole_size_mm
    table = axis_table(cfg, cfg.panel.width_px, cfg.eye.offset_x_mm, quad, np.array([-s / 2, s / 2]),
                        wave=Wave.of(hardware, quad))
    weight = (cfg.eye.pupil_mm / quad.pupil_cells) / (cfg.eye.pupil_mm * s * math.sqrt(cfg.panel.fill_factor))
    keep = table.valid.ravel()
    values = table.length.reshape(table.valid.size, -1).sum(axis=1)[keep] * weight
    out = sp.csr_matrix((values, (table.cell.ravel()[keep], table.pixel.ravel()[keep])),
                        shape=(cfg.lightfield_width, cfg.panel.width_px))
    out.sum_duplicates()
    return out
