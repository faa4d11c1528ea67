"""``field``: how much eye model a prefilter needs across the field (beyond the seed).

A prefilter is solved for three models of one Navarro eye (``eye.model = "schematic"``, its best
focus ``focus_mm`` held at the configuration's, so every pupil has the same refraction M): (a) the
thin lens of that refraction (same distance, pupil and best focus), (b) the schematic eye reduced
to its on-axis wavefront (``eye.field = "on-axis"``) and (c) the eye traced at every pinhole
(``"traced"``). Each pattern is judged by the exact eye: a Mitsuba render through the traced
Navarro eye (hole sampling), PSNR against the solve's goal over the exact eye's judged cells, per
eccentricity ring of :data:`RING_DEG` (each cell's angle from the line of sight,
:meth:`vcsim.hardware.Hardware.eccentricity_deg`) and over the whole display, beside the render's
noise floor; each model's build (hardware + operator) and solve seconds are measured in its task.
One row of panels per pupil (:data:`PUPILS_MM`).

Gaze: the eye (6 mm pupil) turned to fixate a point on the display's diagonal, towards its top
right corner, at :data:`FIXATIONS_DEG` from straight ahead (``eye.gaze_deg``). The pattern solved
for the eye looking straight (``centre-solved``, the traced solve above) and one solved for the
turned eye (``gaze-solved``) are rendered through the turned eye and judged over the fovea, the
judged cells within :data:`FOVEA_DEG` of the line of sight. The CSV holds both: region ``ring``
and ``display`` rows per pupil and model (fixation 0), region ``fovea`` rows per fixation (pupil
6 mm, model ``centre-solved`` / ``gaze-solved``, from/to the fovea's 0-2 deg). Target ``camera``,
no bias. ``quick``: a 48 x 32-pinhole cut, 512 rays per cell, the 6 mm pupil, fixations 0 and 2 deg.
"""

from __future__ import annotations

import dataclasses
import math
import time

import numpy as np

from vcsim.config import from_dict, load_config
from vcsim.figures.common import plt, write_figure
from vcsim.hardware import build_hardware
from vcsim.images import metrics
from vcsim.images.targets import make_target
from vcsim.optics.regime import regime_flags
from vcsim.projection import judged_cells, projection_for
from vcsim.render import DEFAULT_SAMPLES, render_perceived
from vcsim.solvers import solve
from vcsim.util.progress import progress_bar
from vcsim.util.sweep import Sweep

NAME = "field"
SWEEPS = True
SETS = ("eye.model", "eye.field", "eye.pupil_mm", "eye.gaze_deg", "eye.fixation_mm")
QUICK_SETS = ("panel.width_px", "panel.height_px")
DEFAULT_CONFIG = "ipod-touch4"
HEADER = ["pupil_mm", "model", "fixation_deg", "region", "from_deg", "to_deg", "cells", "psnr_db", "noise_floor_db",
          "build_s", "solve_s"]
MODELS = ("thin-lens", "on-axis", "traced")
TARGET = "camera"
BIAS = 0.0
PUPILS_MM = (3.0, 4.5, 6.0)
GAZE_PUPIL_MM = 6.0
FIXATIONS_DEG = (0.0, 2.0, 4.0, 6.0, 8.0)
FOVEA_DEG = 2.0
RING_DEG = 1.0
SUFFICES_DB = 0.5            # a simpler model suffices where its PSNR is within this of the traced one's
RAYS_PER_CELL = DEFAULT_SAMPLES["holes"]
QUICK = {"pinholes": (48, 32), "rays_per_cell": 512, "pupils_mm": (6.0,), "fixations_deg": (0.0, 2.0)}
SEED = {"claim": "a model no more than a scene needs: the simplest eye model whose prefilter the exact eye "
                 "cannot tell from the traced one's"}


def thin_lens(cfg):
    """``cfg``'s schematic eye as the thin lens of the same refraction: same distance, pupil and best focus."""
    eye = dataclasses.replace(cfg.eye, model="thin-lens")     # to_dict drops the schematic-only keys
    return from_dict(dataclasses.replace(cfg, eye=eye).to_dict(), cfg.name)


def model_configs(exact) -> dict:
    """The three models of the exact (traced schematic) eye ``exact``, by name."""
    return {"thin-lens": thin_lens(exact), "on-axis": exact.replace("eye", field="on-axis"), "traced": exact}


def gaze_deg(cfg, eccentricity_deg: float) -> list[float]:
    """``eye.gaze_deg`` turning the eye by ``eccentricity_deg`` towards the display's top right corner."""
    t, azimuth = math.tan(math.radians(eccentricity_deg)), math.atan2(cfg.height_mm, cfg.width_mm)
    return [math.degrees(math.atan(t * math.cos(azimuth))), math.degrees(math.atan(t * math.sin(azimuth)))]


def solve_task(cfg, shared) -> dict:
    """Build ``cfg``'s hardware and operator, solve for the shared ``(target, bias)``; both timed here."""
    target, bias = shared
    started = time.perf_counter()
    P = projection_for(build_hardware(cfg))
    built = time.perf_counter()
    result = solve(P, target, bias=bias)
    return {"pattern": result.pattern.astype(np.float32), "goal": result.goal, "judged": judged_cells(P),
            "build_s": built - started, "solve_s": time.perf_counter() - built, "iterations": result.iterations}


def judge(photo, goal, cells) -> dict:
    """PSNR of a photograph against ``goal`` and its noise floor over ``cells`` (None where there are none)."""
    if not cells.any():
        return {"cells": 0, "psnr_db": None, "noise_floor_db": None}
    return {"cells": int(cells.sum()), "psnr_db": metrics.psnr_db(photo.perceived, goal, cells),
            "noise_floor_db": metrics.noise_floor_psnr_db(photo.variance, cells)}


def rings(eccentricity: np.ndarray, mask: np.ndarray) -> list[tuple[float, float, np.ndarray]]:
    """(from, to, cells) of the judged cells per :data:`RING_DEG` ring, from 0 to the largest eccentricity."""
    top = float(eccentricity[mask].max())
    edges = np.arange(0.0, top + RING_DEG, RING_DEG)
    rings = [(float(lo), float(hi), mask & (eccentricity >= lo) & (eccentricity < hi))
             for lo, hi in zip(edges[:-1], edges[1:])]
    return [ring for ring in rings if ring[2].any()]


class Renders:
    """The figure's renders, one seed each, counted on one progress bar."""

    def __init__(self, total: int, samples: int):
        self.samples, self.seed, self.bar = samples, 0, progress_bar(total, "renders")

    def __call__(self, hardware, pattern):
        photo = render_perceived(hardware, pattern, samples=self.samples, seed=self.seed, progress=False)
        self.seed += 1
        self.bar.update()
        return photo


def judge_pupil(exact, solved: dict, render) -> tuple[dict, object]:
    """Each model's pattern rendered through the exact eye ``exact``: per ring and over the display.
    Returns ``{model: {"rings", "display", ...}}`` and the traced pattern's photograph."""
    hardware = build_hardware(exact)
    eccentricity, mask = hardware.eccentricity_deg(), solved["traced"]["judged"]
    out, photos = {}, {}
    for model, s in solved.items():
        photos[model] = photo = render(hardware, s["pattern"])
        out[model] = {"rings": [{"from_deg": lo, "to_deg": hi, **judge(photo, s["goal"], cells)}
                                for lo, hi, cells in rings(eccentricity, mask)],
                      "display": judge(photo, s["goal"], mask),
                      **{key: s[key] for key in ("build_s", "solve_s", "iterations")}}
    fovea = judge(photos["traced"], solved["traced"]["goal"], mask & (eccentricity < FOVEA_DEG))
    return out, fovea


def judge_gaze(fixations, turned, solved_centre, solved_gaze, render, fovea0) -> list[dict]:
    """Foveal PSNR of the centre-solved and the gaze-solved pattern through the eye turned to each fixation."""
    out = []
    for e, cfg, gaze_solved in zip(fixations, turned, solved_gaze):
        if cfg is None:                       # looking straight: the gaze-solved pattern is the centre-solved one
            both = {"centre-solved": fovea0, "gaze-solved": fovea0}
            gaze = [0.0, 0.0]
        else:
            hardware = build_hardware(cfg)
            cells = gaze_solved["judged"] & (hardware.eccentricity_deg() < FOVEA_DEG)
            both = {name: judge(render(hardware, s["pattern"]), s["goal"], cells)
                    for name, s in (("centre-solved", solved_centre), ("gaze-solved", gaze_solved))}
            gaze = list(cfg.eye.gaze_deg)
        out.append({"fixation_deg": e, "gaze_deg": gaze, **both,
                    "gaze_solve": {k: (solved_centre if cfg is None else gaze_solved)[k]
                                   for k in ("build_s", "solve_s", "iterations")}})
    return out


def suffices_to_deg(simple: list[dict], traced: list[dict]) -> float:
    """Outer edge of the run of rings from the centre where ``simple`` is within :data:`SUFFICES_DB` of ``traced``."""
    reach = 0.0
    for a, b in zip(simple, traced):
        if b["psnr_db"] - a["psnr_db"] > SUFFICES_DB:
            break
        reach = b["to_deg"]
    return reach


def csv_rows(results: dict, gaze: list[dict], centre_solve: dict) -> list[list]:
    """One row per (pupil, model, ring), per (pupil, model) display, per (fixation, solve) fovea."""
    def row(pupil, model, fixation, region, lo, hi, j, times):
        db = ["" if j[key] is None else round(j[key], 4) for key in ("psnr_db", "noise_floor_db")]
        return [pupil, model, fixation, region, round(lo, 4), round(hi, 4), j["cells"], *db,
                round(times["build_s"], 4), round(times["solve_s"], 4)]
    rows = []
    for pupil, models in results.items():
        for model, r in models.items():
            rows += [row(pupil, model, 0.0, "ring", j["from_deg"], j["to_deg"], j, r) for j in r["rings"]]
            rows.append(row(pupil, model, 0.0, "display", 0.0, r["rings"][-1]["to_deg"], r["display"], r))
    for g in gaze:
        for name in ("centre-solved", "gaze-solved"):
            times = centre_solve if name == "centre-solved" else g["gaze_solve"]
            rows.append(row(GAZE_PUPIL_MM, name, g["fixation_deg"], "fovea", 0.0, FOVEA_DEG, g[name], times))
    return rows


def plot(cfg, results: dict, gaze: list[dict]):
    """One panel per pupil (PSNR per ring, three models, the traced render's noise floor dotted) and the gaze panel."""
    fig, axes = plt.subplots(1, len(results) + 1, figsize=(4.3 * (len(results) + 1), 3.9), squeeze=False)
    for ax, (pupil, models) in zip(axes[0], results.items()):
        for model, r in models.items():
            mid = [(j["from_deg"] + j["to_deg"]) / 2 for j in r["rings"]]
            ax.plot(mid, [j["psnr_db"] for j in r["rings"]], "o-", ms=3,
                    label=f"{model}: build {r['build_s']:.2f} s, solve {r['solve_s']:.2f} s")
        traced = models["traced"]["rings"]
        ax.plot([(j["from_deg"] + j["to_deg"]) / 2 for j in traced], [j["noise_floor_db"] for j in traced], ":",
                color="grey", label="render noise floor")
        ax.set_xlim(0, traced[-1]["to_deg"])
        ax.set_title(f"{pupil:g} mm pupil", fontsize=9)
        ax.set_xlabel("eccentricity (deg, 1 deg rings)")
        ax.set_ylabel("PSNR, exact-eye render (dB)")
        ax.legend(fontsize=6.5)
    ax = axes[0, -1]
    x = [g["fixation_deg"] for g in gaze]
    for name, style in (("centre-solved", "o-"), ("gaze-solved", "s-")):
        ax.plot(x, [g[name]["psnr_db"] for g in gaze], style, ms=4, label=f"{name} prefilter")
    ax.plot(x, [g["gaze-solved"]["noise_floor_db"] for g in gaze], ":", color="grey", label="render noise floor")
    ax.set_title(f"gaze, {GAZE_PUPIL_MM:g} mm pupil: fovea (< {FOVEA_DEG:g} deg of fixation)", fontsize=9)
    ax.set_xlabel("fixation eccentricity (deg, along the diagonal)")
    ax.set_ylabel("foveal PSNR (dB)")
    ax.legend(fontsize=7)
    fig.suptitle(f"{cfg.name or 'config'} ({cfg.lightfield_width}x{cfg.lightfield_height}), Navarro eye: prefilters "
                 f"solved with a thin lens, the on-axis reduction, the traced eye; judged by the traced eye's render",
                 fontsize=9)
    fig.tight_layout()
    return fig


def summarise(results: dict, gaze: list[dict]) -> tuple[dict, list[str]]:
    """Per pupil and model: PSNR at the centre and the corner ring, over the display, the times; the verdicts."""
    ours, verdicts = {}, []
    for pupil, models in results.items():
        traced = models["traced"]["rings"]
        ours[f"{pupil:g}"] = per = {}
        for model, r in models.items():
            per[model] = {"centre_db": r["rings"][0]["psnr_db"], "corner_db": r["rings"][-1]["psnr_db"],
                          "corner_ring_deg": [r["rings"][-1]["from_deg"], r["rings"][-1]["to_deg"]],
                          "display_db": r["display"]["psnr_db"], "noise_floor_db": r["display"]["noise_floor_db"],
                          "build_s": r["build_s"], "solve_s": r["solve_s"]}
            if model != "traced":
                per[model]["suffices_to_deg"] = suffices_to_deg(r["rings"], traced)
        reach = ", ".join(f"{m} to {per[m]['suffices_to_deg']:g} deg" if per[m]["suffices_to_deg"] else
                          f"{m} nowhere ({per['traced']['centre_db'] - per[m]['centre_db']:.1f} dB below at the centre)"
                          for m in ("on-axis", "thin-lens"))
        verdicts.append(f"{pupil:g} mm pupil: within {SUFFICES_DB:g} dB of the traced eye's prefilter: {reach} "
                        f"(corner {traced[-1]['to_deg']:g} deg)")
    ours["gaze"] = [{"fixation_deg": g["fixation_deg"], "gaze_deg": g["gaze_deg"], "cells": g["gaze-solved"]["cells"],
                     "centre_solved_db": g["centre-solved"]["psnr_db"], "gaze_solved_db": g["gaze-solved"]["psnr_db"],
                     "noise_floor_db": g["gaze-solved"]["noise_floor_db"]} for g in gaze]
    return ours, verdicts


def make(out, *, config=None, overrides=(), scheduler=None, quick=False) -> dict:
    """Write ``field.png`` / ``field.csv``; return PSNR per model, pupil and ring, the gaze curves, the verdicts."""
    started = time.perf_counter()
    base = load_config(config or DEFAULT_CONFIG, list(overrides) + ["eye.model=schematic"])
    if quick:
        base = base.cropped(*QUICK["pinholes"])
    pupils = QUICK["pupils_mm"] if quick else PUPILS_MM
    fixations = QUICK["fixations_deg"] if quick else FIXATIONS_DEG
    exacts = {p: base.replace("eye", pupil_mm=p, focus_mm=base.eye.focus_mm) for p in pupils}
    turned = [None if e == 0 else exacts[GAZE_PUPIL_MM].replace("eye", gaze_deg=gaze_deg(base, e)) for e in fixations]
    configs = [cfg for p in pupils for cfg in model_configs(exacts[p]).values()] + [c for c in turned if c is not None]
    target = make_target(TARGET, base.lightfield_width, base.lightfield_height)
    with Sweep(scheduler, max_tasks=len(configs)) as sweep:
        solved = sweep.map(solve_task, configs, shared=(target, BIAS), desc="solves")
    by_pupil = {p: dict(zip(MODELS, solved[3 * i:3 * i + 3])) for i, p in enumerate(pupils)}
    gaze_solved = iter(solved[3 * len(pupils):])
    render = Renders(3 * len(pupils) + 2 * sum(c is not None for c in turned),
                     QUICK["rays_per_cell"] if quick else RAYS_PER_CELL)
    results, foveae = {}, {}
    for p in pupils:
        results[p], foveae[p] = judge_pupil(exacts[p], by_pupil[p], render)
    centre = by_pupil[GAZE_PUPIL_MM]["traced"]
    gaze = judge_gaze(fixations, turned, centre, [None if c is None else next(gaze_solved) for c in turned], render,
                      foveae[GAZE_PUPIL_MM])
    render.bar.close()
    write_figure(out, NAME, HEADER, csv_rows(results, gaze, centre), plot(base, results, gaze))
    ours, verdicts = summarise(results, gaze)
    flags = list(dict.fromkeys(f"{p:g} mm pupil: {flag}" for p in pupils for flag in regime_flags(exacts[p])))
    return {"name": NAME, "config": base.name, "quick": quick, "target": TARGET, "bias": BIAS,
            "focus_mm": base.eye.focus_mm, "pupils_mm": list(pupils), "fixations_deg": list(fixations),
            "ring_deg": RING_DEG, "fovea_deg": FOVEA_DEG, "suffices_db": SUFFICES_DB,
            "rays_per_cell": render.samples, "ours": ours, "verdicts": verdicts, "seed": SEED, "flags": flags,
            "seconds": time.perf_counter() - started}
