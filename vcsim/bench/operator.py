"""``vcsim bench operator``: build / apply / adjoint medians of the analytic operator beside plain
float64 SciPy products on the same matrix, of the wave model's operator beside the geometric one,
and -- for a schematic eye -- of the operator traced across the field beside its on-axis
reduction, in one run.
"""

from __future__ import annotations

import statistics

import numpy as np

from vcsim.bench.common import text_table, timed
from vcsim.config import load_config
from vcsim.eyes.build import eye_spec, make_eye
from vcsim.hardware import Hardware, build_hardware
from vcsim.projection import LightFieldProjection


def bench_operator(configs=("ipod-touch4", "tablet-300ppi"), overrides=(), repeats: int = 7) -> list[dict]:
    """Build / apply / adjoint medians of the analytic P, beside plain float64 SciPy products, of
    the wave model's P (``optics.diffraction = "wave"``) beside the geometric one and, for a
    schematic eye, of the P traced across the field (``eye.field = "traced"``) beside the on-axis
    reduction (``"on-axis"``), in one run.

    Rows per config: geometric then wave (a schematic eye: on-axis geometric, traced, on-axis wave),
    {config, eye (the eye model, or the schematic eye's field model), optics, pinholes, stored
    (values held: the matrix's non-zeros; for the wave model's Kronecker terms their 1-D factors'
    non-zeros), terms (the wave model's Kronecker terms, else None), build_s, apply_s, adjoint_s,
    scipy_apply_s, scipy_adjoint_s, apply_speedup, adjoint_speedup (not for the wave model: its
    explicit matrix is dense across each cell's blur),
    versus (the row the ratios are to: the config's first), build_ratio, apply_ratio,
    adjoint_ratio}; one grey channel.
    """
    rows = []
    for name in configs:
        hardware = build_hardware(load_config(name, list(overrides)))
        schematic = hardware.cfg.eye.model == "schematic"
        if schematic:
            hardware = build_hardware(hardware.cfg.replace("eye", field="on-axis"))
        group = [hardware.with_optics("none")]
        if schematic:                          # timed beside its reduction, before the wave model's
            group.append(build_hardware(hardware.cfg.replace("eye", field="traced")).with_optics("none"))
        group.append(hardware.with_optics("wave"))
        timed_rows = _operator_rows(name, group, repeats)
        first = timed_rows[0]
        for row in timed_rows:
            row["versus"] = f"{first['eye']}, {first['optics']}"
            for key in ("build", "apply", "adjoint"):
                row[f"{key}_ratio"] = row[f"{key}_s"] / first[f"{key}_s"]
        rows += timed_rows
    return rows


def _fresh_build(hardware):
    """The operator built from the configuration, the eye and its models (its reduction, its traced
    landing) built anew too, as a run that starts from a config pays them."""
    model, params = eye_spec(hardware.cfg.eye)
    return LightFieldProjection(Hardware(hardware.cfg, make_eye(model, **params)))


def _operator_rows(name: str, group: list, repeats: int) -> list[dict]:
    """The rows of one config's operators, timed in interleaved rounds (each round builds, applies
    and transposes every operator once, so the machine's drifts hit all alike); SciPy on the
    explicit matrix too, except for the wave model (dense across each cell's blur)."""
    ops = [LightFieldProjection(hw) for hw in group]
    x = np.random.default_rng(0).random(ops[0].pattern_shape).astype(np.float32)
    y = ops[0].apply(x)
    explicit = [hw.optics != "wave" for hw in group]
    matrices = [(P.sparse(), P.sparse().T.tocsr()) if e else None for P, e in zip(ops, explicit)]
    jobs = {"build_s": [lambda hw=hw: _fresh_build(hw) for hw in group],
            "apply_s": [lambda P=P: P.apply(x) for P in ops], "adjoint_s": [lambda P=P: P.adjoint(y) for P in ops],
            "scipy_apply_s": [lambda m=m: m[0] @ x.ravel().astype(np.float64) if m else None for m in matrices],
            "scipy_adjoint_s": [lambda m=m: m[1] @ y.ravel().astype(np.float64) if m else None for m in matrices]}
    times = {key: [[] for _ in group] for key in jobs}
    for key, calls in jobs.items():
        for _ in range(max(1, repeats // 2) if key == "build_s" else repeats):
            for k, call in enumerate(calls):
                times[key][k].append(timed(call)[1])
    rows = []
    for k, (hw, P) in enumerate(zip(group, ops)):
        cfg = hw.cfg
        row = {"config": name, "eye": cfg.eye.model if hw.field is None else hw.field,
               "optics": cfg.optics.diffraction, "pinholes": f"{cfg.lightfield_width}x{cfg.lightfield_height}",
               "stored": P.stored_values,
               "terms": None if P.kronecker_terms is None else P.kronecker_terms.terms,
               **{key: statistics.median(times[key][k]) for key in ("build_s", "apply_s", "adjoint_s")}}
        if explicit[k]:
            row["scipy_apply_s"] = statistics.median(times["scipy_apply_s"][k])
            row["scipy_adjoint_s"] = statistics.median(times["scipy_adjoint_s"][k])
            row["apply_speedup"] = row["scipy_apply_s"] / row["apply_s"]
            row["adjoint_speedup"] = row["scipy_adjoint_s"] / row["adjoint_s"]
        rows.append(row)
    return rows


def format_operator_table(rows: list[dict]) -> str:
    """The rows of :func:`bench_operator` as a text table (``-`` where SciPy was not timed)."""
    return "\n".join(text_table(rows, [
        ("config", "config", "<19"), ("eye", "eye", "<10"), ("optics", "optics", ">7"),
        ("pinholes", "pinholes", ">9"), ("stored", "stored", ">11"), ("terms", "terms", ">6"),
        ("build s", "build_s", ">9.3f"), ("apply s", "apply_s", ">9.4f"), ("adjoint s", "adjoint_s", ">10.4f"),
        ("scipy64 apply", "scipy_apply_s", ">14.4f"), ("scipy64 adj", "scipy_adjoint_s", ">12.4f"),
        ("x apply", "apply_speedup", ">8.1f"), ("x adj", "adjoint_speedup", ">7.1f"),
        ("build/1st", "build_ratio", ">10.2f"), ("apply/1st", "apply_ratio", ">10.2f")]))
