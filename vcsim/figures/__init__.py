"""The thesis' figures, one module each.

Every module defines ``NAME``, ``DEFAULT_CONFIG`` and ``make(out, *, config, overrides, scheduler,
quick) -> dict``: it computes the figure's data (independent solves go through
:func:`vcsim.util.sweep.map_tasks`), writes ``out/NAME.png`` and ``out/NAME.csv`` (header row first)
with :func:`vcsim.figures.common.write_figure`, and returns a JSON-able summary (seed numbers
beside ours, regime flags), which :func:`make_figure` writes to ``out/NAME.json``. It also says
what options mean for it: ``SWEEPS`` (its tasks go through :mod:`vcsim.util.sweep`, so ``--scheduler``
applies), ``SETS`` and ``QUICK_SETS`` (the config keys it sets itself, always and with ``quick``:
a user's ``--set`` of one would be silently replaced, so :func:`check_figure_options` refuses it).
"""

from __future__ import annotations

import importlib
from pathlib import Path

from vcsim.config import load_config, parse_override
from vcsim.errors import VcsimError
from vcsim.util.outputs import json_text

FIGURES = {
    "conditioning": "vcsim.figures.conditioning",
    "mtf": "vcsim.figures.mtf",
    "tradeoff": "vcsim.figures.tradeoff",
    "blur-sweep": "vcsim.figures.blur_sweep",
    "methods": "vcsim.figures.methods",
    "depth-range": "vcsim.figures.depth_range",
    "off-axis": "vcsim.figures.off_axis",
    "chromatic": "vcsim.figures.chromatic",
    "zernike-terms": "vcsim.figures.zernike_terms",
    "astigmatism-range": "vcsim.figures.astigmatism_range",
    "diffraction": "vcsim.figures.diffraction",
    "field": "vcsim.figures.field",
    "loop": "vcsim.figures.loop",
}
FIGURE_OUTPUTS = ("png", "csv", "json")     # each figure writes NAME.png, NAME.csv, NAME.json


def figure_names(name: str) -> list[str]:
    """``all`` or one known figure name, as a list; an unknown name is a one-line error."""
    if name == "all":
        return list(FIGURES)
    if name not in FIGURES:
        raise VcsimError(f"unknown figure {name!r} (known: all, {', '.join(FIGURES)})")
    return [name]


def check_figure_options(names: list[str], *, config: str | None = None, overrides=(), scheduler: str | None = None,
                         quick: bool = False) -> None:
    """Refuse, before any figure is made, what the figures would silently ignore or fail on late.

    A ``--set`` of a key a figure sets itself (``SETS``, with ``quick`` also ``QUICK_SETS``); a
    ``scheduler`` when no named figure makes a sweep; and every figure's configuration is loaded
    and its projection's memory checked (:func:`vcsim.projection.require_memory`) first, so a bad
    value fails in a second, not after the figures before it.
    """
    from vcsim.projection import require_memory
    keys = {".".join(parse_override(text)[:2]) for text in overrides}
    modules = {name: importlib.import_module(FIGURES[name]) for name in names}
    if scheduler is not None and not any(module.SWEEPS for module in modules.values()):
        raise VcsimError(f"figure {', '.join(names)} makes no sweep: --scheduler does not apply to it")
    for name, module in modules.items():
        owned = set(module.SETS) | (set(module.QUICK_SETS) if quick else set())
        clash = sorted(keys & owned)
        if clash:
            when = "" if clash[0] in module.SETS else " with --quick"
            raise VcsimError(f"figure {name} sets {clash[0]} itself{when}: --set {clash[0]} would be silently "
                             "replaced; leave it out")
        cfg = load_config(config or module.DEFAULT_CONFIG, list(overrides))
        if not quick:
            require_memory(cfg)


def make_figure(name: str, out: Path, *, config: str | None = None, overrides=(), scheduler: str | None = None,
                quick: bool = False) -> dict:
    """Make one figure under ``out``; returns its summary (also written as ``out/NAME.json``).

    Parameters
    ----------
    name : str
        One of :data:`FIGURES`.
    out : Path
        A folder that exists (the CLI stages it: :func:`vcsim.util.outputs.staged_files`).
    config, overrides : the configuration (default: the figure's preset).
    scheduler : Dask scheduler address, ``"inline"``, or None (a local cluster).
    quick : fewer, smaller solves.

    Returns
    -------
    dict
        The figure's summary: our numbers beside the seed's claim, and regime flags.
    """
    module = importlib.import_module(FIGURES[name])
    summary = module.make(Path(out), config=config, overrides=list(overrides), scheduler=scheduler, quick=quick)
    (Path(out) / f"{name}.json").write_text(json_text(summary) + "\n")
    return summary
