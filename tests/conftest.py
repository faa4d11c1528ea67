"""Shared fixtures: the renderer (a usable Mitsuba back-end, or one failure line) and a seeded generator."""

import numpy as np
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
