"""Where the fast solve's iterations run (``vcsim solve --backend``): NumPy/SciPy on the CPU
(``numpy``), or Dr.Jit arrays on the CPU (``llvm``) or an NVIDIA GPU (``cuda``).

The Dr.Jit backends hold the operator's explicit matrix P and its transpose (or, for the wave
model, each of its Kronecker terms' 1-D factors: :class:`KroneckerOperator`) in sliced ELLPACK
form (SELL-C, Kreutzer et al. 2014: rows in slices of 32, each slice padded to its longest row
and stored column-major, so the 32 lanes of a slice read consecutive values) and apply both as
one kernel each, one lane per row and channel, summing each row's entries in the CSR matrix's
order in float32 -- the order and precision of SciPy's product, so P l and P^T y are the NumPy
path's to the last bit on the CPU (``tests/test_backends.py``). The iterations
(:func:`vcsim.solvers.lightfield.solve_fast`) are written once against :class:`NumpyArrays`
or :class:`DrJitArrays`; only the objective's and the restart test's float64 sums differ in their
order (a rounding of 1e-16 relative). Measured in ``vcsim bench solve``: on this project's 2-core
AMD CPU the LLVM kernels are slower than SciPy (AVX2 gathers are microcoded there), so the
default is ``cuda`` where a GPU is present and ``numpy`` otherwise.
"""

from __future__ import annotations

import weakref

import numpy as np

from vcsim.errors import VcsimError
from vcsim.projection.assembly import parallel_map
from vcsim.util import memory

BACKENDS = ("numpy", "numba", "llvm", "cuda")
SLICE = 32                      # rows per SELL slice: a CUDA warp, four AVX2 packets
WINDOW = 1024                   # rows sorted by length within windows of this many
CHUNK = 2**18                   # NumPy iterations' element-wise work: contiguous chunks of at least this many
CHUNKS = 8                      # values, at most this many, on the thread pool (as many whatever the threads)


def backend_problem(name: str) -> str | None:
    """Why ``name`` cannot run here (one line naming what to install), or None when it can."""
    if name not in BACKENDS:
        return f"unknown backend {name!r} (known: {', '.join(BACKENDS)})"
    if name == "numpy":
        return None
    if name == "numba":
        try:
            import numba  # noqa: F401
        except ImportError:
            return "backend numba needs Numba: pip install numba"
        return None
    try:
        import drjit as dr
    except ImportError:
        return f"backend {name} needs Dr.Jit: pip install drjit (or mitsuba, which brings it)"
    if name == "llvm" and not dr.has_backend(dr.JitBackend.LLVM):
        return ("backend llvm needs the LLVM library, and Dr.Jit found none: install it (Debian: apt-get install "
                "libllvm19) or set DRJIT_LIBLLVM_PATH, or use --backend numpy")
    if name == "cuda" and not dr.has_backend(dr.JitBackend.CUDA):
        return ("backend cuda needs an NVIDIA GPU with its CUDA driver, and Dr.Jit found none: "
                "use --backend numpy or llvm")
    return None


def pick_backend(name: str | None = None, P=None) -> str:
    """``name`` checked (one line if it cannot run here), or the fastest available: cuda, else numba
    for an operator that factorises per axis (``P``, or any when None), else numpy."""
    if name is None:
        if backend_problem("cuda") is None:
            return "cuda"
        return "numba" if (P is None or factorises(P)) and backend_problem("numba") is None else "numpy"
    problem = backend_problem(name)
    if problem:
        raise VcsimError(problem)
    return name


def factorises(P) -> bool:
    """Whether operator ``P`` runs on the numba backend: one display's, factorised per axis
    (:meth:`~vcsim.projection.LightFieldProjection.factorised`)."""
    return getattr(P, "factorised", lambda: None)() is not None


def backend_for(method: str, name: str | None) -> str | None:
    """The backend a solve by ``method`` iterates on: for ``fast``, ``name`` checked, or None (the
    fastest for the operator, chosen when it is built: :func:`pick_backend`); any other method runs
    on numpy and refuses another backend (one line)."""
    if method == "fast":
        return None if name is None else pick_backend(name)
    if name not in (None, "numpy"):
        raise VcsimError(f"a backend applies to the fast light-field solve, not {method}")
    return "numpy"


_RESIDENT: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()   # operator -> {backend: its Dr.Jit form}


def arrays_for(P, backend: str | None, channels: int):
    """The array operations of the fast solve for operator ``P`` on ``backend`` (None: the fastest).

    On a Dr.Jit backend P and P^T are converted once per operator and kept while it lives, so
    repeated solves on one display (a video, a sweep of targets) start at once.
    """
    backend = pick_backend(backend, P)
    if backend == "numpy":
        return NumpyArrays(P)
    held = _RESIDENT.setdefault(P, {})
    if backend == "numba":
        from vcsim.solvers.compiled import CompiledOperator
        if backend not in held:
            if not factorises(P):
                raise VcsimError("backend numba runs one display's operator that factorises per axis (an eye that "
                                 "does not couple x and y, or the wave model); this one is an explicit matrix (an "
                                 "eye traced across the field, or coupling x and y; several viewers; a chromatic "
                                 "eye): use --backend numpy")
            held[backend] = CompiledOperator(P.factorised(), P.cfg.mask.pixels_per_pinhole)
        return CompiledArrays(P, channels, held[backend])
    if backend not in held:
        held[backend] = DrJitArrays.operator_of(P, backend)
    return DrJitArrays(P, backend, channels, held[backend])


def _module(backend: str):
    """Dr.Jit's array types of ``backend`` (``drjit.llvm`` or ``drjit.cuda``)."""
    import drjit.cuda
    import drjit.llvm
    return drjit.llvm if backend == "llvm" else drjit.cuda


class Iterations:
    """What every backend's arrays share: :meth:`gradient_step` from their ``adjoint``, ``step`` and
    ``extrapolate`` (the extrapolation only when the step does not restart)."""

    def gradient_step(self, y, x, residual, step, factor: float):
        """``(x_new, uphill, y_next)``: the clipped step along ``P^T residual``, the restart test, and
        ``x_new + factor (x_new - x)`` (over ``x``) unless the test restarts (then ``x_new``)."""
        x_new, uphill = self.step(y, x, self.adjoint(residual), step)
        return x_new, uphill, x_new if uphill > 0 else self.extrapolate(x_new, x, factor)


class NumpyArrays(Iterations):
    """The fast solve on NumPy arrays and the operator's own (SciPy, threaded) products.

    :meth:`step` and :meth:`extrapolate` run in place, in contiguous chunks on the thread pool (one
    pass per operation, no temporaries: at 4K they took 47 ms an iteration as whole-array NumPy
    expressions, a third of it): the same operations in the same order, so the same bits.
    """

    def __init__(self, P):
        self.apply, self.adjoint = P.apply, P.adjoint

    @staticmethod
    def put(array: np.ndarray, perceived: bool = False) -> np.ndarray:
        return array

    get = settled = put

    @staticmethod
    def _spans(size: int) -> list[tuple[int, int]]:
        """Contiguous element spans of at least :data:`CHUNK`, at most :data:`CHUNKS` of them."""
        count = max(1, min(CHUNKS, size // CHUNK))
        cuts = np.linspace(0, size, count + 1).astype(int)
        return [(int(lo), int(hi)) for lo, hi in zip(cuts[:-1], cuts[1:])]

    @classmethod
    def _chunks(cls, *arrays: np.ndarray) -> list[tuple[np.ndarray, ...]]:
        flat = [a.reshape(-1) for a in arrays]
        return [tuple(a[lo:hi] for a in flat) for lo, hi in cls._spans(flat[0].size)]

    def step(self, y: np.ndarray, x: np.ndarray, gradient: np.ndarray, step: np.ndarray) -> tuple[np.ndarray, float]:
        """``x_new = clip01(y - step * gradient)`` (written over ``gradient``) and the restart test
        ``(y - x_new) . (x_new - x)``, summed in float64 chunk by chunk in a fixed order."""
        def part(chunk):
            yc, xc, gc, sc = chunk
            np.multiply(gc, sc, out=gc)
            np.subtract(yc, gc, out=gc)
            np.clip(gc, 0.0, 1.0, out=gc)
            moved, uphill = gc - xc, yc - gc
            np.multiply(uphill, moved, out=uphill)
            return float(np.sum(uphill, dtype=np.float64))
        return gradient, sum(parallel_map(part, self._chunks(y, x, gradient, step)))

    def extrapolate(self, x_new: np.ndarray, x: np.ndarray, factor: float) -> np.ndarray:
        """``x_new + factor * (x_new - x)``, written over ``x`` (the iterate it replaces)."""
        def part(chunk):
            nc, xc = chunk
            np.subtract(nc, xc, out=xc)
            np.multiply(xc, factor, out=xc)
            np.add(nc, xc, out=xc)
        parallel_map(part, self._chunks(x_new, x))
        return x

    @staticmethod
    def mean_square(array: np.ndarray) -> float:
        return float(np.mean(array.astype(np.float64) ** 2))

    @staticmethod
    def dot(a: np.ndarray, b: np.ndarray) -> float:
        """sum(a * b), summed by NumPy in float64 (pairwise, in a fixed order): the same bits whatever the
        BLAS, its thread count or its CPU kernels (``np.vdot`` calls BLAS, whose kernels differ)."""
        return float(np.sum(a * b, dtype=np.float64))


class CompiledArrays(NumpyArrays):
    """The fast solve for ``--backend numba`` (:mod:`vcsim.solvers.compiled`): patterns in the view
    layout, one plane per channel (C, n_y, k Q'), perceived images as (C, h, w); the solve's step
    compiled into the adjoint's pass (:meth:`gradient_step`)."""

    def __init__(self, P, channels: int, operator):
        self.operator, self.channels, self.perceived_shape = operator, channels, P.perceived_shape
        self._buffers: list[np.ndarray] = []

    def put(self, array: np.ndarray, perceived: bool = False) -> np.ndarray:
        array = np.asarray(array, dtype=np.float32)
        planes = array[None] if array.ndim == 2 else np.moveaxis(array, 2, 0)
        return np.ascontiguousarray(planes) if perceived else np.stack([self.operator.to_view(p) for p in planes])

    def get(self, array: np.ndarray) -> np.ndarray:
        planes = list(array) if array.shape[1:] == self.perceived_shape else \
            [self.operator.from_view(p) for p in array]
        return planes[0] if self.channels == 1 else np.stack(planes, axis=2)

    def apply(self, view: np.ndarray) -> np.ndarray:
        return np.stack([self.operator.apply(p) for p in view])

    def adjoint(self, perceived: np.ndarray) -> np.ndarray:
        out = np.zeros((perceived.shape[0],) + self.operator.view_shape, dtype=np.float32)
        for plane, target in zip(perceived, out):
            self.operator.adjoint(plane, target)
        return out

    def gradient_step(self, y, x, residual, step, factor: float):
        """The adjoint and the step in one compiled pass per pattern row
        (:meth:`~vcsim.solvers.compiled.CompiledOperator.adjoint`), the extrapolation always
        (over ``x``; the solve takes ``x_new`` on a restart). x_new goes into a third array beside
        ``y`` and ``x``, recycled: the solve's iterates rotate through three arrays, all of them the
        start pattern where no cell sees (the pass leaves those pixels alone; they never move)."""
        if not any(x is b for b in self._buffers) or not any(y is b for b in self._buffers):
            self._buffers = [x] + ([] if y is x else [y])
            self._buffers += [x.copy() for _ in range(3 - len(self._buffers))]
        out = next(b for b in self._buffers if b is not x and b is not y)
        uphill = sum(self.operator.adjoint(plane, o, (yc, xc, sc), factor)
                     for plane, o, yc, xc, sc in zip(residual, out, y, x, step))
        return out, uphill, x


class SlicedMatrix:
    """A CSR matrix in SELL-C-sigma form on a Dr.Jit backend; :meth:`times` is its product, one kernel.

    The rows are sorted by length within windows of :data:`WINDOW` rows (so a slice's rows are
    alike and little is padded, while the lanes stay near each other on the panel), then cut into
    slices of :data:`SLICE`: entry ``q`` of the slice's lane ``l`` lies at ``start[s] + q C + l``,
    padded with zeros on column 0, ``width[s]`` the slice's longest row; ``lane[r]`` is row r's lane.
    """

    def __init__(self, matrix, module):
        self.m = module
        n_rows = self.n_rows = matrix.shape[0]
        self.n_cols = matrix.shape[1]
        indptr = matrix.indptr.astype(np.int64)
        lengths = np.diff(indptr)
        order = np.lexsort((-lengths, np.arange(n_rows) // WINDOW))            # lane -> row
        n_slices = -(-n_rows // SLICE)
        width = np.zeros(n_slices * SLICE, dtype=np.int64)
        width[:n_rows] = lengths[order]
        width = width.reshape(n_slices, SLICE).max(axis=1)
        start = np.concatenate([[0], np.cumsum(width * SLICE)])
        what = f"the {n_rows}x{self.n_cols} matrix in sliced ELLPACK form ({start[-1]:.3g} stored entries)"
        if start[-1] >= 2**32:
            raise VcsimError(f"{what} is beyond the 32-bit indices of the Dr.Jit kernels: use --backend numpy")
        memory.require(8.0 * start[-1], what)
        lane = np.empty(n_rows, dtype=np.int64)
        lane[order] = np.arange(n_rows)                                          # row -> lane
        row_base = start[lane // SLICE] + lane % SLICE - indptr[:-1] * SLICE     # entry e of row r: + e C
        place = np.repeat(row_base, lengths) + np.arange(0, matrix.nnz * SLICE, SLICE)
        values = np.zeros(start[-1], dtype=np.float32)
        columns = np.zeros(start[-1], dtype=np.uint32)
        values[place], columns[place] = matrix.data, matrix.indices
        self.values, self.columns = module.Float(values), module.UInt32(columns)
        self.width, self.start = module.UInt32(width.astype(np.uint32)), module.UInt32(start[:-1].astype(np.uint32))
        self.lane = module.UInt32(lane.astype(np.uint32))

    def times(self, x, channels: int):
        """``M x`` for ``x`` flat (columns x channels, channel fastest): one lane per row and channel."""
        import drjit as dr
        m = self.m
        index = dr.arange(m.UInt32, self.n_rows * channels)
        lane, channel = index // channels, index % channels
        block = lane // SLICE
        base = dr.gather(m.UInt32, self.start, block) + lane % SLICE
        width = dr.gather(m.UInt32, self.width, block)

        def body(q, total):
            at = base + q * SLICE
            seen = dr.gather(m.Float, x, dr.gather(m.UInt32, self.columns, at) * channels + channel)
            return q + 1, total + dr.gather(m.Float, self.values, at) * seen

        _, total = dr.while_loop((m.UInt32(0), dr.zeros(m.Float, self.n_rows * channels)),
                                 lambda q, total: q < width, body)
        dr.eval(total)
        row = dr.arange(m.UInt32, self.n_rows * channels)
        return dr.gather(m.Float, total, dr.gather(m.UInt32, self.lane, row // channels) * channels + row % channels)


class SlicedOperator:
    """One display's explicit operator on a Dr.Jit backend: P and P^T, each a :class:`SlicedMatrix`."""

    def __init__(self, P, module):
        self.forward = SlicedMatrix(P.matrix, module)
        self.backward = SlicedMatrix(P.transposed, module)

    def apply(self, pattern, channels: int):
        return self.forward.times(pattern, channels)

    def adjoint(self, perceived, channels: int):
        return self.backward.times(perceived, channels)


class StackedOperator:
    """Several viewers' stacked operator (:class:`~vcsim.projection.StackedProjection`) on a Dr.Jit
    backend: each viewer's own (:meth:`DrJitArrays.operator_of`: explicit, or Kronecker terms), their
    perceived images one after another and their back-projections summed in the viewers' order, as
    NumPy sums them: the same bits."""

    def __init__(self, viewers: list, module):
        self.m, self.viewers = module, viewers

    def apply(self, pattern, channels: int):
        import drjit as dr
        return dr.concat([viewer.apply(pattern, channels) for viewer in self.viewers])

    def adjoint(self, perceived, channels: int):
        import drjit as dr
        size = dr.width(perceived) // len(self.viewers)                 # one viewer's perceived values
        total = None
        for k, viewer in enumerate(self.viewers):
            block = dr.gather(self.m.Float, perceived, dr.arange(self.m.UInt32, k * size, (k + 1) * size))
            part = viewer.adjoint(block, channels)
            total = part if total is None else total + part
        return total


class KroneckerOperator:
    """The wave model's Kronecker terms (:class:`~vcsim.projection.assembly.KroneckerTerms`) on a
    Dr.Jit backend: NumPy's 1-D products, each a :class:`SlicedMatrix` (a row of L, or of its
    transpose, is one product's channels), its transposes as gathers and its sums in its order."""

    def __init__(self, terms, module):
        self.m, self.terms = module, terms
        self.ay = [SlicedMatrix(a, module) for a in terms.ay_terms]
        self.ax = [SlicedMatrix(a, module) for a in terms.ax_terms]
        self.ax_t = [SlicedMatrix(a, module) for a in terms.ax_terms_t]
        self.ay_t = SlicedMatrix(terms.ay_t, module)
        self.scale = None if terms.row_scale is None else module.Float(terms.row_scale.ravel())

    def _swap(self, x, a: int, b: int, c: int):
        """Flat (a, b, c) -> (b, a, c)."""
        import drjit as dr
        index = dr.arange(self.m.UInt32, a * b * c)
        j, rest = index // (a * c), index % (a * c)
        return dr.gather(self.m.Float, x, ((rest // c) * b + j) * c + rest % c)

    def _scaled(self, x, channels: int):
        import drjit as dr
        return x if self.scale is None else \
            x * dr.gather(self.m.Float, self.scale, dr.arange(self.m.UInt32, dr.width(x)) // channels)

    def apply(self, pattern, channels: int):
        (h, _), (w, n_x) = self.terms.shape_y, self.terms.shape_x
        total = None
        for ay, ax in zip(self.ay, self.ax):                                  # (Ax_r (Ay_r L)^T)^T
            part = ax.times(self._swap(ay.times(pattern, n_x * channels), h, n_x, channels), h * channels)
            total = part if total is None else total + part
        return self._scaled(self._swap(total, w, h, channels), channels)

    def adjoint(self, perceived, channels: int):
        import drjit as dr
        (h, _), (w, n_x) = self.terms.shape_y, self.terms.shape_x
        columns = self._swap(self._scaled(perceived, channels), h, w, channels)          # Y^T
        size = h * n_x * channels
        stacked = dr.zeros(self.m.Float, self.terms.terms * size)
        for r, ax_t in enumerate(self.ax_t):                                             # Y Ax_r
            dr.scatter(stacked, self._swap(ax_t.times(columns, h * channels), n_x, h, channels),
                       dr.arange(self.m.UInt32, r * size, (r + 1) * size))
        return self.ay_t.times(stacked, n_x * channels)


class DrJitArrays(Iterations):
    """The fast solve on Dr.Jit arrays (``llvm`` or ``cuda``): the operator as :class:`SlicedOperator`
    or, for the wave model, :class:`KroneckerOperator`.

    Arrays are flat float32 (pixels row-major, channels fastest); :meth:`settled` evaluates an
    iterate so that each iteration's kernels start from stored values.
    """

    def __init__(self, P, backend: str, channels: int, operator):
        import drjit as dr
        self.dr, self.channels = dr, channels
        self.m = _module(backend)
        self.pattern_shape, self.perceived_shape = P.pattern_shape, P.perceived_shape
        self.operator = operator

    @staticmethod
    def operator_of(P, backend: str):
        """P on ``backend``: its Kronecker terms where it has them, else its explicit matrix; several
        viewers stacked, each viewer's own."""
        module = _module(backend)
        if hasattr(P, "projections"):
            return StackedOperator([DrJitArrays.operator_of(v, backend) for v in P.projections], module)
        terms = P.kronecker_terms
        return SlicedOperator(P, module) if terms is None else KroneckerOperator(terms, module)

    def put(self, array: np.ndarray, perceived: bool = False):
        return self.m.Float(np.ascontiguousarray(array, dtype=np.float32).ravel())

    def get(self, array) -> np.ndarray:
        shape = self.pattern_shape if self.dr.width(array) == np.prod(self.pattern_shape) * self.channels else \
            self.perceived_shape
        return array.numpy().reshape(shape + ((self.channels,) if self.channels > 1 else ()))

    def settled(self, array):
        self.dr.eval(array)
        return array

    def apply(self, pattern):
        return self.operator.apply(pattern, self.channels)

    def adjoint(self, perceived):
        return self.operator.adjoint(perceived, self.channels)

    def step(self, y, x, gradient, step) -> tuple[object, float]:
        x_new = self.settled(self.dr.clip(y - step * gradient, 0.0, 1.0))
        return x_new, self.dot(y - x_new, x_new - x)

    def extrapolate(self, x_new, x, factor: float):
        return self.settled(x_new + factor * (x_new - x))

    def mean_square(self, array) -> float:
        wide = self.m.Float64(array)
        return float(self.dr.mean(wide * wide)[0])

    def dot(self, a, b) -> float:
        return float(self.dr.sum(self.m.Float64(a * b))[0])
