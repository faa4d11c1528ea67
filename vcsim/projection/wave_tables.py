"""The holes' diffraction in the per-axis tables: "lands in this pixel" blurred by the hole's
Wigner distribution, per strip of the square hole, in closed form (:func:`wave_overlaps`; the
kernels are :mod:`vcsim.optics.wave`'s).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from vcsim.config import DisplayConfig
from vcsim.errors import VcsimError
from vcsim.hardware import Hardware
from vcsim.optics import (
    refracted_offset_slope,
)
from vcsim.optics.wave import sinc2_potential, strip_widths, tail_margin_mm, wavenumber_per_mm
from vcsim.projection.quadrature import Quadrature
from vcsim.util import memory


@dataclass(frozen=True)
class Wave:
    """The wave model's inputs to :func:`axis_table` (:mod:`vcsim.optics.wave`)."""

    k: float                             # wavenumber, rad / mm
    edges: np.ndarray                    # strip edges across the hole, mm (symmetric)
    widths: list                         # (w0, w1) chord widths per strip
    margin_px: int                       # pixels kept past a hole's geometric reach, each side

    @classmethod
    def of(cls, hardware: Hardware, quad: Quadrature) -> Wave | None:
        """The wave model of ``hardware``'s mask at its light's wavelength; None for geometric optics."""
        if hardware.optics == "none":
            return None
        strips = quad.diffraction_strips
        if strips < 2 or strips % 2:
            raise VcsimError(f"the wave model needs an even number of hole strips >= 2 (got {strips})")
        s, nm, spacer = hardware.mask.pinhole_size_mm, hardware.wavelength_nm, hardware.spacer
        edges = np.linspace(-s / 2, s / 2, strips + 1)
        reach = tail_margin_mm(nm, s, spacer.gap_mm / spacer.index, quad.diffraction_tail)
        return cls(wavenumber_per_mm(nm), edges, strip_widths(edges, s),
                   int(math.ceil(reach / hardware.panel.pitch_mm)))

    def reach_mm(self, cfg: DisplayConfig) -> float:
        """How far past the geometric landing the kept kernel reaches on the panel."""
        return self.margin_px * cfg.panel.pitch_mm


def wave_overlaps(shift, land0, land1, slope, gap: float, index: float, hole_x, cell_lo, px_lo, n_cell: int,
                   n_pix: int, kp: float, p: float, s: float, half_emit: float, wave: Wave) -> np.ndarray:
    """:func:`axis_table`'s weights with the hole's diffraction (:mod:`vcsim.optics.wave`).

    For each pupil sub-sample the hole splits at the one cell boundary inside it (holes are
    narrower than their pitch) into a part seen in cell ``c`` and one seen in ``c + 1``; each
    part's weight for pixel i is the second difference of the strips' kernel potentials at the
    part's ends and the pixel's emitting edges (all in hole coordinates, where the kernel's scale
    is ``kappa = k cos^3(theta) (dL/dx) / (dL/dt)``: direction sines per unit landing, mapped to
    the hole). The kernel is kept over the ``n_pix`` pixels of the hole's box and renormalised to
    the part's length there (white stays white; the dropped tail is at most ``diffraction_tail``).
    Returns (holes, n_cell * n_pix, pupil cells, 1), pairs cell-major, like :func:`local_overlaps`.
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
