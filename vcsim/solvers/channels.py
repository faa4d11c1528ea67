"""A chromatic eye solved channel by channel: Eq. 7.4 splits into three independent problems,
one per colour channel with that channel's operator (:class:`vcsim.projection.ChannelProjection`).
A *chromatic-blind* solve uses one operator (the eye at its reference wavelength) for all
channels; a *chromatic-aware* one the per-channel operators.
"""

from __future__ import annotations

import time

import numpy as np

from vcsim.images.patterns import as_rgb
from vcsim.projection import ChannelProjection
from vcsim.solvers.lightfield import SolveResult


def solve_channels(P: ChannelProjection, target: np.ndarray, solve_one, **options):
    """Eq. 7.4 per channel with that channel's operator; returns one RGB :class:`SolveResult`.

    ``solve_one(P_c, target_c, **options)`` solves one grey channel (:func:`vcsim.solvers.solve`).
    A grey target is the same image in every channel.
    """
    start = time.perf_counter()
    rgb = as_rgb(np.asarray(target, dtype=np.float64))
    results = [solve_one(P_c, rgb[..., c], **options) for c, P_c in enumerate(P.projections)]
    stack = {name: np.stack([getattr(r, name) for r in results], axis=2) for name in ("pattern", "perceived", "goal")}
    objective = float(np.mean((stack["perceived"] - stack["goal"]) ** 2))
    return SolveResult(stack["pattern"], stack["perceived"], stack["goal"], objective,
                       max(r.iterations for r in results), time.perf_counter() - start, results[0].method)
