"""The fast solve on Dr.Jit arrays (``--backend llvm``, ``cuda`` where a GPU is present: the same
kernels): P and P^T bit-identical with the NumPy/SciPy products on the CPU (on a GPU, whose
compiler may fuse a multiply and an add, within 1e-6), the solve's pattern within 1e-5 of the
NumPy path (measured on the CPU: equal), deterministic, and refused where it does not apply."""

from __future__ import annotations

import numpy as np
import pytest

from vcsim.config import load_config
from vcsim.errors import VcsimError
from vcsim.images.patterns import scaled_target
from vcsim.images.targets import make_target
from vcsim.projection import LightFieldProjection, StackedProjection, offset_configs
from vcsim.solvers.backends import arrays_for, backend_problem, pick_backend
from vcsim.solvers.lightfield import solve_fast

SMALL = 24      # pinholes per side
COMA = ["eye.model=zernike", "eye.zernike_um=[0,0,0,0,1.0,0,0,0.6]"]
DRJIT = [pytest.param(name, marks=pytest.mark.skipif(backend_problem(name) is not None, reason=f"no {name} backend"))
         for name in ("llvm", "cuda")]


@pytest.fixture(params=DRJIT)
def backend(request):
    return request.param


@pytest.fixture(scope="module", params=["thin-lens", "zernike coma"])
def projection(request):
    overrides = [] if request.param == "thin-lens" else COMA
    return LightFieldProjection(load_config("ipod-touch4", overrides).cropped(SMALL, SMALL - 4))


def _products_match(P, backend: str, channels: int, seed: int) -> None:
    """P l and P^T y on ``backend`` are NumPy's: to the bit on llvm, within 1e-6 on a GPU."""
    rng = np.random.default_rng(seed)
    shape = () if channels == 1 else (channels,)
    pattern = rng.random(P.pattern_shape + shape).astype(np.float32)
    perceived = rng.random(P.perceived_shape + shape).astype(np.float32)
    arrays = arrays_for(P, backend, channels)
    tolerance = 0.0 if backend == "llvm" else 1e-6
    for ours, numpys in ((arrays.apply(arrays.put(pattern)), P.apply(pattern)),
                         (arrays.adjoint(arrays.put(perceived)), P.adjoint(perceived))):
        np.testing.assert_allclose(arrays.get(ours), numpys, rtol=tolerance, atol=0)


def _solve_matches(P, goal: np.ndarray, backend: str) -> None:
    """The fast solve on ``backend``: NumPy's iterations, and its pattern (to the bit on llvm)."""
    reference, ours = solve_fast(P, goal, backend="numpy"), solve_fast(P, goal, backend=backend)
    assert ours.iterations == reference.iterations > 10
    assert np.abs(ours.pattern - reference.pattern).max() <= (0.0 if backend == "llvm" else 1e-5)


@pytest.mark.parametrize("channels", [1, 3])
def test_products_are_scipys_to_the_bit(projection, channels, backend):
    _products_match(projection, backend, channels, seed=3)


@pytest.mark.parametrize("colour", [False, True])
def test_solve_matches_the_numpy_path_and_repeats_itself(projection, colour, backend):
    h, w = projection.perceived_shape
    goal = scaled_target(make_target("astronaut" if colour else "camera", w, h), 0.0)
    reference = solve_fast(projection, goal, backend="numpy")
    first = solve_fast(projection, goal, backend=backend)
    again = solve_fast(projection, goal, backend=backend)
    assert first.iterations == reference.iterations > 10
    assert np.abs(first.pattern - reference.pattern).max() <= 1e-5
    assert abs(first.objective - reference.objective) <= 1e-5 * reference.objective
    assert np.array_equal(first.pattern, again.pattern)


def test_the_default_backend_is_cuda_with_a_gpu_else_numba_where_the_operator_factorises(projection):
    """cuda where a GPU is present; else numba (installed with vcsim) for an operator that factorises
    per axis (the thin lens), numpy for one that does not (the coma eye's explicit matrix)."""
    cpu = "numba" if projection.factorised() is not None else "numpy"
    assert pick_backend(None, projection) == ("cuda" if backend_problem("cuda") is None else cpu)


@pytest.mark.parametrize("optics", ["none", "wave"])
def test_stacked_viewers_solve_on_drjit_like_numpy(optics, backend):
    """Several viewers' stacked operator, each viewer's own on Dr.Jit (explicit, or the wave model's
    Kronecker terms): the products and the pattern like NumPy's (bit for bit on the CPU: P^T y
    summed over the viewers in their order on both)."""
    cfg = load_config("ipod-touch4", [f"optics.diffraction={optics}"]).cropped(SMALL)
    stacked = StackedProjection([LightFieldProjection(c) for c in offset_configs(cfg, [-5.0, 5.0])])
    _products_match(stacked, backend, 1, seed=4)
    h, w = stacked.block_shape
    _solve_matches(stacked, np.concatenate([scaled_target(make_target("camera", w, h), 0.0)] * 2), backend)


def test_a_backend_that_cannot_run_names_what_to_install(monkeypatch):
    import sys

    import drjit
    monkeypatch.setattr(drjit, "has_backend", lambda _: False)
    assert "apt-get install libllvm19" in backend_problem("llvm")
    assert "NVIDIA GPU" in backend_problem("cuda") and backend_problem("numpy") is None
    with pytest.raises(VcsimError, match="backend llvm needs the LLVM library"):
        pick_backend("llvm")
    monkeypatch.setitem(sys.modules, "drjit", None)              # Dr.Jit not installed at all
    assert backend_problem("llvm") == "backend llvm needs Dr.Jit: pip install drjit (or mitsuba, which brings it)"
    monkeypatch.setitem(sys.modules, "numba", None)              # nor Numba
    assert backend_problem("numba") == "backend numba needs Numba: pip install numba"
    assert pick_backend(None) == "numpy"


@pytest.mark.parametrize("eye", ["thin-lens", "zernike coma"])
@pytest.mark.parametrize("channels", [1, 3])
def test_the_wave_models_kronecker_terms_run_on_drjit_like_numpy(eye, channels, backend):
    """The wave model's operator (Kronecker terms: exact for the thin lens, truncated for coma) runs
    its 1-D products on Dr.Jit in NumPy's order: products and pattern to the bit on the CPU."""
    overrides = ["optics.diffraction=wave"] + ([] if eye == "thin-lens" else COMA)
    P = LightFieldProjection(load_config("ipod-touch4", overrides).cropped(SMALL, SMALL - 4))
    assert P.kronecker_terms is not None
    _products_match(P, backend, channels, seed=5)
    if channels == 1:
        h, w = P.perceived_shape
        _solve_matches(P, scaled_target(make_target("camera", w, h), 0.0), backend)
