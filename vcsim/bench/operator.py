"""``vcsim bench operator``: build / apply / adjoint medians of the analytic operator beside plain
float64 SciPy products on the same matrix, and of the wave model's operator beside the geometric
one, in one run.
"""

from __future__ import annotations

import numpy as np

from vcsim.bench.common import median_time, text_table
from vcsim.config import load_config
from vcsim.hardware import build_hardware
from vcsim.projection import LightFieldProjection


def bench_operator(configs=("ipod-touch4", "tablet-300ppi"), overrides=(), repeats: int = 7) -> list[dict]:
    """Build / apply / adjoint medians of the analytic P, beside plain float64 SciPy products, and
    of the wave model's P (``optics.diffraction = "wave"``) beside the geometric one, in one run.

    Rows per config: geometric then wave, {config, optics, pinholes, stored (values held: the
    matrix's non-zeros; for the wave model's Kronecker terms their 1-D factors' non-zeros),
    build_s, apply_s, adjoint_s, scipy_apply_s, scipy_adjoint_s, apply_speedup, adjoint_speedup
    (geometric only: the wave model's explicit matrix is dense across each cell's blur),
    build_vs_geometric, apply_vs_geometric, adjoint_vs_geometric}; one grey channel.
    """
    rows = []
    for name in configs:
        hardware = build_hardware(load_config(name, list(overrides)))
        geometric = _operator_row(name, hardware.with_optics("none"), repeats, explicit=True)
        wave = _operator_row(name, hardware.with_optics("wave"), repeats, explicit=False)
        for key in ("build", "apply", "adjoint"):
            wave[f"{key}_vs_geometric"] = wave[f"{key}_s"] / geometric[f"{key}_s"]
            geometric[f"{key}_vs_geometric"] = 1.0
        rows += [geometric, wave]
    return rows


def _operator_row(name: str, hardware, repeats: int, explicit: bool) -> dict:
    """One row of :func:`bench_operator` (``explicit``: also time SciPy on the explicit matrix)."""
    build = median_time(lambda: LightFieldProjection(hardware), max(1, repeats // 2))
    P = LightFieldProjection(hardware)
    cfg = hardware.cfg
    x = np.random.default_rng(0).random(P.pattern_shape).astype(np.float32)
    y = P.apply(x)
    row = {"config": name, "optics": cfg.optics.diffraction,
           "pinholes": f"{cfg.lightfield_width}x{cfg.lightfield_height}", "stored": P.stored_values, "build_s": build,
           "apply_s": median_time(lambda: P.apply(x), repeats),
           "adjoint_s": median_time(lambda: P.adjoint(y), repeats)}
    if explicit:
        A = P.sparse()
        At = A.T.tocsr()
        row["scipy_apply_s"] = median_time(lambda: A @ x.ravel().astype(np.float64), repeats)
        row["scipy_adjoint_s"] = median_time(lambda: At @ y.ravel().astype(np.float64), repeats)
        row["apply_speedup"] = row["scipy_apply_s"] / row["apply_s"]
        row["adjoint_speedup"] = row["scipy_adjoint_s"] / row["adjoint_s"]
    return row


def format_operator_table(rows: list[dict]) -> str:
    """The rows of :func:`bench_operator` as a text table (``-`` where SciPy was not timed)."""
    return "\n".join(text_table(rows, [
        ("config", "config", "<15"), ("optics", "optics", ">7"), ("pinholes", "pinholes", ">9"),
        ("stored", "stored", ">11"),
        ("build s", "build_s", ">9.3f"), ("apply s", "apply_s", ">9.4f"), ("adjoint s", "adjoint_s", ">10.4f"),
        ("scipy64 apply", "scipy_apply_s", ">14.4f"), ("scipy64 adj", "scipy_adjoint_s", ">12.4f"),
        ("x apply", "apply_speedup", ">8.1f"), ("x adj", "adjoint_speedup", ">7.1f"),
        ("build/geo", "build_vs_geometric", ">10.2f"), ("apply/geo", "apply_vs_geometric", ">10.2f")]))
