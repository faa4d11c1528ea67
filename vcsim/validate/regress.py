"""CI image regression: low-sample renders against committed high-sample references.

Each case under ``validation/refs/NAME/`` holds the config that made it (``config.toml``), the
render settings (``case.json``), the panel ``pattern.exr``, the reference perceived image
``reference.exr`` and ``variance.exr``. The reference is the mean of K renders made exactly like
the test render (same estimator, samples and passes; seeds 10000 ... 10000 + K - 1), and the
variance image is the per-cell sample variance of those K renders: the variance of one test
render, measured rather than extrapolated (stratified sampling does not scale as 1 / samples).

The test (the approach of Mitsuba's own render tests, per light-field cell):

    z = (test - ref) / sqrt(var (1 + 1 / K)),   p = 2 (1 - Phi(|z|))

and with m cells the Sidak-corrected level is alpha_s = 1 - (1 - alpha)^(1/m), alpha = 1%. A
render passes when at most ``vcsim.images.metrics.MAX_FAILING_FRACTION`` (0.2%) of its cells have
p < alpha_s (which catches local errors: a shifted mask, a wrong pixel mapping) and the mean z
over all cells stays within ``vcsim.images.metrics.GLOBAL_Z`` (4) standard errors (which catches small
global errors no single cell can show: a 1% exposure change). The test itself is
:func:`vcsim.images.metrics.cell_z_test`, shared with ``vcsim validate``.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from vcsim.config import DisplayConfig, load_config
from vcsim.errors import VcsimError, one_line
from vcsim.images.io import read_image, write_exr
from vcsim.images.metrics import ZTest, cell_z_test
from vcsim.images.targets import make_target
from vcsim.projection import LightFieldProjection
from vcsim.solvers import solve
from vcsim.util.outputs import REFERENCES

REFERENCE_RENDERS = 64
# name -> (preset, overrides, estimator, samples of one test render: rays per cell (holes) or
# samples per film pixel (film))
CASES = {
    "ipod-crop-air": ("ipod-touch4", ["panel.width_px=160", "panel.height_px=120"], "holes", 1024),
    "ipod-crop-acrylic-offaxis": ("ipod-touch4", ["panel.width_px=160", "panel.height_px=120",
                                                  "spacer.index=1.49", "eye.offset_x_mm=2.5",
                                                  "eye.offset_y_mm=-1.5"], "holes", 1024),
    "ipod-crop-air-film": ("ipod-touch4", ["panel.width_px=240", "panel.height_px=180"], "film", 3072),
}


Comparison = ZTest          # the outcome of one regression comparison (vcsim.images.metrics.ZTest)


def compare(test: np.ndarray, reference: np.ndarray, variance: np.ndarray, renders: int) -> Comparison:
    """Per-cell Z-test of ``test`` against the mean of ``renders`` like it, Sidak-corrected
    (:func:`vcsim.images.metrics.cell_z_test`; the reference's own noise adds ``variance / renders``)."""
    variance = variance * (1.0 + 1.0 / renders)
    if np.any(variance <= 0):
        raise VcsimError("reference variance has non-positive cells: the references must be rendered again")
    return cell_z_test(test, reference, variance)


def case_config(name: str) -> DisplayConfig:
    preset, overrides, *_ = CASES[name]
    return load_config(preset, overrides)


def render_case(name: str, pattern: np.ndarray, seed: int, variant: str | None = None, progress: bool = False):
    """Render case ``name`` showing ``pattern`` with its estimator and samples (see :mod:`vcsim.validate`)."""
    from vcsim.render import render_perceived
    _, _, estimator, samples = CASES[name]
    return render_perceived(case_config(name), pattern, estimator=estimator, samples=samples, seed=seed,
                            variant=variant, progress=progress)


def case_pattern(cfg: DisplayConfig) -> np.ndarray:
    """The committed pattern of a new case: the light-field prefilter of the ``siemens`` target."""
    target = make_target("siemens", cfg.lightfield_width, cfg.lightfield_height)
    return solve(LightFieldProjection(cfg), target).pattern


REFERENCE_FILES = ("config.toml", "case.json", "pattern.exr", "reference.exr", "variance.exr")


def update_references(refs: Path, folders: dict[str, Path], variant: str | None = None,
                      progress: bool = True) -> list[str]:
    """(Re-)render the references of the cases ``folders`` names: K renders each, mean and variance.

    ``folders`` maps each case to the folder its :data:`REFERENCE_FILES` are written into (the
    CLI's staged reference folders, :meth:`vcsim.util.outputs.Outputs.references`, claimed before the
    first render and put in place after the last); a case's committed ``pattern.exr`` under
    ``refs`` is kept, a new case gets :func:`case_pattern`.
    """
    from vcsim.util.outputs import marked
    from vcsim.util.progress import progress_bar
    written = []
    for name, folder in folders.items():
        case_names([name])
        estimator = CASES[name][2]
        cfg = case_config(name)
        committed = Path(refs) / name / "pattern.exr"
        pattern = read_image(committed) if committed.exists() else case_pattern(cfg)
        bar = progress_bar(REFERENCE_RENDERS, f"reference {name}", enabled=progress)
        renders = []
        for k in range(REFERENCE_RENDERS):
            renders.append(render_case(name, pattern, seed=10_000 + k, variant=variant))
            bar.update()
        bar.close()
        stack = np.stack([r.perceived for r in renders])
        (folder / "config.toml").write_text(marked("toml", cfg.to_toml()))
        (folder / "case.json").write_text(json.dumps(
            {"estimator": estimator, "samples": renders[0].spp, "renders": REFERENCE_RENDERS,
             "variant": renders[0].variant, "seconds_per_render": round(float(np.median(
                 [r.seconds for r in renders])), 3)}, indent=2) + "\n")
        write_exr(folder / "pattern.exr", pattern)
        write_exr(folder / "reference.exr", stack.mean(axis=0))
        write_exr(folder / "variance.exr", stack.var(axis=0, ddof=1))
        written.append(name)
    return written


def case_names(names=None) -> list[str]:
    """``names`` (default: every case), each checked to be a known case."""
    names = list(names or CASES)
    for name in names:
        if name not in CASES:
            raise VcsimError(f"unknown regression case {name!r} (known: {', '.join(CASES)})")
    return names


def load_reference(refs: Path, name: str) -> dict:
    """A case's committed reference: pattern, reference, variance and ``case.json``, each checked."""
    folder = Path(refs) / name
    if not (folder / "reference.exr").exists():
        raise VcsimError(f"no reference for {name} under {refs} (the references must be rendered first)")
    try:
        meta = json.loads((folder / "case.json").read_text())
        renders = int(meta["renders"])
    except (OSError, ValueError, KeyError, TypeError) as exc:
        raise VcsimError(f"{folder / 'case.json'} is not a valid case file ({one_line(exc)})") from None
    if renders < 2:
        raise VcsimError(f"{folder / 'case.json'}: a reference needs at least 2 renders (got {renders})")
    ref = {"pattern": read_image(folder / "pattern.exr"), "reference": read_image(folder / "reference.exr"),
           "variance": read_image(folder / "variance.exr"), **meta, "renders": renders}
    cfg = case_config(name)
    shapes = {"pattern": (cfg.panel.height_px, cfg.panel.width_px),
              "reference": (cfg.lightfield_height, cfg.lightfield_width),
              "variance": (cfg.lightfield_height, cfg.lightfield_width)}
    for key, shape in shapes.items():
        if ref[key].shape[:2] != shape:
            raise VcsimError(f"{folder / (key + '.exr')} is {ref[key].shape[1]}x{ref[key].shape[0]}, but case "
                             f"{name} needs {shape[1]}x{shape[0]}")
    return ref


def check_references(refs: Path, names) -> None:
    """Refuse, before any render, a missing reference folder or a case that is missing or corrupt."""
    if not Path(refs).is_dir():
        raise VcsimError(f"no reference folder {refs} (run from the repository root, or name the folder)")
    for name in names:
        load_reference(refs, name)


DIAGNOSTICS = ("image", "reference", "error", "p_value")


def diagnostic_files(names) -> list[str]:
    """The files a failing case may write under the output folder (``NAME/LABEL.exr``)."""
    return [f"{name}/{label}.exr" for name in names for label in DIAGNOSTICS]


def run_regression(refs: Path = REFERENCES, out: Path | None = None, seed: int = 0, names=None,
                   variant: str | None = None, progress: bool = True) -> dict[str, dict]:
    """Render every case at its test sample count and compare; on failure write diagnostics to ``out``.

    Diagnostics per failing case, under ``out/NAME/``: ``image.exr`` (the new render),
    ``reference.exr``, ``error.exr`` (image - reference) and ``p_value.exr``.

    Parameters
    ----------
    refs : Path
        The committed references (``validation/refs``).
    out : Path, optional
        A folder to write the diagnostics into (the CLI's staged one,
        :meth:`vcsim.util.outputs.Outputs.into_folder`: nothing already there is deleted).
    seed : int
        Seed of the test renders (the references use 10000 ...).
    names : list of str, optional
        Cases (default all, :data:`CASES`).
    variant : str, optional
        Mitsuba variant.

    Returns
    -------
    dict
        Per case: ``passed``, ``failing_fraction``, ``global_z``, ``cells``, ``z_threshold``,
        ``seconds`` (and ``diagnostics`` when it failed).
    """
    results = {}
    for name in case_names(names):
        ref = load_reference(refs, name)
        photo = render_case(name, ref["pattern"], seed=seed, variant=variant, progress=progress)
        outcome = compare(photo.perceived, ref["reference"], ref["variance"], ref["renders"])
        results[name] = {**outcome.summary(), "z_threshold": outcome.z_threshold, "seconds": photo.seconds}
        if not outcome.passed and out is not None:
            (Path(out) / name).mkdir()
            for label, image in zip(DIAGNOSTICS, (photo.perceived, ref["reference"],
                                                  photo.perceived - ref["reference"], outcome.p_values)):
                write_exr(Path(out) / name / f"{label}.exr", image)
            results[name]["diagnostics"] = name         # under out
    return results


def write_regression_junit(path: Path, results: dict, *, seed: int, refs: Path, diagnostics: Path) -> None:
    """JUnit XML of a regression run at ``path``: one test case per case (:func:`vcsim.validate.junit.regression_cases`;
    failing cases name their files under the folder ``diagnostics``)."""
    from vcsim.validate.junit import regression_cases, write_junit
    write_junit(path, "vcsim regress", regression_cases(results, diagnostics),
                properties={"seed": seed, "refs": refs})


def mask_shifted(pattern: np.ndarray, cfg: DisplayConfig) -> np.ndarray:
    """The panel content moved by one pinhole pitch under the mask: the mask shifted by one cell."""
    return np.roll(pattern, cfg.mask.pixels_per_pinhole, axis=1)


def prove(name: str, refs: Path = REFERENCES, seeds: int = 20, variant: str | None = None,
          progress: bool = True) -> dict:
    """The regression test's calm and power on case ``name``.

    Calm: renders at seeds 1 ... ``seeds`` must all pass. Power: a one-cell mask shift and a
    +-1% exposure change (of the seed-0 render) must fail.
    """
    from vcsim.util.progress import progress_bar
    ref = load_reference(refs, name)

    def check(pattern, seed, scale=1.0):
        photo = render_case(name, pattern, seed=seed, variant=variant)
        return compare(scale * photo.perceived, ref["reference"], ref["variance"], ref["renders"])

    bar = progress_bar(seeds + 2, f"prove {name}", enabled=progress)
    calm = []
    for seed in range(1, seeds + 1):
        calm.append(check(ref["pattern"], seed))
        bar.update()
    shifted = check(mask_shifted(ref["pattern"], case_config(name)), 0)
    bar.update()
    photo = render_case(name, ref["pattern"], seed=0, variant=variant)
    exposure = {f"{100 * (scale - 1):+.0f}%": compare(scale * photo.perceived, ref["reference"], ref["variance"],
                                                     ref["renders"]) for scale in (1.01, 0.99)}
    bar.update()
    bar.close()
    calm_ok = all(c.passed for c in calm)
    powerful = not shifted.passed and not any(c.passed for c in exposure.values())
    return {"verdict": "calm and powerful" if calm_ok and powerful else
            ("NOT calm" if not calm_ok else "NOT powerful"),
            "calm_passed": sum(c.passed for c in calm), "seeds": seeds,
            "calm_worst_failing_fraction": max(c.failing_fraction for c in calm),
            "calm_max_abs_global_z": max(abs(c.global_z) for c in calm),
            "mask_shift": shifted.summary(), "exposure": {k: v.summary() for k, v in exposure.items()}}


def format_results(results: dict, diagnostics: Path) -> str:
    """``vcsim regress``'s table: per case the verdict, failing cells, global z and seconds."""
    lines = [f"{'case':<28}{'result':>8}{'failing cells':>15}{'global z':>10}{'s':>7}"]
    for name, r in results.items():
        lines.append(f"{name:<28}{'pass' if r['passed'] else 'FAIL':>8}{r['failing_fraction']:>15.4f}"
                     f"{r['global_z']:>10.2f}{r['seconds']:>7.1f}"
                     + (f"  -> {Path(diagnostics) / r['diagnostics']}/" if "diagnostics" in r else ""))
    return "\n".join(lines)


def format_proofs(proofs: dict) -> str:
    """``vcsim regress --prove``'s table: per case :func:`prove`'s calm and power."""
    lines = [f"{'case':<28}{'calm (seeds pass)':>18}{'worst failing':>14}{'max |z|':>9}"
             f"{'shift: failing / z':>20}{'+1% z':>8}{'-1% z':>8}  verdict"]
    for name, r in proofs.items():
        s, e = r["mask_shift"], r["exposure"]
        lines.append(f"{name:<28}{r['calm_passed']:>11}/{r['seeds']:<6}{r['calm_worst_failing_fraction']:>14.4f}"
                     f"{r['calm_max_abs_global_z']:>9.2f}{s['failing_fraction']:>12.3f} / {s['global_z']:<5.1f}"
                     f"{e['+1%']['global_z']:>8.1f}{e['-1%']['global_z']:>8.1f}  {r['verdict']}")
    return "\n".join(lines)
