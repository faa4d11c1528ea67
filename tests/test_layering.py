"""The import layering of ``../shared/DESIGN.md``: data flows one way, a module imports only leftwards.

config -> optics -> projection -> solvers -> render -> report/validate -> cli. Each vcsim module (or
package) sits in one layer below; it may import modules of lower layers only (never its own
layer's other members, never a higher one), at module level or inside functions alike.
"""

from __future__ import annotations

import ast
from pathlib import Path

PACKAGE = Path(__file__).resolve().parents[1] / "vcsim"

LAYERS = [
    {"errors", "presets"},                         # the one error type; the presets (TOML data)
    {"memory", "progress"},                        # memory guard, progress bars
    {"outputs"},                                   # the one safe writer
    {"imageio"},                                   # EXR / PNG
    {"eyes"},                                      # eye models (thin lens, Zernike, schematic), PSFs
    {"config"},                                    # the display + eye description
    {"optics", "targets", "diffraction"},          # thin-lens optics, built-in targets, the holes' diffraction
    {"projection", "raysampled", "regime"},        # the analytic operator, the seed's, the regime flags
    {"solvers"},                                   # Eq. 7.4 and the comparison methods
    {"metrics"},                                   # contrast, PSNR, SSIM, FLIP
    {"render"},                                    # Mitsuba scenes, sensors, estimators
    {"report", "sweep", "junit", "validation_report", "eye_report"},
    {"validate", "figures"},
    {"regress"},
    {"bench"},
    {"cli"},
]


def _layer_of(name: str) -> int:
    for index, layer in enumerate(LAYERS):
        if name in layer:
            return index
    raise AssertionError(f"vcsim.{name} is in no layer of tests/test_layering.py: place it")


def _unit(path: Path) -> str:
    """The layered unit of a file: its top-level module or subpackage under vcsim/."""
    return path.relative_to(PACKAGE).parts[0].removesuffix(".py")


def _imports(path: Path) -> set[str]:
    found = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.ImportFrom) and node.module and node.module.split(".")[0] == "vcsim":
            parts = node.module.split(".")
            found |= {parts[1]} if len(parts) > 1 else {alias.name for alias in node.names}
        elif isinstance(node, ast.Import):
            found |= {a.name.split(".")[1] for a in node.names if a.name.startswith("vcsim.")}
    return found - {"__version__"}


def test_every_module_imports_only_from_lower_layers():
    wrong = []
    for path in sorted(PACKAGE.rglob("*.py")):
        if path.parent == PACKAGE and path.name == "__init__.py":
            continue
        unit = _unit(path)
        for name in _imports(path) - {unit}:
            if _layer_of(name) >= _layer_of(unit):
                wrong.append(f"{path.relative_to(PACKAGE.parent)} imports vcsim.{name}")
    assert not wrong, "imports against the layering:\n" + "\n".join(wrong)


def test_the_layering_covers_every_module():
    units = {_unit(p) for p in PACKAGE.rglob("*.py")} - {"__init__", "__main__"}
    for unit in units:
        _layer_of(unit)
