"""Assembly of the per-axis tables into the operator: the explicit CSR matrix (:func:`assemble`,
summed in a fixed order, bit-identical whatever the threads), its row blocks applied on a thread
pool (:func:`row_blocks`, :func:`product`), and the Kronecker terms of a separable light field
(:class:`KroneckerTerms`, the wave model's form).
"""

from __future__ import annotations

import os
from concurrent.futures import ThreadPoolExecutor

import numpy as np
import scipy.sparse as sp

from vcsim.config import DisplayConfig
from vcsim.projection.quadrature import Quadrature
from vcsim.projection.tables import AxisTable, block_weight
from vcsim.util import memory


def blocked_product(fy: np.ndarray, inner: np.ndarray, n_blocks: int, dtype) -> tuple[np.ndarray, np.ndarray]:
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


def group_size(table: AxisTable, n_cells: int) -> int:
    """The most (hole, pair) entries landing in one cell: the width of :func:`group_by_cell`."""
    cells = table.cell[table.valid]
    return max(int(np.bincount(cells, minlength=n_cells).max()), 1) if cells.size else 1


def group_by_cell(table: AxisTable, n_cells: int) -> np.ndarray:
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


def row_blocks(matrix: sp.csr_matrix) -> list[sp.csr_matrix]:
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


def parallel_map(function, items) -> list:
    """``[function(item) for item in items]`` on the thread pool (NumPy and SciPy release the GIL in
    their loops); the results in the items' order, so what is summed from them is summed alike."""
    items = list(items)
    if _POOL is None or len(items) < 2:
        return [function(item) for item in items]
    return list(_POOL.map(function, items))


def product(blocks: list[sp.csr_matrix], x: np.ndarray) -> np.ndarray:
    """Row-blocked sparse product, the blocks on parallel threads."""
    if _POOL is None or len(blocks) == 1:
        return np.concatenate([b @ x for b in blocks])
    return np.concatenate(list(_POOL.map(lambda b: b @ x, blocks)))


def assemble(cfg: DisplayConfig, quad: Quadrature, tx: AxisTable, ty: AxisTable, weight: np.ndarray,
              hole_weight: np.ndarray, extra_x, block, dtype) -> sp.csr_matrix:
    """The explicit CSR matrix: one row per cell, entries grouped by the cell's x and y pairs."""
    h, w = cfg.lightfield_height, cfg.lightfield_width
    entries = float(h * w) * group_size(tx, w) * group_size(ty, h)
    inner_size = float(ty.length[0, 0].size) * tx.valid.size      # W^T fx^T, dense (+ fy, sparse)
    if extra_x is None:              # the pair weights in cell order, then a cell's entries by a reshape
        need = 16.0 * entries
    else:                            # the pair weights in table order, then each cell's entries gathered
        need = 8.0 * tx.valid.size * ty.valid.size + 40.0 * entries
    memory.require(need + 4.0 * inner_size + 12.0 * ty.length.size,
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
        gx, gy = group_by_cell(tx, w), group_by_cell(ty, h)
        fx, fy = _in_cell_order(fx, gx), _in_cell_order(fy, gy)
        inner = sp.csr_matrix(weight.T.astype(dtype)) @ np.ascontiguousarray(fx.T)
        pair_weight = (sp.csr_matrix(fy) @ inner).reshape(h, gy.shape[1], w, gx.shape[1])
        return cells_to_csr(cfg, tx, ty, gx, gy, pair_weight.transpose(0, 2, 1, 3))
    weight_t = block_weight(weight, block, quad.pupil_cells, extra_x.shape[0], hole_weight.shape[0])
    inner = weight_t.astype(dtype) @ np.ascontiguousarray(fx.T)   # each pupil cell's weight between its
    pair_weight, x_position = blocked_product(fy, inner, extra_x.shape[0], dtype)  # two virtual cells
    return pairs_to_csr(cfg, tx, ty, pair_weight, x_position)


def _in_cell_order(rows: np.ndarray, grouped: np.ndarray) -> np.ndarray:
    """A table's (pairs, ...) rows in the order of :func:`group_by_cell` (cells x G), a zero row for -1."""
    return np.concatenate([rows, np.zeros((1,) + rows.shape[1:], rows.dtype)])[grouped.ravel()]


def pairs_to_csr(cfg: DisplayConfig, tx: AxisTable, ty: AxisTable, pair_weight: np.ndarray,
                 x_position: np.ndarray | None = None) -> sp.csr_matrix:
    """The explicit CSR matrix from the weights of every pinhole's (y pair, x pair) -- the rows and
    columns of ``pair_weight``, the x pairs at ``x_position`` when reordered: each cell's entries
    gathered (:func:`cells_to_csr`)."""
    h, w = cfg.lightfield_height, cfg.lightfield_width
    gx, gy = group_by_cell(tx, w), group_by_cell(ty, h)        # -1 pads -> zero weight
    padded = np.pad(pair_weight, ((0, 1), (0, 1)))
    nx = np.int32(padded.shape[1])
    px = gx if x_position is None else np.where(gx >= 0, x_position[gx], -1).astype(np.int32)
    return cells_to_csr(cfg, tx, ty, gx, gy, np.take(padded, gy[:, None, :, None] * nx + px[None, :, None, :]))


def cells_to_csr(cfg: DisplayConfig, tx: AxisTable, ty: AxisTable, gx: np.ndarray, gy: np.ndarray,
                 data: np.ndarray) -> sp.csr_matrix:
    """The explicit CSR matrix from each cell's (h, w, Gy, Gx) weights of its grouped y and x pairs
    (:func:`group_by_cell`): one row per cell, entries by y pair then x pair, zeros dropped."""
    h, w = cfg.lightfield_height, cfg.lightfield_width
    col_x = np.append(tx.pixel.ravel(), 0).astype(np.int32)[gx]
    col_y = np.append(ty.pixel.ravel(), 0).astype(np.int32)[gy] * np.int32(cfg.panel.width_px)
    cols = col_y[:, None, :, None] + col_x[None, :, None, :]
    width = gx.shape[1] * gy.shape[1]
    indptr = np.arange(h * w + 1, dtype=np.int32 if h * w * width < 2**31 else np.int64) * width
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


class KroneckerTerms:
    """The operator as ``P = sum_r Ay_r (x) Ax_r``: per-axis 1-D operators, for a separable light field.

    With square holes and no x-y coupling in the eye, ``pair_weight = fy W fx^T`` (pupil-cell
    weights W) factorises over the rows of W: grouping equal rows (a disk's rows pair up by its
    symmetry: 16 groups for 32 cells), term r has ``Ay_r`` = the y table summed over its group's
    pupil rows and ``Ax_r`` = the x table weighted by the group's row of W. Exact (no rank
    truncation); ``P l = sum_r Ay_r L Ax_r^T`` costs ``R (nnz(Ay) W_px + nnz(Ax) h)`` instead of the
    explicit matrix's non-zeros, which diffraction makes dense across each cell's blur (every
    pixel a cell's blur covers reaches it through some view).
    """

    def __init__(self, tx: AxisTable, ty: AxisTable, weight: np.ndarray, cfg: DisplayConfig, dtype):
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
        self._apply = (row_blocks(self.ay), row_blocks(ax_cat))                 # Ay, [Ax_1 ... Ax_R]
        self._adjoint = (row_blocks(ax_cat.T.tocsr()), row_blocks(self.ay.T.tocsr()))  # [Ax_r^T], [Ay_r^T]

    def _stack(self, values: np.ndarray, table: AxisTable, shape: tuple[int, int], dtype) -> sp.csr_matrix:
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
        t = product(self._apply[0], pattern.reshape(n_y, n_x * c))                # (R h, W_px C): Ay_r L
        t = t.reshape(self.terms, h, n_x, c).transpose(0, 2, 1, 3).reshape(self.terms * n_x, h * c)
        return product(self._apply[1], t).reshape(w, h, c).transpose(1, 0, 2)     # sum_r Ax_r (Ay_r L)^T

    def adjoint(self, perceived: np.ndarray) -> np.ndarray:
        """(h, w, C) -> (H_px, W_px, C): ``sum_r Ay_r^T Y Ax_r``."""
        (h, n_y), (w, n_x), c = self.shape_y, self.shape_x, perceived.shape[2]
        z = product(self._adjoint[0], np.ascontiguousarray(perceived.transpose(1, 0, 2)).reshape(w, h * c))
        z = z.reshape(self.terms, n_x, h, c).transpose(0, 2, 1, 3).reshape(self.terms * h, n_x * c)  # Y Ax_r
        return product(self._adjoint[1], z).reshape(n_y, n_x, c)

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
