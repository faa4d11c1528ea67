"""Physically based photographs of the hardware with Mitsuba 3 (the validation half of vcsim).

:func:`use_variant` picks and checks a Mitsuba variant: ``llvm_ad_rgb`` on the CPU by default,
``cuda_ad_rgb`` when a GPU is present, ``scalar_rgb`` as a last resort. Dr.Jit's LLVM back-end
needs a working libLLVM: LLVM 14 is refused and 15/16 abort at the first render on this code
("Cannot select: f32 = fminimum"); Debian's ``libllvm19`` works. Without one, vcsim says so in a
line instead of crashing.

The eye models other than the thin lens are vcsim's Python sensor plugins ``zernike_eye`` and
``schematic_eye`` (:mod:`vcsim.render.sensors`), registered by :func:`use_variant` and, when a
Mitsuba variant is already set, by ``import vcsim.render`` itself (:func:`register_plugins`): scenes
that use them load only after ``import vcsim.render`` -- the ``mitsuba`` command alone cannot load
Python plugins.
"""

from __future__ import annotations

from vcsim.render.estimators import DEFAULT_SAMPLES, ESTIMATORS, check_render, render_perceived
from vcsim.render.variants import VARIANTS, default_variant, register_plugins, use_variant

__all__ = ["DEFAULT_SAMPLES", "ESTIMATORS", "VARIANTS", "check_render", "default_variant", "register_plugins",
           "render_perceived", "use_variant"]


def _register_if_mitsuba_is_set() -> None:
    import sys
    mi = sys.modules.get("mitsuba")
    if mi is not None and callable(getattr(mi, "variant", None)) and mi.variant():
        register_plugins(mi)


_register_if_mitsuba_is_set()
