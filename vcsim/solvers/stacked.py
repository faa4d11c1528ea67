"""Stacked projections: one panel pattern for several viewers at once (thesis 7.3.3, off-axis).

A pattern solved for one eye is seen correctly only by that eye: another viewing distance
changes the blur kernel and the view spacing, a lateral head move shifts which pixel each
pupil point sees through each pinhole (the error is periodic in the viewing-zone period k x view
spacing). Stacking the rows of the projections of several eye configurations on the same panel,

    minimise  sum_c || (i + b) / (1 + b) - P_c l ||^2   subject to   0 <= l <= 1,

asks one pattern to serve all of them: a range of distances (extended depth of field) or of
lateral positions (off-axis viewing). Every configuration counts equally.

The stacked operator is :class:`vcsim.projection.stacked.StackedProjection`.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from vcsim.config import DisplayConfig
from vcsim.errors import VcsimError
from vcsim.images.patterns import scaled_target
from vcsim.projection import LightFieldProjection, Quadrature, StackedProjection
from vcsim.solvers.lightfield import METHODS, SolveResult


def solve_stacked(configs: Sequence[DisplayConfig | LightFieldProjection], target: np.ndarray, *,
                  bias: float = 0.0, method: str = "fast", quadrature: Quadrature | None = None,
                  progress: bool = False, **options) -> tuple[SolveResult, StackedProjection]:
    """One pattern for every configuration: Eq. 7.4 on the stacked projections.

    ``configs``: display configurations (same panel, different eyes) or projections already
    built. ``target``: the light-field-resolution image every configuration should see.
    Returns the solve (``perceived`` and ``goal`` stacked along the rows; ``objective`` the mean
    over all configurations' cells) and the stacked operator (``split`` gives each image).
    """
    if method not in METHODS:
        raise VcsimError(f"unknown method {method!r} (known: {', '.join(METHODS)})")
    projections = [c if isinstance(c, LightFieldProjection) else LightFieldProjection(c, quadrature)
                   for c in configs]
    S = StackedProjection(projections)
    goal = scaled_target(target, bias)
    if goal.shape[:2] != S.block_shape:
        h, w = S.block_shape
        raise VcsimError(f"target is {goal.shape[1]}x{goal.shape[0]} but the light field is {w}x{h}")
    stacked_goal = np.concatenate([goal] * len(S), axis=0)
    return METHODS[method](S, stacked_goal, progress=progress, **options), S
