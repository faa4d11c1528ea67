"""Mitsuba variants: :func:`use_variant` picks and checks one (``llvm_ad_rgb`` on the CPU by
default, ``cuda_ad_rgb`` when a GPU is present, ``scalar_rgb`` as a last resort) and registers
vcsim's sensor plugins for it. Dr.Jit's LLVM back-end needs a working libLLVM: LLVM 14 is refused
and 15/16 abort at the first render on this code ("Cannot select: f32 = fminimum"); Debian's
``libllvm19`` works. Without one, vcsim says so in a line instead of crashing."""

from __future__ import annotations

from vcsim.errors import VcsimError, one_line

VARIANTS = ("llvm_ad_rgb", "cuda_ad_rgb", "scalar_rgb")
_LLVM_HINT = ("install a working LLVM (Debian: apt-get install libllvm19) or set DRJIT_LIBLLVM_PATH, "
              "or use the scalar_rgb variant")


MIN_LLVM = (17, 0, 0)


def _llvm_ok() -> bool:
    """A libLLVM that Dr.Jit loaded and that renders (>= 17; 15 and 16 abort in Mitsuba 3.6+)."""
    import drjit as dr
    return bool(dr.has_backend(dr.JitBackend.LLVM)) and tuple(dr.detail.llvm_version()) >= MIN_LLVM


def _cuda_ok() -> bool:
    import drjit as dr
    return bool(dr.has_backend(dr.JitBackend.CUDA))


def default_variant() -> str:
    """``cuda_ad_rgb`` with a GPU, else ``llvm_ad_rgb`` with a usable LLVM, else ``scalar_rgb``."""
    if _cuda_ok():
        return "cuda_ad_rgb"
    return "llvm_ad_rgb" if _llvm_ok() else "scalar_rgb"


def use_variant(variant: str | None = None):
    """Import Mitsuba with ``variant`` (default: :func:`default_variant`) and return the module."""
    try:
        import mitsuba as mi
    except ImportError as exc:
        if isinstance(exc.__context__, KeyboardInterrupt):      # Ctrl-C while Mitsuba loads
            raise KeyboardInterrupt from None
        import importlib.util
        if importlib.util.find_spec("mitsuba") is None:
            raise VcsimError("Mitsuba 3 is not installed; pip install mitsuba") from None
        raise VcsimError(f"Mitsuba 3 is installed but failed to load: {one_line(exc)}") from None
    variant = default_variant() if variant is None else variant
    if variant not in VARIANTS:
        raise VcsimError(f"unknown Mitsuba variant {variant!r} (known: {', '.join(VARIANTS)})")
    if variant.startswith("llvm") and not _llvm_ok():
        raise VcsimError(f"Mitsuba variant {variant} needs LLVM >= 17, and Dr.Jit found none usable: {_LLVM_HINT}")
    if variant.startswith("cuda") and not _cuda_ok():
        raise VcsimError(f"Mitsuba variant {variant} needs a CUDA GPU and none was found")
    if variant not in mi.variants():
        raise VcsimError(f"this Mitsuba build has no variant {variant} (it has: {', '.join(mi.variants())})")
    mi.set_variant(variant)
    register_plugins(mi)
    return mi


def register_plugins(mi=None) -> None:
    """Register vcsim's Python sensors (``zernike_eye``, ``schematic_eye``, :mod:`vcsim.render.sensors`)
    for Mitsuba's current variant. :func:`use_variant` calls it, and so does ``import vcsim.render``
    when a variant is already set: scenes with those sensors load only after that (the ``mitsuba``
    command alone cannot load Python plugins)."""
    from vcsim.render.sensors import register
    register(mi)
