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

    ``land0``, ``land1``, ``slope``: (holes, pupil cells, subs), the panel side of each pupil
    sample; ``shift``: (virtual cells, subs), where each sample is seen -- the pupil cells once
    per block of an eye coupling x and y (block-major), whose shifts differ only in the cut: the
    strips' potentials, which depend on the panel side alone, are computed once per pupil cell.
    Returns (holes, n_cell * n_pix, virtual cells, 1), pairs cell-major, like :func:`local_overlaps`.
    """
    n_holes, n_u, n_sub = land0.shape
    blocks = shift.shape[0] // n_u
    lever = refracted_offset_slope(slope, gap, index)                      # dL/dt at fixed x
    kappa = wave.k * land1 / lever / (1.0 + slope * slope) ** 1.5         # (holes, cells, subs)
    memory.require(8.0 * n_holes * shift.size * (n_pix + 3) * (len(wave.widths) / blocks + 6),
                   f"the wave projection ({n_pix} panel pixels x {shift.shape[0]} pupil cells per pinhole)")
    # ---- the panel edges that matter, in hole coordinates: box | emitting edges | box ----
    pix = px_lo[:, None] + np.arange(n_pix)
    if half_emit * 2 < p:
        emit = np.stack([pix * p + p / 2 - half_emit, pix * p + p / 2 + half_emit], axis=2).reshape(n_holes, -1)
        lo_i, hi_i = slice(1, 2 * n_pix, 2), slice(2, 2 * n_pix + 1, 2)
    else:                                                                  # pixels tile: shared edges
        emit = np.concatenate([pix * p, (pix[:, -1:] + 1) * p], axis=1)
        lo_i, hi_i = slice(1, n_pix + 1), slice(2, n_pix + 2)
    panel = np.concatenate([px_lo[:, None] * p, emit, (px_lo[:, None] + n_pix) * p], axis=1)
    edge = ((panel[:, :, None, None] - land0[:, None]) / land1[:, None])[:, :, None]  # (holes, edges, 1, cells, subs)
    scale = kappa[:, None, None]

    # ---- the cut: the cell of the hole's left end, and where its right neighbour starts ----
    pos = (hole_x[:, None, None] - shift).reshape(n_holes, blocks, n_u, n_sub)      # perceived hole centre
    c_left = np.floor((pos - s / 2) / kp)
    cut = np.clip((c_left + 1) * kp - pos, -s / 2, s / 2)
    dc_left = (c_left - cell_lo[:, None, None, None]).astype(np.int64)

    choices, whole = _strip_potentials(edge, scale, wave)

    # ---- the samples whose hole the cut splits between two cells (the others see it whole in one) ----
    split = (cut > -s / 2) & (cut < s / 2)
    hole, block, cell, sub = np.nonzero(split)
    at = cut[split]
    strip = np.searchsorted(wave.edges[1:], at, side="right")             # strips wholly left of the cut
    inside = at > wave.edges[strip]                                        # not on a strip's edge
    left = np.stack(choices)[2 * strip + inside, hole, :, 0, cell, sub]   # (samples, edges)
    w0_cut, w1_cut = np.array(wave.widths)[strip].T
    from_cut = edge[hole, :, 0, cell, sub] - at[:, None]
    at_scale = kappa[hole, cell, sub]
    left -= np.where(inside[:, None], sinc2_potential(at_scale[:, None] * w0_cut[:, None] * from_cut)
                     - sinc2_potential(at_scale[:, None] * w1_cut[:, None] * from_cut), 0.0) \
        / (w0_cut - w1_cut)[:, None]
    right = whole[hole, :, 0, cell, sub] - left

    # ---- per pixel, each sample's two parts (one cell each), averaged over the sub-samples ----
    seen_whole = _per_pixel(whole, s, kappa[:, None], lo_i, hi_i)          # (holes, pixels, 1, cells, subs)
    out = np.zeros((n_holes, n_cell, n_pix) + cut.shape[1:3])
    slots = np.ix_(np.arange(n_holes), np.arange(blocks), np.arange(n_u))
    for part, length, dc, all_here in ((left, at + s / 2, dc_left, cut >= s / 2),
                                       (right, s / 2 - at, dc_left + 1, cut <= -s / 2)):
        weight = np.where(all_here[:, None], seen_whole, 0.0)             # (holes, pixels, blocks, cells, subs)
        weight[hole, :, block, cell, sub] = _per_pixel(part, length, at_scale, lo_i, hi_i)
        _add_by_cell(out, weight, dc, slots)
    return out.reshape(n_holes, n_cell * n_pix, blocks * n_u, 1)


def _add_by_cell(out: np.ndarray, weight: np.ndarray, dc: np.ndarray, slots) -> None:
    """Add each pupil cell's sub-sample mean of ``weight`` (holes, pixels, blocks, cells, subs) to
    ``out`` (holes, box cells, pixels, blocks, cells) at the box cell ``dc`` of each sub-sample (cells
    outside the box dropped). Most pupil cells' sub-samples are seen in one cell: their plain mean;
    the few whose sub-samples straddle two, each cell's share on those alone."""
    n_cell = out.shape[1]
    first, last = dc.min(axis=3), dc.max(axis=3)                           # (holes, blocks, cells)
    inside = lambda c: (c >= 0) & (c < n_cell)  # noqa: E731
    one = (first == last) & inside(first)
    out[slots[0], np.clip(first, 0, n_cell - 1), :, slots[1], slots[2]] += \
        np.where(one[:, None], weight.mean(axis=4), 0.0).transpose(0, 2, 3, 1)
    h, b, u = np.nonzero(first != last)
    if h.size == 0:
        return
    straddling, cells = weight[h, :, b, u, :], dc[h, b, u, :]              # (m, pixels, subs), (m, subs)
    for c in range(int((last - first).max()) + 1):
        target = first[h, b, u] + c
        kept = (cells == target[:, None]) & inside(target)[:, None]
        out[h, np.clip(target, 0, n_cell - 1), :, b, u] += np.where(kept[:, None, :], straddling, 0.0).mean(axis=2)


def _per_pixel(part: np.ndarray, length, kappa: np.ndarray, lo_i: slice, hi_i: slice) -> np.ndarray:
    """A part's weight per pixel, from its potentials at the edges (axis 1: box | pixel edges | box):
    a difference across each pixel's edges, renormalised to the part's ``length`` over the box."""
    weight = (part[:, hi_i] - part[:, lo_i]) / kappa[:, None]
    box = (part[:, -1] - part[:, 0]) / kappa
    weight *= np.divide(length, box, out=np.zeros_like(box), where=(length > 0) & (box > 0))[:, None]
    return weight


def _strip_potentials(edge: np.ndarray, scale: np.ndarray, wave: Wave) -> tuple[list, np.ndarray]:
    """Per pupil cell, at the box and pixel edges: the whole hole's potential, and for a cut in
    strip j the left part's before the cut's own term -- strips 0..j-1 whole (choice 2j) and strip
    j from its start (choice 2j + 1)."""
    cache: dict[tuple[int, float], np.ndarray] = {}

    def potential(i: int, w: float) -> np.ndarray:                        # Psi(kappa w (X - e_i))
        if (i, w) not in cache:
            cache[(i, w)] = sinc2_potential(scale * w * (edge - wave.edges[i])) if w > 0 else 0.0
        return cache[(i, w)]

    def strip_at_edge(i: int, w0: float, w1: float) -> np.ndarray:        # a strip's potential about e_i
        return (potential(i, w0) - potential(i, w1)) / (w0 - w1)

    before = np.zeros_like(edge)
    choices = []
    for j, (w0, w1) in enumerate(wave.widths):
        start = strip_at_edge(j, w0, w1)
        choices += [before, before + start]
        before = before + (start - strip_at_edge(j + 1, w0, w1))
    return choices, before
