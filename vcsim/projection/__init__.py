"""The analytic light-field operator P: panel pattern -> perceived image (thesis Eq. 7.4).

:class:`LightFieldProjection` (:mod:`~vcsim.projection.operator`, which documents the contract
and how it is computed) is built from per-axis overlap tables (:mod:`~vcsim.projection.tables`,
the holes' diffraction in :mod:`~vcsim.projection.wave_tables`) at a :class:`Quadrature`
(:mod:`~vcsim.projection.quadrature`), assembled into a sparse matrix or Kronecker terms
(:mod:`~vcsim.projection.assembly`); :mod:`~vcsim.projection.cells` says which cells are judged.
Several eyes on one panel are a :class:`StackedProjection` (:mod:`~vcsim.projection.stacked`), a
chromatic eye's channels a :class:`ChannelProjection` (:mod:`~vcsim.projection.channels`;
:func:`projection_for` picks); the seed's ray-sampled matrix is
:func:`~vcsim.projection.raysampled.sampled_projection`.

Usage::

    P = LightFieldProjection(load_config("ipod-touch4"))
    perceived = P.apply(pattern)          # (k h, k w[, C]) -> (h, w[, C])
"""

from vcsim.projection.cells import MIN_JUDGED_CELLS, interior_cells, judged_cells
from vcsim.projection.channels import ChannelProjection, projection_for
from vcsim.projection.operator import LightFieldProjection, require_memory, row_operator
from vcsim.projection.quadrature import Quadrature
from vcsim.projection.stacked import StackedProjection, distance_configs, offset_configs

__all__ = ["MIN_JUDGED_CELLS", "ChannelProjection", "LightFieldProjection", "Quadrature", "StackedProjection",
           "distance_configs", "interior_cells", "judged_cells", "offset_configs", "projection_for", "require_memory",
           "row_operator"]
