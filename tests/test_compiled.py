"""The numba backend (``--backend numba``, :mod:`vcsim.solvers.compiled`): the operator's per-axis
products compiled for the CPU's vector units, checked against the NumPy path's explicit matrix.

P l and P^T y within 5e-6 of their largest value (the same float32 sums in another order; the
coupled eye's truncated terms have signs, so they cancel: 2.4e-6 measured), the adjoint
identity, white in the interior; the solve reaches the NumPy path's objective and perceived image
(its pattern is not unique: 25 views per cell, so it may differ by a fraction of a display level);
deterministic whatever the number of threads; refused, in one line, where it does not apply."""

from __future__ import annotations

import numpy as np
import pytest

import vcsim.projection.assembly as assembly
from vcsim.config import load_config
from vcsim.errors import VcsimError
from vcsim.images.patterns import scaled_target
from vcsim.images.targets import make_target
from vcsim.projection import LightFieldProjection, StackedProjection, offset_configs, projection_for
from vcsim.solvers.backends import NumpyArrays, arrays_for
from vcsim.solvers.lightfield import solve_fast

SMALL = 24      # pinholes per side
COMA = ["eye.model=zernike", "eye.zernike_um=[0,0,0,0,1.0,0,0,0.6]"]
OPERATORS = {   # operators that factorise per axis
    "thin lens": [],
    "defocus and astigmatism at 0/90 deg": ["eye.model=zernike", "eye.zernike_um=[0,0,0,0,1.0,0.4]"],
    "wave, thin lens": ["optics.diffraction=wave"],
    "wave, coma (truncated terms, rows rescaled)": ["optics.diffraction=wave", *COMA],
}


@pytest.fixture(scope="module", params=list(OPERATORS))
def projection(request):
    return LightFieldProjection(load_config("ipod-touch4", OPERATORS[request.param]).cropped(SMALL, SMALL - 4))


def _random(P, channels: int, seed: int) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    shape = () if channels == 1 else (channels,)
    return (rng.random(P.pattern_shape + shape).astype(np.float32),
            rng.random(P.perceived_shape + shape).astype(np.float32))


@pytest.mark.parametrize("channels", [1, 3])
def test_products_are_the_explicit_matrixs(projection, channels):
    pattern, perceived = _random(projection, channels, seed=1)
    arrays = arrays_for(projection, "numba", channels)
    ours = arrays.get(arrays.apply(arrays.put(pattern)))
    back = arrays.get(arrays.adjoint(arrays.put(perceived, perceived=True)))
    for got, reference in ((ours, projection.apply(pattern)), (back, projection.adjoint(perceived))):
        assert got.shape == reference.shape
        assert np.abs(got - reference).max() <= 5e-6 * np.abs(reference).max()


def test_the_adjoint_is_exact_and_white_stays_white(projection):
    pattern, perceived = _random(projection, 1, seed=2)
    arrays = arrays_for(projection, "numba", 1)
    forward = arrays.get(arrays.apply(arrays.put(pattern))).astype(np.float64)
    back = arrays.get(arrays.adjoint(arrays.put(perceived, perceived=True))).astype(np.float64)
    assert np.sum(forward * perceived) == pytest.approx(np.sum(back * pattern), rel=1e-6)
    white = arrays.get(arrays.apply(arrays.put(np.ones(projection.pattern_shape, dtype=np.float32))))
    assert np.abs(white[projection.interior()] - 1.0).max() <= 1e-5


def test_another_number_of_views():
    """4 x 4 pixels per pinhole on a 96 x 72 panel: the view layout for another k."""
    P = LightFieldProjection(load_config("ipod-touch4", ["mask.pixels_per_pinhole=4", "panel.width_px=96",
                                                        "panel.height_px=72"]))
    pattern, perceived = _random(P, 1, seed=3)
    arrays = arrays_for(P, "numba", 1)
    forward, back = P.apply(pattern), P.adjoint(perceived)
    assert np.abs(arrays.get(arrays.apply(arrays.put(pattern))) - forward).max() <= 5e-6 * forward.max()
    assert np.abs(arrays.get(arrays.adjoint(arrays.put(perceived, perceived=True))) - back).max() <= 5e-6 * back.max()


@pytest.mark.parametrize("channels", [1, 3])
def test_one_fused_step_is_the_numpy_paths_step(projection, channels):
    """The adjoint, clipped step and extrapolation in one pass (its rows and columns that no cell
    sees left alone) against NumPy's three passes, from a y and x that agree where no cell sees."""
    y, residual = _random(projection, channels, seed=4)
    rng = np.random.default_rng(5)
    weight = projection.adjoint(np.ones(projection.perceived_shape))
    unseen = (weight == 0)[..., None] if channels == 3 else weight == 0
    x = np.where(unseen, y, rng.random(y.shape)).astype(np.float32)
    step = np.where(unseen, 0, rng.random(y.shape)).astype(np.float32)
    reference = NumpyArrays(projection).gradient_step(y.copy(), x.copy(), residual, step.copy(), 0.4)
    arrays = arrays_for(projection, "numba", channels)
    ours = arrays.gradient_step(*(arrays.put(a) for a in (y, x)), arrays.put(residual, perceived=True),
                                arrays.put(step), 0.4)
    assert ours[1] == pytest.approx(reference[1], rel=1e-4, abs=1e-6)       # the restart test
    assert np.abs(arrays.get(ours[0]) - reference[0]).max() <= 1e-5        # x_new
    extrapolated = NumpyArrays(projection).extrapolate(reference[0].copy(), x.copy(), 0.4)
    assert np.abs(arrays.get(ours[2]) - extrapolated).max() <= 1e-5


def test_the_adjoint_keeps_one_pinhole_rows_window_of_cell_rows():
    """The cells a pinhole's rows see move down with it: the adjoint holds a few cell rows' U, not all."""
    P = LightFieldProjection(load_config("ipod-touch4"), explicit=False)
    operator = arrays_for(P, "numba", 1).operator
    assert operator.ring <= operator.h // 8


def test_the_adjoints_ring_is_a_cache_so_any_size_gives_the_same_product(projection, monkeypatch):
    """A cell row's U missing from the ring is computed again: the ring's size sets the speed only."""
    _, perceived = _random(projection, 1, seed=4)
    arrays = arrays_for(projection, "numba", 1)         # its operator is kept with the projection
    reference = arrays.get(arrays.adjoint(arrays.put(perceived, perceived=True)))
    for ring in (1, 2, arrays.operator.h):
        monkeypatch.setattr(arrays.operator, "ring", ring)
        assert np.array_equal(arrays.get(arrays.adjoint(arrays.put(perceived, perceived=True))), reference), ring


@pytest.mark.parametrize("colour", [False, True])
def test_the_solve_reaches_the_numpy_paths_objective_and_image(colour):
    P = LightFieldProjection(load_config("ipod-touch4").cropped(SMALL, SMALL - 4))
    h, w = P.perceived_shape
    goal = scaled_target(make_target("astronaut" if colour else "camera", w, h), 0.0)
    reference, ours = solve_fast(P, goal, backend="numpy"), solve_fast(P, goal, backend="numba")
    assert ours.iterations == reference.iterations > 10
    assert ours.objective == pytest.approx(reference.objective, rel=1e-5)
    assert np.abs(ours.perceived - reference.perceived).max() <= 1e-5
    assert np.abs(ours.pattern - reference.pattern).max() <= 1e-3          # < 1/4 of an 8-bit level


def test_the_same_solve_is_the_same_pattern_whatever_the_threads(monkeypatch):
    P = LightFieldProjection(load_config("ipod-touch4", ["optics.diffraction=wave"]).cropped(SMALL, SMALL - 4))
    h, w = P.perceived_shape
    goal = scaled_target(make_target("camera", w, h), 0.0)
    first, again = solve_fast(P, goal, backend="numba"), solve_fast(P, goal, backend="numba")
    monkeypatch.setattr(assembly, "_THREADS", 1)
    monkeypatch.setattr(assembly, "_POOL", None)
    alone = solve_fast(P, goal, backend="numba")
    assert np.array_equal(first.pattern, again.pattern) and np.array_equal(first.pattern, alone.pattern)


def test_operators_that_do_not_factorise_are_refused_in_one_line():
    small = load_config("ipod-touch4").cropped(SMALL)
    refused = {
        "an eye coupling x and y": LightFieldProjection(load_config("ipod-touch4", COMA).cropped(SMALL)),
        "an eye traced across the field": LightFieldProjection(
            load_config("ipod-touch4", ["eye.model=schematic"]).cropped(8)),
        "several viewers": StackedProjection([LightFieldProjection(c) for c in offset_configs(small, [-5.0, 5.0])]),
        "a chromatic eye": projection_for(load_config("ipod-touch4", ["eye.chromatic=true"]).cropped(8)),
    }
    for name, P in refused.items():
        with pytest.raises(VcsimError, match="backend numba runs one display's operator that factorises") as caught:
            arrays_for(P, "numba", 1)
        assert "\n" not in str(caught.value), name


def test_the_explicit_matrix_waits_until_asked():
    """``explicit=False``: the terms alone, the matrix built on first use and the same as built at once."""
    cfg = load_config("ipod-touch4").cropped(SMALL)
    deferred = LightFieldProjection(cfg, explicit=False)
    assert deferred._matrix is None and deferred.factorised() is not None
    arrays_for(deferred, "numba", 1)
    assert deferred._matrix is None                                   # the numba backend never needed it
    assert (deferred.matrix != LightFieldProjection(cfg).matrix).nnz == 0
