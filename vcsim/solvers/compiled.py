"""The fast solve's products compiled for the CPU's vector units (``--backend numba``).

For an operator that factorises per axis, ``P = sum_r Ay_r (x) Ax_r``
(:class:`~vcsim.projection.assembly.KroneckerTerms`: the wave model's terms, and the geometric
operator of an eye that does not couple x and y, exactly), both products run as loops of contiguous
multiply-adds that Numba compiles to AVX2 (or whatever the CPU has): no index per value and no
gather, which is what bounds SciPy's CSR product (one value at a time, about 1 ns each per core;
[benchmarks.md](../../docs/benchmarks.md)).

* **The view layout.** The pattern is held with each panel row's pixels grouped by their place
  under the pinhole: pixel ``k q + s`` of a row (pinhole q, place s of k) sits at ``s Q' + pad + q``,
  ``Q'`` the pinholes per row plus ``pad`` on each side (zeros). The pixels that a run of cells
  j0 ... j1 sees through the pinhole dx to their right, at place s, are then one contiguous run.
* **Taps.** Each term's x operator Ax_r is held, for each segment of :data:`SEGMENT` cells, as its
  taps: the (dx, s) pairs that some cell of the segment sees, each with its weights over the run
  of the segment's cells from the first to the last that sees it (zeros between).
* **Seen columns.** Only the spans of a view-layout row that some tap reads are computed (on
  the iPod 87-93 % of a row: the rest is the padding and places no cell sees); pattern rows
  no cell sees are skipped (28-29 %: views that miss the pupil).
* **Apply**, cell row by cell row: ``T_r = Ay_r[i] L`` (the few pattern rows the cell row sees,
  whole rows at a time), then ``out[i, run] += w_tap * T_r[tap's run]`` over the terms and taps.
* **Adjoint:** ``U_r[i, tap's run] += w_tap * y[i, run]`` over the terms and taps, then each pattern
  row ``a`` is ``sum Ay_r[i, a] U_r[i]`` over the (r, i) that see it, the U_r[i] of a window of
  cell rows kept while the pinhole rows move down (:func:`_adjoint_rows`). In the solve each
  pattern row goes straight on to the clipped step and the extrapolation while it is in cache
  (:func:`_step_row`): the gradient is never stored.

Exact: the same sums as the NumPy path's Kronecker products, in another order (float32: within
5e-6 of the largest value; ``tests/test_compiled.py`` checks the products, the adjoint identity,
white and the solve against ``--backend numpy``). Deterministic: every output value is summed in
one fixed order whatever the threads (each kernel call writes its own rows; the rows are split over
vcsim's thread pool), so the same seed gives the same pattern. Numba compiles the kernels on first
use and caches them beside this file.
"""

from __future__ import annotations

import numba
import numpy as np

from vcsim.projection.assembly import parallel_map, split_range

SEGMENT = 128       # cells per segment of the x taps (64, 128 and 256 timed alike at 256^2; 32 slower)


@numba.njit(nogil=True, cache=True, boundscheck=False)
def _taps(taps, r, cells, wide, spread):
    """Term r's x taps between one row of cells (``cells``, w values) and one padded view-layout row
    (``wide``): ``cells[run] += w_tap * wide[tap's run]`` (the apply), or with ``spread`` the other
    way, ``wide[tap's run] += w_tap * cells[run]`` (the adjoint)."""
    weight, base, first, last, start = taps
    w, segment = cells.size, weight.shape[1]
    groups = -(-w // segment)
    for g in range(groups):
        j0 = g * segment
        part = cells[j0:min(w, j0 + segment)]
        for u in range(start[r * groups + g], start[r * groups + g + 1]):
            a, b = first[u], last[u]
            tw, run, here = weight[u, a:b], wide[base[u] + a:base[u] + b], part[a:b]
            if spread:
                for j in range(b - a):
                    run[j] += tw[j] * here[j]
            else:
                for j in range(b - a):
                    here[j] += tw[j] * run[j]


@numba.njit(nogil=True, cache=True, boundscheck=False)
def _clear(row, columns):
    """Zero the seen columns of one view-layout row (the rest is never read)."""
    for m in range(columns.shape[0]):
        row[columns[m, 0]:columns[m, 1]] = 0


@numba.njit(nogil=True, cache=True, boundscheck=False)
def _add_scaled(row, a, source, columns):
    """``row += a * source`` over the seen columns."""
    for m in range(columns.shape[0]):
        lo, hi = columns[m, 0], columns[m, 1]
        into, add = row[lo:hi], source[lo:hi]          # from 0: no negative-index test, so it vectorises
        for c in range(hi - lo):
            into[c] += a * add[c]


@numba.njit(nogil=True, cache=True, boundscheck=False)
def _apply_rows(ay, taps, columns, view, out, lo, hi):
    """Cell rows ``lo:hi`` of P l: ``T_r = Ay_r[i] L`` for every term, then the x taps (module doc)."""
    indptr, indices, data = ay
    h = out.shape[0]
    terms = (taps[4].size - 1) // -(-out.shape[1] // taps[0].shape[1])
    rows = np.empty((terms, view.shape[1]), dtype=view.dtype)
    for i in range(lo, hi):
        for r in range(terms):
            _clear(rows[r], columns)
            for k in range(indptr[r * h + i], indptr[r * h + i + 1]):
                _add_scaled(rows[r], data[k], view[indices[k]], columns)
        out[i] = 0
        for r in range(terms):
            _taps(taps, r, out[i], rows[r], False)


@numba.njit(nogil=True, cache=True, boundscheck=False, fastmath={"reassoc"})
def _step_row(gradient, columns, y, x, step, out, factor):
    """One pattern row of ``x_new = clip01(y - step * gradient)`` (into ``out``) and of the
    extrapolation ``x_new + factor (x_new - x)`` (over ``x``), over the seen columns; returns the
    row's part of the restart test ``(y - x_new) . (x_new - x)``, summed in float64."""
    total = 0.0
    for m in range(columns.shape[0]):
        lo, hi = columns[m, 0], columns[m, 1]
        g, yc, xc, sc, oc = gradient[lo:hi], y[lo:hi], x[lo:hi], step[lo:hi], out[lo:hi]
        for c in range(hi - lo):
            moved = min(max(yc[c] - g[c] * sc[c], np.float32(0.0)), np.float32(1.0))
            total += (yc[c] - moved) * (moved - xc[c])
            xc[c] = moved + factor * (moved - xc[c])
            oc[c] = moved
    return total


@numba.njit(nogil=True, cache=True, boundscheck=False)
def _adjoint_rows(ay_t, taps, columns, perceived, ring, lo, hi, out, stepping, factor, totals):
    """Pattern rows ``lo:hi`` of P^T y: row a is ``sum Ay_r[i, a] U_r[i]`` over the non-zeros (r, i) of
    ``Ay^T``'s row a in index order. The U_r[i] of a window of cell rows are kept in ``ring`` (slot
    i mod its size), each computed once, when row a first needs cell row i (the cells a pinhole's
    rows see move down with it, :meth:`CompiledOperator.ring_size`).

    With ``stepping = (y, x, step)`` each row goes straight on to the solve's step
    (:func:`_step_row`, its part of the restart test into ``totals[a]``) and ``out`` is x_new;
    with empty arrays there, ``out`` is the product. Rows and columns no cell sees are left
    alone (zeros of the product; the step would keep them, y = x = the start there)."""
    indptr, term, cell, data = ay_t
    slots = ring.shape[0]
    held = np.full(slots, -1, dtype=np.int64)                # the cell row each slot holds
    y, x, step = stepping
    fused = y.size > 0
    gradient = np.empty(out.shape[1], dtype=out.dtype)
    for a in range(lo, hi):
        if indptr[a] == indptr[a + 1]:
            continue
        row = gradient if fused else out[a]
        _clear(row, columns)
        for k in range(indptr[a], indptr[a + 1]):
            i = cell[k]
            slot = i % slots
            if held[slot] != i:
                spread = ring[slot]
                for r in range(spread.shape[0]):
                    _clear(spread[r], columns)
                    _taps(taps, r, perceived[i], spread[r], True)
                held[slot] = i
            _add_scaled(row, data[k], ring[slot, term[k]], columns)
        if fused:
            totals[a] = _step_row(row, columns, y[a], x[a], step[a], out[a], factor)


class CompiledOperator:
    """Kronecker terms in the view layout and taps of the module docstring, with their products."""

    def __init__(self, terms, pixels_per_pinhole: int):
        (self.h, self.n_y), (self.w, self.n_x) = terms.shape_y, terms.shape_x
        self.k, self.scale = pixels_per_pinhole, terms.row_scale
        self.ay, self.ay_t, self.terms = terms.ay, terms.ay_t, terms.terms
        self.pinholes = -(-self.n_x // self.k)
        ax = terms.ax                                                   # (R w, n_x): row r w + j
        term, cell = np.divmod(np.repeat(np.arange(ax.shape[0]), np.diff(ax.indptr)), self.w)
        place, dx = ax.indices % self.k, ax.indices // self.k - cell
        self.pad = max(0, -int(dx.min(initial=0)), int(dx.max(initial=0)))
        self.width = self.pinholes + 2 * self.pad                       # one place's run of a row, padded
        groups = -(-self.w // SEGMENT)
        first = (cell // SEGMENT) * SEGMENT                             # the segment's first cell
        run = place * self.width + self.pad + dx + first                # where the tap's run starts
        row_size = self.k * self.width
        taps, tap = np.unique((term * groups + cell // SEGMENT) * row_size + run, return_inverse=True)
        self.start = np.searchsorted(taps // row_size, np.arange(terms.terms * groups + 1)).astype(np.int64)
        self.base = (taps % row_size).astype(np.int64)
        self.weight = np.zeros((taps.size, SEGMENT), dtype=np.float32)
        self.weight[tap, cell - first] = ax.data
        seen = self.weight != 0                                         # each tap's cells: one run of them
        self.first = np.argmax(seen, axis=1).astype(np.int64)
        self.last = (SEGMENT - np.argmax(seen[:, ::-1], axis=1)).astype(np.int64)
        self.taps = (self.weight, self.base, self.first, self.last, self.start)
        self.columns = self.seen_columns()
        self._term, self._cell = np.divmod(self.ay_t.indices.astype(np.int64), self.h)   # Ay^T's (r, i)
        self.ring = self.ring_size()

    def seen_columns(self) -> np.ndarray:
        """The (lo, hi) spans of a view-layout row that some tap reads: the pixels some cell sees
        (87-93 % of a row on the iPod: the rest is the padding and places no cell sees)."""
        edges = np.zeros(self.k * self.width + 1, dtype=np.int64)
        np.add.at(edges, self.base + self.first, 1)
        np.add.at(edges, self.base + self.last, -1)
        seen = np.concatenate([[False], np.cumsum(edges)[:-1] > 0, [False]])
        return np.flatnonzero(np.diff(seen)).reshape(-1, 2).astype(np.int64)

    def ring_size(self) -> int:
        """Cell rows of U the adjoint keeps at once: the widest window of cell rows that one pinhole's
        k pattern rows see, when these windows move down with the pinhole rows (else every cell row:
        no reuse). Per pinhole row, not per pattern row: the k places under one pinhole see cells a
        view apart, so the window of each pattern row jumps back at each pinhole's first place."""
        bounds = self.ay_t.indptr[::self.k]                            # each pinhole row's non-zeros
        if bounds[-1] != self.ay_t.indptr[-1]:
            bounds = np.append(bounds, self.ay_t.indptr[-1])
        starts = bounds[:-1][np.diff(bounds) > 0]
        if starts.size == 0:
            return 1
        first, last = np.minimum.reduceat(self._cell, starts), np.maximum.reduceat(self._cell, starts)
        if np.any(np.diff(first) < 0) or np.any(np.diff(last) < 0):
            return self.h
        return int((last - first).max()) + 1

    @property
    def view_shape(self) -> tuple[int, int]:
        """One channel of a pattern in the view layout: (n_y, k Q')."""
        return self.n_y, self.k * self.width

    def to_view(self, pattern: np.ndarray) -> np.ndarray:
        """(n_y, n_x) -> (n_y, k Q'): each row's pixels by their place under the pinhole, padded."""
        full = np.zeros((self.n_y, self.pinholes * self.k), dtype=np.float32)
        full[:, :self.n_x] = pattern
        out = np.zeros((self.n_y, self.k, self.width), dtype=np.float32)
        out[:, :, self.pad:self.pad + self.pinholes] = full.reshape(self.n_y, self.pinholes, self.k).transpose(0, 2, 1)
        return out.reshape(self.n_y, -1)

    def from_view(self, view: np.ndarray) -> np.ndarray:
        """The inverse of :meth:`to_view`."""
        inner = view.reshape(self.n_y, self.k, self.width)[:, :, self.pad:self.pad + self.pinholes]
        return inner.transpose(0, 2, 1).reshape(self.n_y, -1)[:, :self.n_x]

    def apply(self, view: np.ndarray) -> np.ndarray:
        """P l for one channel, l in the view layout: (h, w)."""
        out = np.empty((self.h, self.w), dtype=np.float32)
        ay = (self.ay.indptr, self.ay.indices.view(np.uint32), self.ay.data)
        parallel_map(lambda span: _apply_rows(ay, self.taps, self.columns, view, out, *span), split_range(self.h))
        return out if self.scale is None else out * self.scale[..., 0]

    def adjoint(self, perceived: np.ndarray, out: np.ndarray, stepping=None, factor: float = 0.0) -> float:
        """P^T y for one channel into ``out`` (zeros, the view layout (n_y, k Q')); or with
        ``stepping = (y, x, step)`` the solve's step from it (:func:`_adjoint_rows`): x_new into
        ``out``, the extrapolation over ``x``, returning the restart test (summed row by row, in
        one fixed order whatever the threads)."""
        y = perceived if self.scale is None else perceived * self.scale[..., 0]
        y = np.ascontiguousarray(y, dtype=np.float32)
        none = np.empty((0, 0), dtype=np.float32)
        stepping = (none, none, none) if stepping is None else stepping
        totals = np.zeros(self.n_y)
        ay_t = (self.ay_t.indptr, self._term, self._cell, self.ay_t.data)
        def rows(span):
            ring = np.empty((self.ring, self.terms, self.k * self.width), dtype=np.float32)
            _adjoint_rows(ay_t, self.taps, self.columns, y, ring, *span, out, stepping, np.float32(factor), totals)
        parallel_map(rows, split_range(self.n_y))
        return float(np.sum(totals))
