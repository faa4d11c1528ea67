"""The thesis' figures, one module each.

Every module defines ``NAME`` and ``make(out, *, config, overrides, scheduler, quick) -> dict``:
it computes the figure's data (independent solves go through :func:`vcsim.sweep.map_tasks`),
writes ``out/NAME.png`` and ``out/NAME.csv`` (header row first) with
:func:`vcsim.figures.common.write_figure`, and returns a JSON-able summary (seed numbers beside
ours, regime flags), which :func:`make_figure` writes to ``out/NAME.json``.
"""

from __future__ import annotations

import importlib
from pathlib import Path

from vcsim.errors import VcsimError
from vcsim.outputs import json_text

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
}
FIGURE_OUTPUTS = ("png", "csv", "json")     # each figure writes NAME.png, NAME.csv, NAME.json


def figure_names(name: str) -> list[str]:
    """``all`` or one known figure name, as a list; an unknown name is a one-line error."""
    if name == "all":
        return list(FIGURES)
    if name not in FIGURES:
        raise VcsimError(f"unknown figure {name!r} (known: all, {', '.join(FIGURES)})")
    return [name]


def make_figure(name: str, out: Path, *, config: str | None = None, overrides=(), scheduler: str | None = None,
                quick: bool = False) -> dict:
    """Make one figure under ``out``; returns its summary (also written as ``out/NAME.json``).

    Parameters
    ----------
    name : str
        One of :data:`FIGURES`.
    out : Path
        A folder that exists (the CLI stages it: :func:`vcsim.outputs.staged_files`).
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
