"""The package's shape (``../shared/DESIGN.md``): data flows one way, no two files import each other.

config -> hardware -> optics, images -> projection -> solvers -> render -> reports -> validate ->
figures -> bench -> cli. Each top-level module or subpackage sits in one layer; its files import
only from lower layers (never another member of their own layer, never a higher one), at module
level or inside functions alike. Across all files no import circle is allowed, inside a package
too: a file's import of ``vcsim.a.b`` counts as importing ``vcsim/a/b.py`` and the ``vcsim/a``
package's ``__init__`` it runs (unless the file is inside ``vcsim/a`` itself). And the size
limits: at most 6 modules directly in ``vcsim/``, no file over 700 lines, no function over 80.
"""

from __future__ import annotations

import ast
from pathlib import Path

PACKAGE = Path(__file__).resolve().parents[1] / "vcsim"

LAYERS = [
    {"errors", "version", "presets"},              # the one error type, the version, the presets (TOML data)
    {"util"},                                      # the safe writer, memory guard, progress, sweeps
    {"eyes"},                                      # eye models, built from plain parameters
    {"config"},                                    # the display + eye description (data)
    {"hardware", "optics", "images"},              # the objects built from it; optics; images and metrics
    {"projection"},                                # the analytic operator
    {"solvers"},                                   # Eq. 7.4 and the comparison methods
    {"render"},                                    # Mitsuba scenes, sensors, estimators
    {"reports"},                                   # the demo, the eye's report, the one matplotlib set-up
    {"validate"},                                  # render-and-compare, its report, regression, JUnit
    {"figures"},
    {"bench"},
    {"cli"},
]
MAX_TOP_LEVEL_MODULES, MAX_FILE_LINES, MAX_FUNCTION_LINES = 6, 700, 80


def _layer_of(name: str) -> int:
    for index, layer in enumerate(LAYERS):
        if name in layer:
            return index
    raise AssertionError(f"vcsim.{name} is in no layer of tests/test_layering.py: place it")


def _module_of(path: Path) -> str:
    parts = list(path.relative_to(PACKAGE.parent).with_suffix("").parts)
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


MODULES = {_module_of(p): p for p in PACKAGE.rglob("*.py")}


def _imported(path: Path) -> set[str]:
    """The vcsim modules a file imports, by name (``from vcsim.a import b`` is ``vcsim.a.b`` when b
    is a module, else ``vcsim.a``); ``vcsim/__init__.py``'s lazy API counts as imports too."""
    found = set()
    tree = ast.parse(path.read_text())
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom) and node.module and node.module.split(".")[0] == "vcsim":
            for alias in node.names:
                name = f"{node.module}.{alias.name}"
                found.add(name if name in MODULES else node.module)
        elif isinstance(node, ast.Import):
            found |= {a.name for a in node.names if a.name.split(".")[0] == "vcsim"}
        elif isinstance(node, ast.Assign) and path == PACKAGE / "__init__.py" and isinstance(node.value, ast.Dict):
            found |= {v.value for v in node.value.values if isinstance(v, ast.Constant)}
    return {name for name in found if name in MODULES}


def _edges(path: Path) -> set[str]:
    """What importing the file's imports runs: each module and the package ``__init__`` files
    above it, except the importing file's own packages."""
    own = _module_of(path)
    out = set()
    for name in _imported(path):
        parts = name.split(".")
        for i in range(2, len(parts) + 1):
            prefix = ".".join(parts[:i])
            if prefix in MODULES and not (own + ".").startswith(prefix + ".") and prefix != own:
                out.add(prefix)
    return out


def _unit(module: str) -> str:
    return module.split(".")[1] if "." in module else "__init__"


def test_every_module_imports_only_from_lower_layers():
    wrong = []
    for module, path in sorted(MODULES.items()):
        if module == "vcsim":
            continue
        unit = _unit(module)
        for name in {_unit(m) for m in _imported(path)} - {unit}:
            if _layer_of(name) >= _layer_of(unit):
                wrong.append(f"{path.relative_to(PACKAGE.parent)} imports vcsim.{name}")
    assert not wrong, "imports against the layering:\n" + "\n".join(wrong)


def test_the_layering_covers_every_module():
    for module in MODULES:
        if module != "vcsim":
            _layer_of(_unit(module))


def _cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """Strongly connected components of more than one node (Tarjan), each an import circle."""
    index, low, stack, on, out, counter = {}, {}, [], set(), [], [0]

    def visit(v):
        index[v] = low[v] = counter[0]
        counter[0] += 1
        stack.append(v)
        on.add(v)
        for w in graph.get(v, ()):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            component = []
            while True:
                w = stack.pop()
                on.discard(w)
                component.append(w)
                if w == v:
                    break
            if len(component) > 1:
                out.append(sorted(component))
    for v in sorted(graph):
        if v not in index:
            visit(v)
    return out


def test_no_import_circle_between_any_two_files():
    graph = {module: _edges(path) for module, path in MODULES.items()}
    assert not _cycles(graph), "import circles:\n" + "\n".join(" <-> ".join(c) for c in _cycles(graph))


def test_the_circle_check_finds_a_circle_inside_a_package():
    assert _cycles({"vcsim.eyes.a": {"vcsim.eyes.b"}, "vcsim.eyes.b": {"vcsim.eyes.a"}, "vcsim.x": set()}) == [
        ["vcsim.eyes.a", "vcsim.eyes.b"]]


def test_sizes():
    top = sorted(p.name for p in PACKAGE.glob("*.py"))
    assert len(top) <= MAX_TOP_LEVEL_MODULES, top
    long_files = {str(p.relative_to(PACKAGE)): n for p in PACKAGE.rglob("*.py")
                  if (n := len(p.read_text().splitlines())) > MAX_FILE_LINES}
    assert not long_files, long_files
    long_functions = {f"{p.relative_to(PACKAGE)}:{node.name}": node.end_lineno - node.lineno + 1
                      for p in PACKAGE.rglob("*.py") for node in ast.walk(ast.parse(p.read_text()))
                      if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef))
                      and node.end_lineno - node.lineno + 1 > MAX_FUNCTION_LINES}
    assert not long_functions, long_functions


def test_earlier_import_paths_still_work():
    """The paths the README and users named before the package layout load the modules' new homes."""
    import importlib

    import vcsim
    for old, new in vcsim.MOVED.items():
        assert importlib.import_module(old) is importlib.import_module(new)
    from vcsim.metrics import cell_z_test  # noqa: F401

    from vcsim.config import eye_model  # noqa: F401 -- named in the README
    from vcsim.projection import LightFieldProjection  # noqa: F401
