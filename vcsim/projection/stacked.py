"""Stacked projections: several eyes looking at one panel, their perceived images stacked along
the rows (thesis 7.3.3, off-axis viewing and depth of field; the solve is
:func:`vcsim.solvers.stacked.solve_stacked`).

:class:`StackedProjection` is an operator with the interface the Eq. 7.4 solvers take
(:mod:`vcsim.solvers.lightfield`): ``apply`` maps a pattern to the configurations' perceived
images stacked along the rows, ``adjoint`` sums their back-projections, ``column_sums`` is the
summed preconditioner. The fast solver's step stays safe by the same argument as for one
projection: the stacked P is non-negative and P D^-1 P^T 1 = P 1.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import scipy.sparse as sp

from vcsim.config import DisplayConfig
from vcsim.errors import VcsimError
from vcsim.projection.operator import LightFieldProjection


class StackedProjection:
    """Several :class:`~vcsim.projection.LightFieldProjection` of one panel, rows stacked.

    ``perceived_shape`` is ``(n h, w)``: block ``c`` (rows ``c h ... c h + h - 1``) is what
    configuration ``c`` sees. ``cfg`` is the first configuration (the panel and mask, shared).
    """

    def __init__(self, projections: Sequence[LightFieldProjection]):
        projections = list(projections)
        if not projections:
            raise VcsimError("a stacked projection needs at least one configuration")
        first = projections[0].cfg
        for P in projections[1:]:
            if (P.cfg.panel, P.cfg.mask, P.cfg.spacer) != (first.panel, first.mask, first.spacer):
                raise VcsimError("stacked configurations must share the panel, mask and spacer "
                                 "(only the eye may differ)")
        self.projections = projections
        self.cfg = first
        self.pattern_shape = projections[0].pattern_shape
        self.block_shape = projections[0].perceived_shape
        h, w = self.block_shape
        self.perceived_shape = (len(projections) * h, w)

    def __len__(self) -> int:
        return len(self.projections)

    def split(self, perceived: np.ndarray) -> list[np.ndarray]:
        """The stacked image as one (h, w[, C]) image per configuration."""
        return list(np.asarray(perceived).reshape((len(self), self.block_shape[0]) + perceived.shape[1:]))

    def apply(self, pattern: np.ndarray) -> np.ndarray:
        """Every configuration's perceived image of ``pattern``, stacked along the rows."""
        return np.concatenate([P.apply(pattern) for P in self.projections], axis=0)

    def adjoint(self, perceived: np.ndarray) -> np.ndarray:
        """Sum over configurations of P_c^T y_c (the transpose of the stacked operator)."""
        perceived = np.asarray(perceived)
        if perceived.shape[:2] != self.perceived_shape:
            raise VcsimError(f"stacked perceived image must be {self.perceived_shape[1]}x"
                             f"{self.perceived_shape[0]} (w x h), got {perceived.shape[1]}x{perceived.shape[0]}")
        blocks = self.split(perceived)
        out = self.projections[0].adjoint(blocks[0])
        for P, block in zip(self.projections[1:], blocks[1:]):
            out += P.adjoint(block)
        return out

    def column_sums(self) -> np.ndarray:
        """P^T 1 summed over configurations (the fast solver's diagonal preconditioner)."""
        out = self.projections[0].column_sums()
        for P in self.projections[1:]:
            out += P.column_sums()
        return out

    @property
    def matrix(self) -> sp.csr_matrix:
        """The configurations' explicit matrices stacked, in their own float type (rows like the
        perceived image: block by block): what the Dr.Jit backends hold."""
        return sp.vstack([P.matrix for P in self.projections], format="csr")

    def sparse(self) -> sp.csr_matrix:
        """The explicit stacked float64 matrix (for L-BFGS-B and small checks)."""
        return sp.vstack([P.sparse() for P in self.projections], format="csr")

    def interior(self) -> np.ndarray:
        """Each configuration's interior cells, stacked like the perceived image."""
        return np.concatenate([P.interior() for P in self.projections], axis=0)


def offset_configs(cfg: DisplayConfig, offsets_x_mm: Sequence[float]) -> list[DisplayConfig]:
    """``cfg`` with the eye moved to each lateral offset (x, mm; y kept)."""
    return [cfg.replace("eye", offset_x_mm=float(x)) for x in offsets_x_mm]


def distance_configs(cfg: DisplayConfig, distances_mm: Sequence[float]) -> list[DisplayConfig]:
    """``cfg`` with the eye at each viewing distance (mm); its focus distance ``focus_mm`` is kept.

    The eye's focus is a property of the viewer (the plane it can focus on), not of where it
    sits, so moving nearer or farther changes the defocus in dioptres.
    """
    return [cfg.replace("eye", distance_mm=float(d), focus_mm=cfg.eye.focus_mm) for d in distances_mm]
