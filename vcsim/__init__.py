"""vcsim: simulate and check vision-correcting light-field displays (Huang et al., SIGGRAPH 2014).

Two halves check each other: the analytic solver (:mod:`vcsim.projection`, :mod:`vcsim.solvers`)
and the physically based validation (:mod:`vcsim.render`, :mod:`vcsim.validate`). Data flows one
way: config -> hardware (panel, mask, spacer, eye, optics) -> projection -> solvers -> render ->
validate -> reports. What a script needs is importable from here (loaded on first use)::

    import vcsim
    hw = vcsim.build_hardware("ipod-touch4", ["spacer.index=1.49"])
    target = vcsim.make_target("camera", hw.cfg.lightfield_width, hw.cfg.lightfield_height)
    result = vcsim.solve(vcsim.projection_for(hw), target)           # Eq. 7.4
    photo = vcsim.render_perceived(hw, result.pattern)              # Mitsuba 3, hole sampling
    run = vcsim.run_validation(hw, target)                          # render vs predict, 3 cases

===================== ======================================================================
name                  what it is
===================== ======================================================================
load_config           a preset or TOML file, with ``SECTION.KEY=VALUE`` overrides
build_hardware        the objects a config describes, built once (:class:`Hardware`)
LightFieldProjection  the analytic operator P (thesis Eq. 7.4); ``projection_for`` picks the
                      per-channel one for a chromatic eye
solve, solve_method   Eq. 7.4 on any operator; every ``vcsim solve`` method judged one way
render_perceived      the rendered perceived image of a pattern, with its per-cell variance
run_validation        solve, render, compare (``vcsim validate``); ``write_validation`` writes it
make_target           a built-in target; ``read_image`` / ``write_exr`` / ``write_png`` the files
VcsimError            the one error type: a one-line refusal
===================== ======================================================================
"""

import importlib
import importlib.abc
import importlib.util
import sys

from vcsim.errors import VcsimError
from vcsim.version import __version__

_API = {   # public name -> the module that defines it (imported when the name is first used)
    "DisplayConfig": "vcsim.config", "load_config": "vcsim.config",
    "Hardware": "vcsim.hardware", "build_hardware": "vcsim.hardware",
    "LightFieldProjection": "vcsim.projection", "projection_for": "vcsim.projection",
    "solve": "vcsim.solvers", "solve_method": "vcsim.solvers",
    "render_perceived": "vcsim.render",
    "run_validation": "vcsim.validate", "write_validation": "vcsim.validate",
    "make_target": "vcsim.images.targets", "read_image": "vcsim.images.io", "write_exr": "vcsim.images.io",
    "write_png": "vcsim.images.io",
}
__all__ = ["VcsimError", "__version__", *_API]


def __getattr__(name: str):
    if name in _API:
        return getattr(importlib.import_module(_API[name]), name)
    raise AttributeError(f"module 'vcsim' has no attribute {name!r}")


def __dir__():
    return sorted(__all__)


MOVED = {   # an earlier import path -> the module's home in the package layout (the old path still works)
    "vcsim.metrics": "vcsim.images.metrics", "vcsim.imageio": "vcsim.images.io",
    "vcsim.targets": "vcsim.images.targets",
    "vcsim.regime": "vcsim.optics.regime", "vcsim.diffraction": "vcsim.optics.wave",
    "vcsim.raysampled": "vcsim.projection.raysampled", "vcsim.regress": "vcsim.validate.regress",
    "vcsim.junit": "vcsim.validate.junit", "vcsim.validation_report": "vcsim.validate.report",
    "vcsim.eye_report": "vcsim.reports.eye", "vcsim.outputs": "vcsim.util.outputs", "vcsim.memory": "vcsim.util.memory",
    "vcsim.progress": "vcsim.util.progress", "vcsim.sweep": "vcsim.util.sweep",
}


class _MovedModules(importlib.abc.MetaPathFinder, importlib.abc.Loader):
    """``import vcsim.metrics`` (and every path of :data:`MOVED`) gives the module at its new home."""

    def find_spec(self, name, path=None, target=None):
        return importlib.util.spec_from_loader(name, self) if name in MOVED else None

    def create_module(self, spec):
        return importlib.import_module(MOVED[spec.name])

    def exec_module(self, module):
        pass


sys.meta_path.append(_MovedModules())
