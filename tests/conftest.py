"""Shared fixtures: the renderer (a usable Mitsuba back-end, or one failure line) and a seeded generator."""

import os
import sys

if os.environ.get("PYTEST_XDIST_WORKER") and "numpy" not in sys.modules:
    # Two test processes on two cores: OpenBLAS's own threads would spin-wait against the other
    # process (a pair of heavy test files ran 1.2-1.6x slower with them). Set before NumPy loads it.
    os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import numpy as np  # noqa: E402
import pytest


@pytest.fixture(scope="session")
def renderer():
    """Mitsuba with a working vectorised back-end, or one clear failure line (never a silent skip)."""
    from vcsim.errors import VcsimError
    from vcsim.render import use_variant
    try:
        mi = use_variant()
    except VcsimError as exc:
        pytest.fail(f"render tests need Mitsuba 3 with LLVM >= 17 or CUDA: {exc}", pytrace=False)
    if mi.variant().startswith("scalar"):
        pytest.fail("render tests need a vectorised Mitsuba variant; only scalar_rgb is usable here "
                    "(install libllvm19)", pytrace=False)
    return mi


@pytest.fixture
def rng():
    return np.random.default_rng(12345)
