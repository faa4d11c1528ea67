"""How finely the projection integrates the pupil, the round holes, a coupled aberration and
the holes' diffraction (:class:`Quadrature`).
"""

from __future__ import annotations

from dataclasses import dataclass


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
    field_node_mm    a traced eye's field nodes at most this far apart on    20
                     the display: each axis' tables are traced at rows
                     (columns) of nodes and interpolated linearly between
                     them (:mod:`vcsim.projection.field_tables`)
    field_subsamples sub-samples per pupil cell in a traced eye's tables     4
                     (8 changes its error by < 0.01 %)
    coupling_        the wave model with an eye coupling x and y: the       1e-4
    tolerance        Kronecker terms' discarded share of the pair weights
                     (relative Frobenius norm; ``KroneckerTerms.coupled``)
    ================ ====================================================== =======
    """

    pupil_cells: int = 32
    subsamples: int = 8
    hole_cells: int = 6
    aberration_cells: int = 16
    diffraction_strips: int = 4
    diffraction_tail: float = 0.02
    field_node_mm: float = 20.0
    field_subsamples: int = 4
    coupling_tolerance: float = 1e-4
