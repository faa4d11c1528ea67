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
* **Apply**, cell row by cell row: ``T_r = Ay_r[i] L`` (the few pattern rows the cell row sees,
  whole rows at a time), then ``out[i, run] += w_tap * T_r[tap's run]`` over the terms and taps.
* **Adjoint:** ``U_r[i, tap's run] += w_tap * y[i, run]`` over the terms and taps (:func:`_spread`),
  then each pattern row ``a`` is ``sum Ay_r[i, a] U_r[i]`` over the (r, i) that see it, the U_r[i] of
  a window of cell rows kept while the rows move down (:func:`_adjoint_rows`).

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
def _taps(weight, base, first, last, start, r, cells, wide, spread):
    """Term r's x taps between one row of cells (``cells``, w values) and one padded view-layout row
    (``wide``): ``cells[run] += w_tap * wide[tap's run]`` (the apply), or with ``spread`` the other
    way, ``wide[tap's run] += w_tap * cells[run]`` (the adjoint)."""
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
def _apply_rows(indptr, indices, data, weight, base, first, last, start, view, out, lo, hi):
    """Cell rows ``lo:hi`` of P l: ``T_r = Ay_r[i] L`` for every term, then the x taps (module doc)."""
    h = out.shape[0]
    terms = (start.size - 1) // -(-out.shape[1] // weight.shape[1])
    rows = np.empty((terms, view.shape[1]), dtype=view.dtype)
    for i in range(lo, hi):
        for r in range(terms):
            t = rows[r]
            t[:] = 0
            for k in range(indptr[r * h + i], indptr[r * h + i + 1]):
                a = data[k]
                source = view[indices[k]]
                for c in range(t.size):
                    t[c] += a * source[c]
        out[i] = 0
        for r in range(terms):
            _taps(weight, base, first, last, start, r, out[i], rows[r], False)


@numba.njit(nogil=True, cache=True, boundscheck=False)
def _spread(weight, base, first, last, start, y, spread):
    """``U_r = y Ax_r`` of one cell row ``y`` for every term r, into ``spread[r]``."""
    for r in range(spread.shape[0]):
        spread[r] = 0
        _taps(weight, base, first, last, start, r, y, spread[r], True)


@numba.njit(nogil=True, cache=True, boundscheck=False)
def _adjoint_rows(indptr, term, cell, data, weight, base, first, last, start, perceived, out, ring, lo, hi):
    """Pattern rows ``lo:hi`` of P^T y: row a is ``sum Ay_r[i, a] U_r[i]`` over the non-zeros (r, i) of
    ``Ay^T``'s row a in index order. The U_r[i] of a window of cell rows are kept in ``ring`` (slot
    i mod its size), each computed once, when row a first needs cell row i (the cells a row sees move
    down with it, :meth:`CompiledOperator.ring_size`)."""
    slots = ring.shape[0]
    held = np.full(slots, -1, dtype=np.int64)                # the cell row each slot holds
    n = out.shape[1]
    for a in range(lo, hi):
        row = out[a]
        row[:] = 0
        for k in range(indptr[a], indptr[a + 1]):
            i = cell[k]
            slot = i % slots
            if held[slot] != i:
                _spread(weight, base, first, last, start, perceived[i], ring[slot])
                held[slot] = i
            v = data[k]
            source = ring[slot, term[k]]
            for c in range(n):
                row[c] += v * source[c]


@numba.njit(nogil=True, cache=True, boundscheck=False, fastmath={"reassoc"})
def _step(y, x, gradient, step, factor, lo, hi):
    """Elements ``lo:hi`` of ``x_new = clip01(y - step * gradient)`` (over ``gradient``) and of the
    extrapolation ``x_new + factor (x_new - x)`` (over ``x``), returning their part of the restart
    test ``(y - x_new) . (x_new - x)`` (summed in float64): one pass for both."""
    total = 0.0
    for e in range(lo, hi):
        moved = y[e] - gradient[e] * step[e]
        moved = min(max(moved, np.float32(0.0)), np.float32(1.0))
        total += (y[e] - moved) * (moved - x[e])
        x[e] = moved + factor * (moved - x[e])
        gradient[e] = moved
    return total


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
        self._indices = self.ay.indices.view(np.uint32)
        self._term, self._cell = np.divmod(self.ay_t.indices.astype(np.int64), self.h)   # Ay^T's (r, i)
        self.ring = self.ring_size()

    def ring_size(self) -> int:
        """Cell rows of U the adjoint keeps at once: the widest window of cell rows one pattern row
        sees, plus one, when the windows move down with the rows (else every cell row: no reuse)."""
        counts = np.diff(self.ay_t.indptr)
        seen = counts > 0
        if not seen.any():
            return 1
        first = np.minimum.reduceat(self._cell, self.ay_t.indptr[:-1][seen])
        last = np.maximum.reduceat(self._cell, self.ay_t.indptr[:-1][seen])
        if np.any(np.diff(first) < 0) or np.any(np.diff(last) < 0):
            return self.h
        return int((last - first).max()) + 2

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
        parallel_map(lambda span: _apply_rows(self.ay.indptr, self._indices, self.ay.data, self.weight, self.base,
                                              self.first, self.last, self.start, view, out, *span),
                     split_range(self.h))
        return out if self.scale is None else out * self.scale[..., 0]

    def adjoint(self, perceived: np.ndarray, out: np.ndarray) -> np.ndarray:
        """P^T y for one channel, written to ``out`` in the view layout: (n_y, k Q')."""
        y = perceived if self.scale is None else perceived * self.scale[..., 0]
        y = np.ascontiguousarray(y, dtype=np.float32)
        def rows(span):
            ring = np.empty((self.ring, self.terms, self.k * self.width), dtype=np.float32)
            _adjoint_rows(self.ay_t.indptr, self._term, self._cell, self.ay_t.data, self.weight, self.base,
                          self.first, self.last, self.start, y, out, ring, *span)
        parallel_map(rows, split_range(self.n_y))
        return out


def step_and_extrapolate(y, x, gradient, step, factor: float, spans) -> float:
    """The fast solve's element-wise work in one compiled pass per element span (on the thread
    pool): ``x_new = clip01(y - step * gradient)`` over ``gradient``, ``x_new + factor (x_new - x)``
    over ``x``, and the restart test ``(y - x_new) . (x_new - x)``, summed span by span."""
    flat = [a.reshape(-1) for a in (y, x, gradient, step)]
    return float(sum(parallel_map(lambda span: _step(*flat, np.float32(factor), *span), spans)))
