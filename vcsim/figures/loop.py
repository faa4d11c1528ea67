"""``loop``: what optimising through the photograph is worth (beyond the seed).

For four eyes on the iPod -- the Navarro schematic eye, the ``ipod-touch4-camera`` singlet, a
Zernike eye with coma (:data:`COMA_UM`) and the thin lens -- prefilters are solved analytically with
each model the eye has: a thin lens of the same refraction (:func:`vcsim.figures.field.thin_lens`),
the on-axis reduction and the eye traced across the field (schematic eyes), the Zernike eye itself;
then the photograph loop (:mod:`vcsim.render.loop`, ``vcsim solve --method photograph``) is started
from each. Everything is judged by independent hole-sampled photographs through the exact eye (a
seed no loop uses, :data:`JUDGE_RAYS_FIGURE` rays per cell): PSNR against the goal over
the judged cells, against wall time (the analytic solve's build + solve seconds, then the loop's
seconds on top, at :data:`CHECKPOINTS` of its iterations). Target ``camera``, no bias.
``quick``: a 32 x 24-pinhole cut, 4 iterations (one checkpoint, the last), 1024 rays per cell for
the judge.
"""

from __future__ import annotations

import time

from vcsim.config import load_config
from vcsim.figures.common import plt, write_figure
from vcsim.figures.field import thin_lens
from vcsim.hardware import build_hardware
from vcsim.images.targets import make_target
from vcsim.optics.regime import regime_flags
from vcsim.projection import judged_cells, projection_for
from vcsim.render.loop import JUDGE_SEED, judge_by_photograph, solve_through_photograph
from vcsim.solvers import solve

NAME = "loop"
SWEEPS = False
SETS = ("eye.model", "eye.field", "eye.zernike_um")
QUICK_SETS = ("panel.width_px", "panel.height_px")
DEFAULT_CONFIG = "ipod-touch4"
HEADER = ["eye", "start", "iterations", "seconds", "psnr_db", "noise_floor_db"]
TARGET = "camera"
COMA_UM = 0.3            # c(3, 1), horizontal coma over the 6 mm pupil
ITERATIONS = 20          # about 4 s each on the full iPod (2 cores)
CHECKPOINTS = (5, 10, 20)
JUDGE_RAYS_FIGURE = 1024  # rays per cell of the judge (16 passes; noise floor about 40 dB on the iPod)
QUICK = {"pinholes": (32, 24), "iterations": 4, "checkpoints": (4,), "judge_rays": 1024}
SEED = {"claim": "camera-in-the-loop holography (Peng et al. 2020): 16.1 dB (Gerchberg-Saxton) -> 19.0 dB captured; "
                 "goal here: from the reduced eye's start within 1 dB of the field-dependent analytic solve, and "
                 "never below the start"}


def eyes(config, overrides) -> dict:
    """The exact eye of each row, by name (the camera singlet is its own preset)."""
    base = list(overrides)
    return {"Navarro": load_config(config or DEFAULT_CONFIG, base + ["eye.model=schematic"]),
            "camera singlet": load_config("ipod-touch4-camera", base),
            "Zernike coma": load_config(config or DEFAULT_CONFIG, base + [
                "eye.model=zernike", f"eye.zernike_um=[0, 0, 0, 0, 0, 0, 0, 0, {COMA_UM}]"]),
            "thin lens": load_config(config or DEFAULT_CONFIG, base)}


def models(exact) -> dict:
    """The analytic models of an exact eye, by name: what a solve can believe."""
    if exact.eye.model == "schematic":
        return {"thin lens": thin_lens(exact), "on-axis": exact.replace("eye", field="on-axis"), "traced": exact}
    if exact.eye.model == "zernike":
        return {"thin lens": thin_lens(exact), "Zernike": exact}
    return {"thin lens": exact}


def run_eye(exact, target, iterations: int, checkpoints, rays: int) -> dict:
    """Per model: the analytic solve (timed) and the loop from it, each point judged alike."""
    hardware = build_hardware(exact)
    mask = judged_cells(projection_for(hardware))
    out = {}
    for name, cfg in models(exact).items():
        started = time.perf_counter()
        analytic = solve(projection_for(build_hardware(cfg)), target)
        seconds = time.perf_counter() - started
        loop = solve_through_photograph(hardware, target, init=analytic.pattern, iterations=iterations,
                                        checkpoints=checkpoints, judge=False, progress=False)
        points = [(0, seconds, analytic.pattern)] + [(k, seconds + t, p) for k, t, p in loop.snapshots]
        out[name] = [{"iterations": k, "seconds": t, **judge_by_photograph(hardware, p, analytic.goal, mask,
                                                                           rays=rays)[0]}
                     for k, t, p in points]
    return out


def plot(results: dict):
    fig, axes = plt.subplots(1, len(results), figsize=(4.2 * len(results), 3.8), squeeze=False)
    for ax, (eye, per_model) in zip(axes[0], results.items()):
        for i, (model, points) in enumerate(per_model.items()):
            colour = f"C{i}"
            ax.plot([p["seconds"] for p in points], [p["psnr_db"] for p in points], "o-", color=colour, ms=3,
                    label=f"from {model}")
            ax.plot(points[0]["seconds"], points[0]["psnr_db"], "s", color=colour, ms=7)
        ax.set_xscale("log")
        ax.set_title(eye, fontsize=9)
        ax.set_xlabel("wall time (s; square: the analytic solve)")
        ax.set_ylabel("PSNR, independent photograph (dB)")
        ax.legend(fontsize=7)
    fig.suptitle("analytic prefilters and the photograph loop started from each (hole-sampled, independent judge)",
                 fontsize=9)
    fig.tight_layout()
    return fig


def make(out, *, config=None, overrides=(), scheduler=None, quick=False) -> dict:
    """Write ``loop.png`` / ``loop.csv``; return per eye and start the analytic and the loop's PSNR."""
    started = time.perf_counter()
    iterations = QUICK["iterations"] if quick else ITERATIONS
    checkpoints = QUICK["checkpoints"] if quick else CHECKPOINTS
    rays = QUICK["judge_rays"] if quick else JUDGE_RAYS_FIGURE
    exacts = {name: cfg.cropped(*QUICK["pinholes"]) if quick else cfg for name, cfg in eyes(config, overrides).items()}
    results = {}
    for name, exact in exacts.items():
        target = make_target(TARGET, exact.lightfield_width, exact.lightfield_height)
        results[name] = run_eye(exact, target, iterations, checkpoints, rays)
    rows = [[eye, model, p["iterations"], round(p["seconds"], 3), round(p["psnr_db"], 4), round(p["noise_floor_db"], 4)]
            for eye, per_model in results.items() for model, points in per_model.items() for p in points]
    write_figure(out, NAME, HEADER, rows, plot(results))
    ours = {eye: {model: {"analytic_db": points[0]["psnr_db"], "loop_db": points[-1]["psnr_db"],
                          "gain_db": points[-1]["psnr_db"] - points[0]["psnr_db"],
                          "analytic_s": points[0]["seconds"], "loop_s": points[-1]["seconds"] - points[0]["seconds"]}
                  for model, points in per_model.items()} for eye, per_model in results.items()}
    verdicts = []
    for eye in ("Navarro", "camera singlet"):
        reduced, traced = ours[eye]["on-axis"], ours[eye]["traced"]
        verdicts.append(f"{eye}: the loop from the on-axis reduction ends {reduced['loop_db']:.2f} dB, "
                        f"{traced['analytic_db'] - reduced['loop_db']:.2f} dB below the traced analytic solve "
                        f"({traced['analytic_db']:.2f} dB; goal: within 1 dB)")
    losses = [f"{eye} from {model}" for eye, per in ours.items() for model, r in per.items() if r["gain_db"] < -0.05]
    verdicts.append("the loop never ended below its start" if not losses else f"ended below its start: {losses}")
    flags = list(dict.fromkeys(flag for cfg in exacts.values() for flag in regime_flags(cfg)))
    return {"name": NAME, "quick": quick, "target": TARGET, "iterations": iterations, "checkpoints": list(checkpoints),
            "judge_rays_per_cell": rays, "judge_seed": JUDGE_SEED, "ours": ours, "verdicts": verdicts, "seed": SEED,
            "flags": flags, "seconds": time.perf_counter() - started}
