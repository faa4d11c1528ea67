"""The projection of an eye that differs across the field (:func:`traced_matrix`): a schematic eye
traced at every pinhole, its real pupil included, or a Zernike eye measured across the field (its
interpolated wavefront at every pinhole, :class:`vcsim.eyes.field.TableLanding`).

The landing of a ray now depends on the display point it comes from as well as its pupil point:
``P(A, H + u) = H + u + s(A; H)`` for a hole centred on H (:class:`vcsim.eyes.field.FieldLanding`;
within one 75 um hole the offset ``s`` is taken as constant). The per-axis tables of
:mod:`vcsim.projection.tables` stay exact in their own coordinate: the x table of hole column i
takes ``s_x`` at ``H_x`` of that column, the y table of row j ``s_y`` at ``H_y`` of that row. The
other coordinate is *interpolated*: x tables are traced at rows of field nodes ``y_b`` (every
``Quadrature.field_node_mm``), y tables at columns of nodes ``x_a``, and a pinhole between nodes
takes the tables of its two neighbouring nodes, weighted linearly (``(1 - t) T_b + t T_{b+1}``).
The weights of a pinhole (i, j) are then the bilinear sum over its four node pairs of
``Y_a[j] W_ab X_b[i]^T``, with ``W_ab`` the pupil cells' share of the real pupil seen from node
(a, b) (:meth:`~vcsim.eyes.field.FieldLanding.pupil`): the pupil's obliquity and the eye's
magnification across the field are in the weights, so white is what the exact eye makes of it.

Measured against a brute-force Monte Carlo of the exact eye on a 96 x 96-pinhole patch of the
iPod around 6 deg (``docs/projection.md``): interpolating between nodes 12.5, 20 and 40 mm apart
misses by 0.35, 0.42 and 0.84 % interior RMS (the Monte Carlo's own noise 0.26 %); the default
is 20 mm. Taking the nearest node instead needed nodes 4 mm apart for 0.3 % (on 64 x 64), 2.5x
the tables.

Each table is computed in closed form per sub-sample (:func:`hole_overlaps`): a hole cell is
narrower than a perceived cell, so it is split by at most one cell boundary and seen in two
cells, and it lands on at most a few pixels; the lengths are accumulated over the sub-samples.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import scipy.sparse as sp

from vcsim.errors import VcsimError
from vcsim.eyes.pupil import ellipse_rect_area
from vcsim.optics import disk_rect_area, pinhole_area_mm2
from vcsim.projection.assembly import blocked_product, pairs_to_csr, parallel_map
from vcsim.projection.quadrature import Quadrature
from vcsim.projection.tables import AxisTable, block_weight, panel_landing, virtual_pupil_points
from vcsim.util import memory

__all__ = ["hole_overlaps", "nodes_between", "traced_matrix"]

HOLE_CHUNK = 32        # holes per closed-form pass (bounds the dense accumulator)


def nodes_between(lo: float, hi: float, spacing: float) -> np.ndarray:
    """Evenly spaced field nodes from ``lo`` to ``hi``, at most ``spacing`` apart (at least two)."""
    return np.linspace(lo, hi, max(2, math.ceil((hi - lo) / spacing - 1e-9) + 1))


def hole_overlaps(hole_c, shift, land0, land1, box_cell, box_pix, n_cell: int, n_pix: int, kp: float, p: float,
                  half_emit: float, hole_edges: np.ndarray) -> sp.csr_matrix:
    """The per-axis overlap table of holes centred at ``hole_c`` (H,) in closed form.

    ``shift``, ``land0``, ``land1``: (H, V, m) per virtual pupil cell and sub-sample -- the hole
    point u is seen at ``hole_c + u - shift`` and lands on the panel at ``land0 + land1 u``. Row
    ``(h n_cell + c - box_cell[h]) n_pix + q - box_pix[h]`` of the result holds, for cell c and
    pixel q, the length of each hole cell seen in c and landing in q's emitting interval, per
    column ``v n_h + k`` (virtual cell v, hole cell k), averaged over the m sub-samples.
    """
    n_holes, n_v, m = shift.shape
    n_h = hole_edges.size - 1
    width = n_v * n_h
    pieces = []
    for start in range(0, n_holes, HOLE_CHUNK):
        part = slice(start, min(start + HOLE_CHUNK, n_holes))
        hc, sh, l0, l1 = hole_c[part, None, None], shift[part], land0[part], land1[part]
        holes = np.arange(sh.shape[0])[:, None, None]
        virtual = np.arange(n_v)[None, :, None]
        rows, lengths = [], []
        for k in range(n_h):
            e0, e1 = hole_edges[k], hole_edges[k + 1]
            first = np.floor((hc + e0 - sh) / kp)                       # the cell the hole cell starts in
            split = np.clip((first + 1) * kp - hc + sh, e0, e1)          # where it crosses into the next
            cell_base = (holes * n_cell + first.astype(np.int64) - box_cell[part, None, None]) * n_pix
            for dc, (s_lo, s_hi) in enumerate(((e0, split), (split, e1))):
                # the piece lands on [l0 + l1 s_lo, l0 + l1 s_hi]: from the first pixel whose emitting
                # interval reaches past its start, at most n_q pixels
                q_first = np.floor((l0 + l1 * s_lo - p / 2 - half_emit) / p) + 1
                n_q = int(np.max(np.floor((l0 + l1 * s_hi - p / 2 + half_emit) / p) - q_first)) + 1
                a0 = (q_first * p + (p / 2 - half_emit) - l0) / l1     # pixel q_first's emitting interval
                base = ((cell_base + dc * n_pix + q_first.astype(np.int64) - box_pix[part, None, None]) * width
                        + virtual * n_h + k)
                for dq in range(max(n_q, 0)):
                    a = a0 + dq * (p / l1)
                    length = np.minimum(s_hi, a + 2 * half_emit / l1) - np.maximum(s_lo, a)
                    rows.append((base + dq * width).ravel())
                    lengths.append(length.ravel())
        n_rows = sh.shape[0] * n_cell * n_pix
        rows, lengths = np.concatenate(rows), np.concatenate(lengths)
        keep = lengths > 0                                              # (the rest may lie outside the box)
        total = np.bincount(rows[keep], weights=lengths[keep], minlength=n_rows * width)
        flat = np.flatnonzero(total)
        indptr = np.searchsorted(flat, np.arange(n_rows + 1) * width)
        pieces.append(sp.csr_matrix((total[flat] / m, flat % width, indptr), shape=(n_rows, width)))
    return sp.vstack(pieces, format="csr")


class _Axis:
    """One axis of the display for the traced tables: hole centres (the table's frame, increasing
    with the pixel index), their field coordinate relative to the eye's axis, the panel landing of
    the virtual sub-samples and the boxes of (cell, pixel) each hole can reach."""

    def __init__(self, cfg, n_px: int, eye_offset: float, d_o: float, own: np.ndarray, n_blocks: int):
        p, k = cfg.panel.pitch_mm, cfg.mask.pixels_per_pinhole
        self.n_px, self.n_holes = n_px, n_px // k
        self.hole_c = (np.arange(self.n_holes) + 0.5) * k * p
        alpha = np.broadcast_to(own, (n_blocks,) + own.shape).reshape(-1, own.shape[1])   # (V, m) block-major
        _, self.land0, self.land1 = panel_landing(cfg, self.hole_c, n_px, eye_offset, d_o, alpha)


def _boxes(axis: _Axis, shifts: list[np.ndarray], kp: float, p: float, s: float, half_emit: float):
    """The (cell, pixel) box of every hole, common to all nodes' shifts: origins and sizes."""
    lo = np.min([sh.min(axis=(1, 2)) for sh in shifts], axis=0)
    hi = np.max([sh.max(axis=(1, 2)) for sh in shifts], axis=0)
    cell_lo = np.floor((axis.hole_c - s / 2 - hi) / kp).astype(np.int64)
    cell_hi = np.floor((axis.hole_c + s / 2 - lo) / kp).astype(np.int64)
    reach = axis.land1 * s / 2
    px_lo = np.floor(((axis.land0 - reach).min(axis=(1, 2)) - p / 2 - half_emit) / p).astype(np.int64)
    px_hi = np.floor(((axis.land0 + reach).max(axis=(1, 2)) - p / 2 + half_emit) / p).astype(np.int64) + 1
    return cell_lo, int((cell_hi - cell_lo).max()) + 1, px_lo, int((px_hi - px_lo).max()) + 1


def _compact(tables: list[sp.csr_matrix], axis: _Axis, cell_lo, n_cell: int, px_lo, n_pix: int):
    """The (cell, pixel) pairs any node's table uses, per hole, padded to one count: the AxisTable
    of their indices and each node's table restricted to them (rows hole-major)."""
    n_holes, box = axis.n_holes, n_cell * n_pix
    used = np.zeros(n_holes * box, dtype=bool)
    for t in tables:
        used |= np.diff(t.indptr) > 0
    used = used.reshape(n_holes, box)
    cell = cell_lo[:, None] + np.repeat(np.arange(n_cell), n_pix)[None, :]
    pixel = px_lo[:, None] + np.tile(np.arange(n_pix), n_cell)[None, :]
    used &= (cell >= 0) & (cell < n_holes) & (pixel >= 0) & (pixel < axis.n_px)
    n_pairs = max(int(used.sum(axis=1).max()), 1)
    order = np.argsort(~used, axis=1, kind="stable")[:, :n_pairs]
    valid = np.take_along_axis(used, order, axis=1)
    rows = (np.arange(n_holes)[:, None] * box + order).ravel()
    keep = sp.diags(valid.ravel().astype(float))
    table = AxisTable(length=np.zeros((n_holes, n_pairs, 0, 0)),
                      cell=np.where(valid, np.take_along_axis(cell, order, axis=1), 0),
                      pixel=np.where(valid, np.take_along_axis(pixel, order, axis=1), 0), valid=valid)
    return table, [keep @ t[rows] for t in tables], n_pairs


def traced_matrix(hardware, quad: Quadrature, dtype) -> sp.csr_matrix:
    """The explicit CSR projection matrix of ``hardware``'s traced eye (module doc)."""
    quad = dataclasses.replace(quad, subsamples=quad.field_subsamples)
    cfg, field = hardware.cfg, hardware.field_landing
    p, k = cfg.panel.pitch_mm, cfg.mask.pixels_per_pinhole
    kp, s, a = k * p, cfg.mask.pinhole_size_mm, cfg.eye.pupil_mm
    half_emit = 0.5 * p * math.sqrt(cfg.panel.fill_factor)
    ox, oy = cfg.eye.offset_x_mm, cfg.eye.offset_y_mm
    cx, cy, d_o = hardware.pupil_centre_mm
    ex, ey = cx - ox, cy - oy
    # ---- holes: square ones exactly, round ones by hole cells ----
    if cfg.mask.pinhole_shape == "square":
        hole_edges, hole_weight = np.array([-s / 2, s / 2]), np.ones((1, 1))
    else:
        hole_edges = np.linspace(-s / 2, s / 2, quad.hole_cells + 1)
        du = hole_edges[1] - hole_edges[0]
        hole_weight = disk_rect_area(s / 2, hole_edges[:-1, None], hole_edges[1:, None],
                                     hole_edges[None, :-1], hole_edges[None, 1:]) / du**2
    n_h = hole_edges.size - 1
    # ---- field nodes and the real pupil seen from each ----
    cols_h = (np.arange(cfg.lightfield_width) + 0.5) * kp - cfg.width_mm / 2 - ox       # H_x of hole columns
    rows_h = cfg.height_mm / 2 - (np.arange(cfg.lightfield_height) + 0.5) * kp - oy     # H_y of hole rows
    x_nodes = nodes_between(cols_h.min(), cols_h.max(), quad.field_node_mm)
    y_nodes = nodes_between(rows_h.min(), rows_h.max(), quad.field_node_mm)
    gx, gy = np.meshgrid(x_nodes, y_nodes, indexing="ij")
    regions = np.array(field.pupils(np.stack([gx.ravel(), gy.ravel()], axis=-1)), dtype=object).reshape(gx.shape)
    half_width = max(a / 2, max(r.extent for r in regions.ravel())) * (1 + 1e-6)
    edges = np.linspace(-half_width, half_width, quad.pupil_cells + 1)
    nominal = disk_rect_area(a / 2, edges[:-1, None], edges[1:, None], edges[None, :-1], edges[None, 1:])
    norm = math.pi * a * a / 4 * pinhole_area_mm2(cfg.mask) * cfg.panel.fill_factor
    x_points, y_points, block = virtual_pupil_points(quad, nominal, half_width, field.radius)
    n_blocks = x_points.shape[0]
    n, m = quad.pupil_cells, quad.subsamples
    own = -half_width + (2 * half_width / n) * (np.arange(n)[:, None] + (np.arange(m)[None, :] + 0.5) / m)
    # ---- the x tables at rows of nodes, the y tables at columns of nodes ----
    axis_x = _Axis(cfg, cfg.panel.width_px, ox + ex, d_o, own, n_blocks)
    axis_y = _Axis(cfg, cfg.panel.height_px, -(oy + ey), d_o, own, n_blocks)
    virtual = (n_blocks * n, m)
    memory.require(8.0 * 6 * (x_nodes.size * axis_y.n_holes + y_nodes.size * axis_x.n_holes) * x_points[..., 0].size,
                   f"the traced eye's landing at {x_nodes.size}x{y_nodes.size} field nodes")
    shift_x = [-field.offset(x_points.reshape(-1, 2), np.stack([cols_h, np.full_like(cols_h, y)], -1))[..., 0]
               .reshape((-1,) + virtual) for y in y_nodes]
    shift_y = [field.offset(y_points.reshape(-1, 2), np.stack([np.full_like(rows_h, x), rows_h], -1))[..., 1]
               .reshape((-1,) + virtual) for x in x_nodes]
    tables = []
    for axis, shifts in ((axis_x, shift_x), (axis_y, shift_y)):
        cell_lo, n_cell, px_lo, n_pix = _boxes(axis, shifts, kp, p, s, half_emit)
        memory.require(8.0 * HOLE_CHUNK * n_cell * n_pix * n_blocks * n * n_h * 2,
                       f"the traced tables ({n_cell} cells x {n_pix} pixels per hole)")
        jobs = [(axis.hole_c, sh, axis.land0, axis.land1, cell_lo, px_lo, n_cell, n_pix, kp, p, half_emit, hole_edges)
                for sh in shifts]
        raw = parallel_map(lambda job: hole_overlaps(*job), jobs)
        tables.append(_compact(raw, axis, cell_lo, n_cell, px_lo, n_pix))
    (tx, fx, px_pairs), (ty, fy, py_pairs) = tables
    # ---- every pinhole: the bilinear sum over its node pairs of Y_a W_ab X_b^T ----
    n_rows, n_cols = axis_y.n_holes * py_pairs, axis_x.n_holes * px_pairs
    memory.require(4.0 * n_rows * n_cols + 40.0 * cfg.lightfield_width * cfg.lightfield_height * px_pairs * py_pairs,
                   f"the traced projection ({n_rows} x {n_cols} pinhole pair weights)")

    def pupil_weight(na, nb):        # the pupil cells' share of the real pupil seen from node (a, b)
        pupil = ellipse_rect_area(regions[na, nb], edges, edges)
        return block_weight(np.kron(pupil, hole_weight) / norm, block, n, n_blocks, n_h).astype(dtype)
    pair_weight = _pair_weights(fx, fy, px_pairs, py_pairs, _hats(cols_h, x_nodes), _hats(rows_h, y_nodes),
                                pupil_weight, n_blocks, dtype)
    matrix = pairs_to_csr(cfg, tx, ty, pair_weight)
    if matrix.nnz == 0:
        raise VcsimError("the eye sees none of the display through the traced model")
    return matrix


def _hats(coordinate: np.ndarray, nodes: np.ndarray) -> np.ndarray:
    """(nodes, pinholes) linear-interpolation weights: each pinhole's share of each node."""
    t = np.interp(coordinate, nodes, np.arange(nodes.size))
    return np.maximum(0.0, 1.0 - np.abs(t[None, :] - np.arange(nodes.size)[:, None]))


def _pair_weights(fx, fy, px_pairs: int, py_pairs: int, column_hats, row_hats, pupil_weight, n_blocks: int, dtype):
    """The (y pairs, x pairs) weights of every pinhole (i, j): the sum over the node pairs (a, b)
    around it of ``(w_b(j) Y_a[j]) W_ab (w_a(i) X_b[i])^T`` -- node a's y table and node b's x
    table, each weighted by the pinhole's share of its node, and the pupil seen from (a, b)."""
    pair_weight = np.zeros((fy[0].shape[0], fx[0].shape[0]), dtype=dtype)

    def part(nodes):
        na, nb = nodes
        wa, wb = column_hats[na], row_hats[nb]
        cols, rows = np.flatnonzero(wa > 0), np.flatnonzero(wb > 0)
        x_rows = slice(cols[0] * px_pairs, (cols[-1] + 1) * px_pairs)
        y_rows = slice(rows[0] * py_pairs, (rows[-1] + 1) * py_pairs)
        y = (sp.diags(np.repeat(wb[rows], py_pairs)) @ fy[na][y_rows]).astype(dtype).tocsr()
        x = fx[nb][x_rows].toarray() * np.repeat(wa[cols], px_pairs)[:, None]
        inner = pupil_weight(na, nb) @ np.ascontiguousarray(x.T.astype(dtype))
        out, position = blocked_product(y, inner, n_blocks, dtype)
        return y_rows, x_rows, out[:, position]
    pairs = [(na, nb) for na in range(len(column_hats)) for nb in range(len(row_hats))]
    for y_rows, x_rows, block in parallel_map(part, pairs):
        pair_weight[y_rows, x_rows] += block
    return pair_weight


def _pairs(holes: np.ndarray, n_pairs: int) -> np.ndarray:
    """The table rows of ``holes`` (hole-major, ``n_pairs`` each)."""
    return (holes[:, None] * n_pairs + np.arange(n_pairs)[None, :]).ravel()
