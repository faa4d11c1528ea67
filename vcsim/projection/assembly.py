"""Assembly of the per-axis tables into the operator: the explicit CSR matrix (:func:`assemble`,
summed in a fixed order, bit-identical whatever the threads), its row blocks applied on a thread
pool (:func:`row_blocks`, :func:`product`), and the Kronecker terms of the wave model's light
field (:class:`KroneckerTerms`: exact for a separable eye, truncated for one coupling x and y).
"""

from __future__ import annotations

import os
from concurrent.futures import ThreadPoolExecutor

import numpy as np
import scipy.sparse as sp

from vcsim.config import DisplayConfig
from vcsim.errors import VcsimError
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


def split_range(count: int) -> list[tuple[int, int]]:
    """``range(count)`` as one contiguous (lo, hi) span per thread."""
    cuts = np.linspace(0, count, _THREADS + 1).astype(int)
    return [(int(a), int(b)) for a, b in zip(cuts[:-1], cuts[1:]) if b > a]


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


def _gram_root(table: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``(Q L^1/2, Q L^-1/2)`` of the Gram matrix ``table^T table = Q L Q^T``, its null space
    (eigenvalues below 1e-14 of the largest) dropped: ``table Q L^-1/2`` is orthonormal."""
    lam, q = np.linalg.eigh(table.T @ table)
    keep = lam > max(float(lam.max()), 1e-300) * 1e-14
    return q[:, keep] * np.sqrt(lam[keep]), q[:, keep] / np.sqrt(lam[keep])


def _by_cell(table: AxisTable, values: np.ndarray, cells: int) -> np.ndarray:
    """``values`` (the table's pairs, ...) summed over the pairs of each cell: (cells, ...)."""
    summing = sp.csr_matrix((table.valid.ravel().astype(float), (table.cell.ravel(), np.arange(table.valid.size))),
                            shape=(cells, table.valid.size))
    return summing @ values


def kronecker_nnz_bound(ay_indptr: np.ndarray, ax_indptr: np.ndarray, h: int, w: int) -> int:
    """sum_r nnz(Ay_r) nnz(Ax_r), an upper bound on the explicit matrix's non-zeros, from the stacked
    factors' CSR row pointers (R blocks of h and of w rows). In int64: SciPy's int32 pointers
    overflow in the product from a 2560^2-pixel panel on (the tablet's wave operator)."""
    nnz_y = np.diff(np.asarray(ay_indptr)[::h]).astype(np.int64)
    nnz_x = np.diff(np.asarray(ax_indptr)[::w]).astype(np.int64)
    return int(np.dot(nnz_y, nnz_x))


class KroneckerTerms:
    """The operator as ``P = sum_r Ay_r (x) Ax_r``: per-axis 1-D operators.

    Each table pair (a pinhole's (cell, pixel) along one axis) carries one weight per term:
    ``ay`` (y pairs, R) and ``ax`` (x pairs, R), so that the pair weights are ``ay ax^T``
    (:meth:`separable`: exact; :meth:`coupled`: an eye coupling x and y, to a stated tolerance).
    ``P l = sum_r Ay_r L Ax_r^T`` costs ``R (nnz(Ay_r) W_px + nnz(Ax_r) h)`` instead of the
    explicit matrix's non-zeros, which diffraction makes dense across each cell's blur (every pixel
    a cell's blur covers reaches it through some view). The terms run on the thread pool, each
    through its own 1-D products (cache-sized), and are summed in a fixed order.
    """

    def __init__(self, tx: AxisTable, ty: AxisTable, ay: np.ndarray, ax: np.ndarray, cfg: DisplayConfig,
                 dtype, discarded: float = 0.0, row_scale: np.ndarray | None = None, pairs: tuple | None = None):
        h, w = cfg.lightfield_height, cfg.lightfield_width
        self.cfg = cfg
        self.shape_y, self.shape_x = (h, cfg.panel.height_px), (w, cfg.panel.width_px)
        self.terms = ay.shape[1]
        self.discarded = discarded                   # relative Frobenius norm of what was left out
        self.row_scale = None if row_scale is None else row_scale.astype(dtype)[..., None]   # (h, w, 1)
        self.pairs = pairs                           # (x table, y table, ay, ax) for explicit(), or None
        self.ay = self._stack(ay, ty, self.shape_y, dtype)                     # (R h, H_px)
        self.ax = self._stack(ax, tx, self.shape_x, dtype)                     # (R w, W_px)
        self.nnz_bound = kronecker_nnz_bound(self.ay.indptr, self.ax.indptr, h, w)
        self.ay_terms = [self.ay[r * h:(r + 1) * h] for r in range(self.terms)]   # Ay_r, (h, H_px)
        self.ax_terms = [self.ax[r * w:(r + 1) * w] for r in range(self.terms)]   # Ax_r, (w, W_px)
        self.ax_terms_t = [a.T.tocsr() for a in self.ax_terms]
        self.ay_t = sp.hstack([a.T for a in self.ay_terms], format="csr")          # [Ay_1^T ... Ay_R^T]
        self._ay_t = row_blocks(self.ay_t)

    @classmethod
    def separable(cls, tx: AxisTable, ty: AxisTable, weight: np.ndarray, cfg: DisplayConfig, dtype):
        """An eye without x-y coupling and square holes: ``pair_weight = fy W fx^T`` factorises over
        the rows of the pupil-cell weights W, exactly. Equal rows are grouped (a disk's rows pair up
        by its symmetry: 16 groups for 32 cells): term r has ``Ay_r`` = the y table summed over its
        group's pupil rows and ``Ax_r`` = the x table weighted by the group's row of W."""
        rows, group = np.unique(weight.T, axis=0, return_inverse=True)           # (y inner, x inner)
        members = (group.reshape(-1)[:, None] == np.arange(rows.shape[0])[None, :]).astype(float)
        # sparse x dense, summed in index order: bit-identical whatever the BLAS or its threads
        ay = sp.csr_matrix(ty.length.reshape(ty.valid.size, -1)) @ members     # (y pairs, R)
        ax = sp.csr_matrix(tx.length.reshape(tx.valid.size, -1)) @ rows.T       # (x pairs, R)
        return cls(tx, ty, ay, ax, cfg, dtype)

    @classmethod
    def coupled(cls, tx: AxisTable, ty: AxisTable, weight_t: sp.csr_matrix, cfg: DisplayConfig, dtype,
                tolerance: float):
        """An eye coupling x and y (virtual pupil cells, :func:`block_weight`): ``pair_weight = fy Wt
        fx^T`` with a Wt of full rank (every block x pupil row its own), truncated to the fewest
        terms whose discarded part is at most ``tolerance`` of the pair weights' Frobenius norm.

        The truncation is optimal in that norm (Eckart-Young in the tables' metric): with
        ``fy^T fy = Qy Ly Qy^T`` (likewise x), ``fy Wt fx^T = Uy C Ux^T`` with orthonormal Uy, Ux and
        the small core ``C = Ly^1/2 Qy^T Wt Qx Lx^1/2``; the core's leading singular vectors give
        the terms. Exact as ``tolerance`` -> 0 (the core's rank: about 100 of 512 on the camera
        preset, whose weights need 12 terms for 3e-5)."""
        if not tolerance >= 0:
            raise VcsimError(f"Quadrature.coupling_tolerance must be a number >= 0 (got {tolerance})")
        fx = tx.length.reshape(tx.valid.size, -1).astype(np.float64, copy=False)
        fy = ty.length.reshape(ty.valid.size, -1).astype(np.float64, copy=False)
        root_y, inverse_y = _gram_root(fy)
        root_x, inverse_x = _gram_root(fx)
        u, s, vt = np.linalg.svd(root_y.T @ (weight_t @ root_x), full_matrices=False)
        energy = np.cumsum((s ** 2)[::-1])[::-1]                                    # energy[k]: s[k:]
        left_out = np.sqrt(np.append(energy, 0.0) / max(float(energy[0]), 1e-300))
        rank = max(1, int(np.argmax(left_out <= tolerance)))
        scale = np.sqrt(s[:rank])
        ay = fy @ (inverse_y @ (u[:, :rank] * scale))                                # (y pairs, rank)
        ax = fx @ (inverse_x @ (vt[:rank].T * scale))
        # each cell's row rescaled to its exact sum, (Cy fy) Wt (Cx fx)^T, Cy summing the pairs by cell:
        # white stays exactly white, the truncation's error left only in how a row's weight is shared
        h, w = cfg.lightfield_height, cfg.lightfield_width
        exact = _by_cell(ty, fy, h) @ (weight_t @ _by_cell(tx, fx, w).T)
        kept = _by_cell(ty, ay, h) @ _by_cell(tx, ax, w).T
        seen = np.abs(kept) > 1e-9 * max(float(np.abs(kept).max()), 1e-300)
        row_scale = np.divide(exact, kept, out=np.ones_like(kept), where=seen)
        # its explicit matrix gathered per cell from ay ax^T (every term reaches every pair: a sum of
        # Kronecker products would hold each entry once per term); the tables' indices, not lengths
        pairs = tuple(AxisTable(None, t.cell, t.pixel, t.valid) for t in (tx, ty)) + (ay, ax)
        return cls(tx, ty, ay, ax, cfg, dtype, float(left_out[rank]), row_scale, pairs)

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
        """(H_px, W_px, C) -> (h, w, C): ``sum_r Ay_r L Ax_r^T``, summed over r in order."""
        (h, n_y), (w, n_x), c = self.shape_y, self.shape_x, pattern.shape[2]
        flat = pattern.reshape(n_y, n_x * c)

        def term(r):                                                             # (Ax_r (Ay_r L)^T)^T
            rows = (self.ay_terms[r] @ flat).reshape(h, n_x, c)
            return self.ax_terms[r] @ np.ascontiguousarray(rows.transpose(1, 0, 2)).reshape(n_x, h * c)
        parts = parallel_map(term, range(self.terms))
        total = parts[0]
        for part in parts[1:]:
            total += part
        total = total.reshape(w, h, c).transpose(1, 0, 2)
        return total if self.row_scale is None else total * self.row_scale

    def adjoint(self, perceived: np.ndarray) -> np.ndarray:
        """(h, w, C) -> (H_px, W_px, C): ``sum_r Ay_r^T Y Ax_r``."""
        (h, n_y), (w, n_x), c = self.shape_y, self.shape_x, perceived.shape[2]
        if self.row_scale is not None:
            perceived = perceived * self.row_scale
        columns = np.ascontiguousarray(perceived.transpose(1, 0, 2)).reshape(w, h * c)      # Y^T
        stacked = np.empty((self.terms, h, n_x, c), dtype=self.ay.dtype)

        def term(r):                                                             # Y Ax_r = (Ax_r^T Y^T)^T
            stacked[r] = (self.ax_terms_t[r] @ columns).reshape(n_x, h, c).transpose(1, 0, 2)
        parallel_map(term, range(self.terms))
        return product(self._ay_t, stacked.reshape(self.terms * h, n_x * c)).reshape(n_y, n_x, c)

    def explicit(self) -> sp.csr_matrix:
        """``sum_r kron(Ay_r, Ax_r)`` as one CSR matrix (cells row-major, pixels row-major); for an eye
        coupling x and y gathered per cell from the pair weights ``ay ax^T`` (:func:`pairs_to_csr`)."""
        if self.pairs is not None:
            tx, ty, ay, ax = self.pairs
            entries = float(ay.shape[0]) * ax.shape[0]
            memory.require(24.0 * entries, f"the explicit wave projection matrix (up to {entries:.3g} non-zeros)")
            dtype = self.ay.dtype
            out = pairs_to_csr(self.cfg, tx, ty, ay.astype(dtype) @ ax.T.astype(dtype))
            return sp.diags(self.row_scale.ravel()) @ out
        memory.require(24.0 * self.nnz_bound,
                       f"the explicit wave projection matrix (up to {self.nnz_bound:.3g} non-zeros)")
        out = None
        for ay, ax in zip(self.ay_terms, self.ax_terms):
            part = sp.kron(ay, ax, format="csr")
            out = part if out is None else out + part
        return out
