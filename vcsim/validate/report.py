"""The picture of a validation run: ``report.html`` and its charts (matplotlib, Agg).

:func:`write_report` writes, beside the images :func:`vcsim.validate.write_validation` writes:

* ``CASE_panel.png`` per case: the photograph, the rendered and the predicted perceived images,
  the map of z = (rendered - predicted) / sqrt(variance) (diverging, symmetric), the histogram of
  z against the N(0, 1) and Student-t densities with the Sidak threshold, and the FLIP error map
  against the case's reference;
* ``contrast.png``: Michelson (the seed's) and RMS contrast per case, rendered and predicted;
* ``convergence.png``: agreement and noise floor (RMS, log-log) against samples per cell;
* ``field.png``: agreement and noise floor per eccentricity ring (:mod:`vcsim.validate.field_report`);
* ``report.html``: one self-contained page (inline CSS, no scripts, images beside it) with the
  verdicts, the charts, the metrics, the geometry, the regime flags and the run's provenance.

Every number on the page is in ``metrics.json`` too.
"""

from __future__ import annotations

import html
import math
from pathlib import Path

import numpy as np

from vcsim.config import DisplayConfig
from vcsim.images import metrics
from vcsim.reports.plotting import PNG, plt
from vcsim.validate.field_report import CASE_COLOURS, field_chart, field_line, field_section

CASE_TITLES = {"conventional": "conventional display (the target, no mask)",
               "uncorrected": "light-field display, uncorrected (the target shown as is)",
               "prefiltered": "light-field display, prefiltered (the solved pattern)"}


def _srgb(image):
    from vcsim.images.io import linear_to_srgb
    return linear_to_srgb(image)


def _samples_label(m: dict) -> str:
    return "rays per cell" if m["estimator"] == "holes" else "samples per film pixel"


def _interior_box(ax, judged: np.ndarray) -> None:
    rows, cols = np.flatnonzero(judged.any(axis=1)), np.flatnonzero(judged.any(axis=0))
    if len(rows) and (len(rows) < judged.shape[0] or len(cols) < judged.shape[1]):
        from matplotlib.patches import Rectangle
        ax.add_patch(Rectangle((cols[0] - 0.5, rows[0] - 0.5), cols[-1] - cols[0] + 1, rows[-1] - rows[0] + 1,
                               fill=False, lw=0.8, ls="--", ec="#ffbf00"))


Z_MAP_LIMIT = 5.0      # the z maps' colour range, +-: noise is a faint speckle, structure stands out
MAX_CIRCLED = 40       # failing cells circled on the z map (more would hide it)


def _cases(m: dict) -> list[str]:
    """The validated cases of a run's metrics, in order (conventional, uncorrected, prefiltered)."""
    return [c for c in m["cases"] if c in m]


def case_panel(path: Path, name: str, run: dict) -> None:
    """The six panels of one case (see module doc) as one PNG."""
    m, images, judged = run["metrics"], run["images"], run["judged"]
    c = m[name]
    h, w = judged.shape
    row_h = 3.9 * min(1.2, max(0.45, h / w)) + 0.7
    height = 2 * row_h + 0.6
    fig, axes = plt.subplots(2, 3, figsize=(13.5, height), dpi=100)
    fig.subplots_adjust(left=0.01, right=0.955, top=1 - 0.85 / height, bottom=0.45 / height, wspace=0.3,
                        hspace=0.3)
    _photo_panels(axes[0], name, c, images, judged)
    _z_map_panel(fig, axes[1, 0], metrics.worst_channel(images[f"{name}_z"]), c["z_test"])
    _z_histogram_panel(axes[1, 1], name, c["z_test"], c["z_histogram"])
    _flip_panel(fig, axes[1, 2], images[f"{name}_flip"], name, c, m["flip_ppd"])
    fig.suptitle(CASE_TITLES[name], fontsize=11, fontweight="bold")
    fig.savefig(path, **PNG)
    plt.close(fig)


def _photo_panels(row, name: str, c: dict, images: dict, judged: np.ndarray) -> None:
    """The photograph, and the rendered and predicted perceived images (dashed: the judged cells)."""
    photo = images[f"{name}_photo"] / c["photo"]["exposure"]
    photo_kind = ("hole-sampled" if c["photo"]["source"] == "hole sampling" else "Mitsuba film")
    row[0].imshow(_srgb(photo), interpolation="nearest")
    row[0].set_title(f"photograph ({photo_kind}, {photo.shape[1]}x{photo.shape[0]} px),\n"
                     f"shown x{1 / c['photo']['exposure']:.3g} (1 / exposure)", fontsize=9)
    for ax, kind in ((row[1], "rendered"), (row[2], "predicted")):
        r = c[kind]
        ax.imshow(_srgb(images[f"{name}_{kind}"]), cmap="gray", vmin=0, vmax=1, interpolation="nearest")
        _interior_box(ax, judged)
        ax.set_title(f"{kind} perceived: PSNR {_num(r['psnr_db'], '.2f')} dB, SSIM {r['ssim']:.3f},\n"
                     f"RMS contrast {r['rms_contrast']:.3f}, FLIP {r['flip_error']:.3f}", fontsize=9)
    for ax in row:
        ax.set_xticks([])
        ax.set_yticks([])


def _z_map_panel(fig, ax, z: np.ndarray, test: dict) -> None:
    """The z map (a colour image: each cell's worst channel), failing cells circled."""
    cmap = plt.get_cmap("RdBu_r").with_extremes(bad="#d9d9d9")
    shown = ax.imshow(np.ma.masked_invalid(z), cmap=cmap, vmin=-Z_MAP_LIMIT, vmax=Z_MAP_LIMIT, interpolation="nearest")
    bar = fig.colorbar(shown, ax=ax, extend="both", fraction=0.046, pad=0.02)
    bar.set_label("z (standard errors)", fontsize=8)
    bar.ax.tick_params(labelsize=7)
    rows, cols = np.nonzero(np.abs(np.nan_to_num(z)) > test["z_threshold"])
    circled = 0 < len(rows) <= MAX_CIRCLED
    if circled:
        ax.scatter(cols, rows, s=40, facecolors="none", edgecolors="k", linewidths=1.0)
    ax.set_xticks([])
    ax.set_yticks([])
    ax.set_title(f"z = (rendered - predicted) / sigma (grey: not judged)\n"
                 f"{'circled: ' if circled else ''}|z| > {test['z_threshold']:.2f} (Sidak): {len(rows)} cells "
                 f"({100 * test['failing_fraction']:.2f}%)", fontsize=9)


def _z_histogram_panel(ax, name: str, test: dict, hist: dict) -> None:
    """The histogram of z against N(0, 1) and Student t, with the Sidak threshold."""
    from matplotlib.ticker import FuncFormatter, NullFormatter
    from scipy.stats import norm
    from scipy.stats import t as student_t
    edges, counts = np.array(hist["edges"]), np.array(hist["counts"], dtype=float)
    width = np.diff(edges)
    total = counts.sum() + hist["below"] + hist["above"]
    ax.bar(edges[:-1], counts / (total * width), width=width, align="edge", color=CASE_COLOURS[name], alpha=0.55,
           label="cells")
    x = np.linspace(edges[0], edges[-1], 400)
    ax.plot(x, norm.pdf(x), "k-", lw=1.2, label="N(0, 1)")
    if test["dof"] is not None:
        ax.plot(x, student_t.pdf(x, test["dof"]), "k--", lw=1, label=f"Student t, {test['dof']} dof")
    for level in (-test["z_threshold"], test["z_threshold"]):
        ax.axvline(level, color="#444", lw=0.8, ls=":")
    ax.set_yscale("log")
    ax.set_ylim(0.5 / (total * width[0]), 1.0)
    ax.yaxis.set_major_formatter(FuncFormatter(lambda v, _: f"{v:g}"))     # plain text: no mathtext parsing
    ax.yaxis.set_minor_formatter(NullFormatter())
    ax.set_xlim(edges[0], edges[-1])
    ax.set_xlabel("z", fontsize=8)
    ax.set_ylabel("density", fontsize=8)
    ax.tick_params(labelsize=7)
    outside = hist["below"] + hist["above"]
    verdict = "agrees within the noise" if test["passed"] else "DISAGREES beyond the noise"
    ax.set_title(f"{verdict}: global z {test['global_z']:+.2f} s.e., sd {test['z_std']:.2f}"
                 + (f"\n{outside} cells beyond |z| > {edges[-1]:g} (not drawn)" if outside else ""), fontsize=9,
                 color="k" if test["passed"] else "#b00000")
    ax.legend(fontsize=7, loc="upper left", frameon=False)


def _flip_panel(fig, ax, flip: np.ndarray, name: str, c: dict, ppd: float) -> None:
    """The FLIP error map of the rendered image against the goal or target."""
    flip_cmap = plt.get_cmap("magma").with_extremes(bad="#d9d9d9")
    shown = ax.imshow(np.ma.masked_invalid(flip), cmap=flip_cmap, vmin=0, vmax=1, interpolation="nearest")
    bar = fig.colorbar(shown, ax=ax, fraction=0.046, pad=0.02)
    bar.set_label("FLIP error", fontsize=8)
    bar.ax.tick_params(labelsize=7)
    ax.set_xticks([])
    ax.set_yticks([])
    ax.set_title(f"FLIP error, rendered vs {'goal' if name == 'prefiltered' else 'target'}\n"
                 f"({ppd:.1f} cells per degree): mean {c['rendered']['flip_error']:.3f}", fontsize=9)


def diffraction_chart(path: Path, run: dict) -> None:
    """Per case: the wave model's prediction and its difference from the geometric one, in the
    render's standard errors (what a diffracting photograph would add to the z map)."""
    m, images, judged = run["metrics"], run["images"], run["judged"]
    names = _cases(m)
    h, w = judged.shape
    fig, axes = plt.subplots(len(names), 2, figsize=(9, (3.2 * min(1.2, max(0.45, h / w)) + 0.8) * len(names)),
                             dpi=100, squeeze=False)
    cmap = plt.get_cmap("RdBu_r").with_extremes(bad="#d9d9d9")
    for row, name in zip(axes, names):
        d = m[name]["diffraction"]
        row[0].imshow(_srgb(images[f"{name}_wave"]), cmap="gray", vmin=0, vmax=1, interpolation="nearest")
        _interior_box(row[0], judged)
        row[0].set_title(f"{name}: wave-predicted,\nPSNR {_num(d['wave']['psnr_db'], '.2f')} dB "
                         f"(geometric {_num(d['geometric_psnr_db'], '.2f')})", fontsize=9)
        shown = row[1].imshow(np.ma.masked_invalid(metrics.worst_channel(images[f"{name}_wave_z"])), cmap=cmap,
                              vmin=-Z_MAP_LIMIT,
                              vmax=Z_MAP_LIMIT,
                              interpolation="nearest")
        bar = fig.colorbar(shown, ax=row[1], extend="both", fraction=0.046, pad=0.02)
        bar.set_label("render standard errors", fontsize=8)
        bar.ax.tick_params(labelsize=7)
        row[1].set_title(f"(wave - geometric) / sigma (render s.e.):\nRMS {d['z_rms']:.2f}, "
                         f"{100 * d['resolved_fraction']:.1f}% beyond the Z-test", fontsize=9)
        for ax in row:
            ax.set_xticks([])
            ax.set_yticks([])
    fig.tight_layout()
    fig.savefig(path, **PNG)
    plt.close(fig)


def _diffraction_section(m: dict) -> str:
    """The report's diffraction section: the wave model's verdict per case, or why it does not apply."""
    g = m["geometry"]
    if "diffraction_not_modelled" in m:
        return (f"<p class=note>Mitsuba traces rays, and the prediction above is geometric too. The wave model does "
                f"not apply to this display, so this report cannot say what its holes' diffraction changes: "
                f"{html.escape(m['diffraction_not_modelled'])}.</p>")
    return (f"""<p class=note>Mitsuba traces rays, and the prediction above is geometric too: their agreement cannot
test diffraction. The wave model (<code>optics.diffraction = "wave"</code>, scalar, the pinholes' Wigner distribution at
{g['wavelength_nm']:g} nm; Fresnel number {g['fresnel_number']:.2f}, diffraction
{g['diffraction_to_view_ratio']:.2f} of a view) predicts the same display with diffracting holes. Where its
prediction differs from the geometric one by more than the render's noise (the Z-test's limits: 0.2% of cells, global
z within &plusmn;4), the render's agreement does not carry over to the real hardware.</p>
{_diffraction_table(m)}
<img class=chart src="diffraction.png" alt="wave-predicted images and their difference from the geometric ones">""")


def _diffraction_table(m: dict) -> str:
    rows = "".join(
        f"<tr><td>{n}</td><td>{_num(d['geometric_psnr_db'], '.2f')}</td><td>{_num(d['wave']['psnr_db'], '.2f')}</td>"
        f"<td>{_num(-d['gap_db'], '+.2f')}</td><td>{_num(d['wave_vs_geometric_psnr_db'], '.2f')}</td>"
        f"<td>{d['z_rms']:.2f}</td><td>{100 * d['resolved_fraction']:.2f}%</td><td>{d['global_z']:+.1f}</td>"
        f"<td>{'holds' if d['meaningful'] else '<span class=fail>does not carry over</span>'}</td></tr>"
        for n in _cases(m) for d in [m[n]["diffraction"]])
    return ("<table><tr><th>case</th><th>geometric PSNR dB</th><th>wave PSNR dB</th><th>diffraction costs dB</th>"
            "<th>wave vs geometric PSNR dB</th><th>difference, RMS s.e.</th><th>cells beyond the Z-test</th>"
            f"<th>global z</th><th>render agreement</th></tr>{rows}</table>")


def convergence_chart(path: Path, m: dict) -> None:
    """Agreement (solid) and noise floor (dashed) RMS against samples, log-log, per case."""
    fig, ax = plt.subplots(figsize=(7.2, 4.4), dpi=100, layout="tight")
    lows = []
    for name in _cases(m):
        rows = m[name]["convergence"]
        x = [r["samples"] for r in rows]
        ax.loglog(x, [r["noise_rms"] for r in rows], "-", color=CASE_COLOURS[name], alpha=0.25, lw=7,
                  solid_capstyle="butt", label=f"{name}: noise floor")
        ax.loglog(x, [r["agreement_rms"] for r in rows], "o-", color=CASE_COLOURS[name], lw=1.3, ms=5,
                  label=f"{name}: agreement")
        lows.append(min(r["noise_rms"] for r in rows if r["noise_rms"] > 0) if any(r["noise_rms"] > 0 for r in rows)
                    else 1e-4)
    first = m[_cases(m)[0]]["convergence"]
    x0, x1 = first[0]["samples"], first[-1]["samples"]
    y0 = max(m[c]["convergence"][0]["noise_rms"] for c in _cases(m)) * 1.6
    ax.loglog([x0, x1], [y0, y0 * math.sqrt(x0 / x1)], color="k", lw=0.8, ls=":", label="slope -1/2")
    ax.set_xlabel(f"{_samples_label(m)} (passes accumulated: 1, 2, 4, ...)")
    ax.set_ylabel("RMS difference over the judged cells")
    from matplotlib.ticker import FuncFormatter, LogLocator, MaxNLocator
    for axis in (ax.xaxis, ax.yaxis):
        axis.set_major_formatter(FuncFormatter(lambda v, _: f"{v:g}"))
        axis.set_minor_locator(LogLocator(subs=(2, 3, 5)))
        axis.set_minor_formatter(FuncFormatter(lambda v, _: f"{v:g}"))
    ax.tick_params(which="minor", labelsize=7)
    ax.grid(True, which="both", alpha=0.25)
    right = ax.secondary_yaxis("right", functions=(lambda r: -20 * np.log10(np.maximum(r, 1e-12)),
                                                   lambda db: 10 ** (-np.asarray(db) / 20)))
    right.set_ylabel("PSNR (dB)")
    right.yaxis.set_major_locator(MaxNLocator(6))
    right.yaxis.set_major_formatter(FuncFormatter(lambda v, _: f"{v:.0f}"))
    right.yaxis.set_minor_locator(MaxNLocator(1))
    right.yaxis.set_minor_formatter(FuncFormatter(lambda v, _: ""))
    ax.legend(fontsize=7, ncol=2, loc="lower left")
    ax.set_title("convergence: rendered vs predicted, and the render's own noise", fontsize=10)
    fig.savefig(path, **PNG)
    plt.close(fig)


def contrast_chart(path: Path, m: dict) -> None:
    """Michelson (the seed's; ~1 for every photograph) and RMS contrast per case, and the RMS
    contrast per octave band of spatial frequency against the reference's."""
    names = _cases(m)
    fig, axes = plt.subplots(1, 3, figsize=(13.5, 3.6), dpi=100, layout="tight",
                             gridspec_kw={"width_ratios": [1, 1, 1.5]})
    x = np.arange(len(names))
    for ax, key, title in ((axes[0], "contrast", "Michelson contrast (the seed's)"),
                           (axes[1], "rms_contrast", "RMS contrast (std / mean)")):
        for k, (kind, hatch) in enumerate((("rendered", None), ("predicted", "//"))):
            values = [m[n][kind][key] for n in names]
            bars = ax.bar(x + (k - 0.5) * 0.38, values, 0.36, color=[CASE_COLOURS[n] for n in names],
                          hatch=hatch, edgecolor="white", label=kind)
            ax.bar_label(bars, fmt="%.3f", fontsize=6.5, rotation=90, padding=2)
        ax.plot(x, [m[n]["reference"][key] for n in names], "k_", ms=28, mew=2, label="reference")
        ax.set_xticks(x, names, fontsize=8)
        ax.set_ylim(0, 1.3 * max(1e-6, max(max(m[n][kind][key] for n in names for kind in ("rendered", "predicted")),
                                              max(m[n]["reference"][key] for n in names))))
        ax.set_title(title, fontsize=10)
        ax.tick_params(labelsize=7)
    axes[0].legend(fontsize=7, loc="upper center", ncol=3, frameon=False)
    ax = axes[2]
    edges = np.array(m["band_edges_cycles_per_degree"])
    centres = np.sqrt(edges[:-1] * edges[1:])
    ax.plot(centres, m[names[0]]["reference"]["band_contrast"], "k-", lw=2.5, alpha=0.35, label="target")
    for n in names:
        ax.plot(centres, m[n]["rendered"]["band_contrast"], "o-", color=CASE_COLOURS[n], label=f"{n}: rendered")
        ax.plot(centres, m[n]["predicted"]["band_contrast"], "x:", color=CASE_COLOURS[n], ms=7,
                label=f"{n}: predicted")
    ax.set_xscale("log")
    ax.set_xticks(centres, [f"{lo:.2g}-{hi:.2g}" for lo, hi in zip(edges[:-1], edges[1:])], fontsize=7)
    ax.minorticks_off()
    ax.set_xlabel("octave band (cycles per degree at the eye)", fontsize=8)
    ax.set_ylabel("RMS contrast in the band", fontsize=8)
    ax.tick_params(labelsize=7)
    ax.grid(True, alpha=0.25)
    ax.legend(fontsize=6.5, ncol=2)
    ax.set_title("contrast per frequency band", fontsize=10)
    fig.savefig(path, **PNG)
    plt.close(fig)


# ---- HTML --------------------------------------------------------------------------------

def _num(value, spec: str = ".3g") -> str:
    """A number for the page: n/a for None, and infinities and NaN spelled out."""
    if value is None:
        return "n/a"
    if isinstance(value, float) and math.isnan(value):
        return "NaN"
    if isinstance(value, float) and math.isinf(value):
        return "&infin;" if value > 0 else "&minus;&infin;"
    return format(value, spec)


def _label(key: str) -> str:
    units = {"_mm": " (mm)", "_cpmm": " (cycles/mm)", "_cpd": " (cycles/deg)", "_px": " (px)",
             "_diopters": " (D)", "_db": " (dB)"}
    for suffix, unit in units.items():
        if key.endswith(suffix):
            return key[: -len(suffix)].replace("_", " ") + unit
    return key.replace("_", " ")


def _flatten(d: dict, prefix: str = "") -> dict:
    out = {}
    for k, v in d.items():
        if isinstance(v, dict):
            out.update(_flatten(v, f"{prefix}{k}."))
        else:
            out[f"{prefix}{k}"] = v
    return out


def _config_table(m: dict) -> str:
    hardware, model = _flatten(m["hardware"]), _flatten(m["model"])
    rows = []
    for key in dict.fromkeys([*hardware, *model]):
        value, other = hardware.get(key, "unset"), model.get(key, "unset")
        differs = other != value
        rows.append(f"<tr{' class=diff' if differs else ''}><td>{html.escape(key)}</td><td>{html.escape(str(value))}"
                    f"</td><td>{html.escape(str(other))}</td></tr>")
    return ("<table class=m><tr><th>setting</th><th>rendered hardware</th><th>analytic model</th></tr>"
            + "".join(rows) + "</table>")


def _model_note(m: dict) -> str:
    hardware, model = _flatten(m["hardware"]), _flatten(m["model"])
    diffs = [f"{k} = {model.get(k, 'unset')} (hardware: {hardware.get(k, 'unset')})"
             for k in dict.fromkeys([*hardware, *model]) if model.get(k) != hardware.get(k)]
    if not diffs:
        return "The analytic model is the rendered hardware's own config."
    return ("<b>The analytic model differs from the rendered hardware</b> (<code>--model-set</code>): "
            + html.escape("; ".join(diffs))
            + ". The solve and the predictions use the model; the renders the hardware.")


def _verdicts(m: dict) -> str:
    items = []
    for name in _cases(m):
        t = m[name]["z_test"]
        cls, word = ("pass", "PASS") if t["passed"] else ("fail", "FAIL")
        items.append(f"<div class='v {cls}'><b>{word}</b> {name}<br><small>{100 * t['failing_fraction']:.2f}% cells "
                     f"beyond &plusmn;{t['z_threshold']:.2f}, global z {t['global_z']:+.2f}</small></div>")
    return "<div class=verdicts>" + "".join(items) + "</div>"


def _metrics_table(m: dict) -> str:
    head = ("<tr><th rowspan=2>case</th><th rowspan=2>image</th><th colspan=2>contrast</th><th rowspan=2>PSNR dB</th>"
            "<th rowspan=2>SSIM</th><th rowspan=2>FLIP error</th><th rowspan=2>agreement PSNR dB<br>(rendered vs "
            "predicted)</th><th rowspan=2>noise floor PSNR dB</th><th rowspan=2>model error RMS<br>(noise removed)</th>"
            "<th colspan=4>per-cell Z-test (Sidak, &alpha; = 1%)</th></tr>"
            "<tr><th>Michelson (seed)</th><th>RMS</th><th>|z| threshold</th><th>cells beyond</th>"
            "<th>global z (s.e.)</th><th>verdict</th></tr>")
    rows = []
    for name in _cases(m):
        c = m[name]
        t = c["z_test"]
        for kind in ("rendered", "predicted", "reference"):
            r = c[kind]
            row = (f"<td>{kind if kind != 'reference' else ('goal' if name == 'prefiltered' else 'target')}</td>"
                   f"<td>{_num(r['contrast'], '.3f')}</td><td>{_num(r['rms_contrast'], '.3f')}</td>")
            row += ("<td></td><td></td><td></td>" if kind == "reference" else
                    f"<td>{_num(r['psnr_db'], '.2f')}</td><td>{_num(r['ssim'], '.3f')}</td>"
                    f"<td>{_num(r['flip_error'], '.3f')}</td>")
            if kind == "rendered":
                row = (f"<td rowspan=3><b>{name}</b></td>" + row
                       + f"<td rowspan=3>{_num(c['agreement_psnr_db'], '.2f')}</td>"
                         f"<td rowspan=3>{_num(c['noise_floor_psnr_db'], '.2f')}</td>"
                         f"<td rowspan=3>{_num(c['model_error_rms'], '.2g')}</td>"
                         f"<td rowspan=3>{t['z_threshold']:.2f}</td>"
                         f"<td rowspan=3>{100 * t['failing_fraction']:.2f}% of {t['cells']}</td>"
                         f"<td rowspan=3>{t['global_z']:+.2f}</td>"
                         f"<td rowspan=3 class={'pass' if t['passed'] else 'fail'}>{'pass' if t['passed'] else 'FAIL'}"
                         "</td>")
            rows.append(f"<tr>{row}</tr>")
    return f"<table class=m>{head}{''.join(rows)}</table>"


def _band_table(m: dict) -> str:
    edges = m["band_edges_cycles_per_degree"]
    cells = m["band_edges_cycles_per_cell"]
    head = ("<tr><th>case</th><th>image</th>" + "".join(
        f"<th>{lo:.2g}&ndash;{hi:.2g} cpd<br><small>{c_lo:.3g}&ndash;{c_hi:.3g} cycles/cell</small></th>"
        for lo, hi, c_lo, c_hi in zip(edges[:-1], edges[1:], cells[:-1], cells[1:])) + "</tr>")
    rows = []
    for name in _cases(m):
        for kind in ("rendered", "predicted", "reference"):
            label = kind if kind != "reference" else ("goal" if name == "prefiltered" else "target")
            rows.append(f"<tr><td>{name}</td><td>{label}</td>"
                        + "".join(f"<td>{v:.3f}</td>" for v in m[name][kind]["band_contrast"]) + "</tr>")
    return f"<table class=m>{head}{''.join(rows)}</table>"


def _convergence_table(m: dict) -> str:
    names = _cases(m)
    first = m[names[0]]["convergence"]
    head = (f"<tr><th>passes</th><th>{_samples_label(m)}</th>"
            + "".join(f"<th>{n}: agreement / noise floor dB</th>" for n in names) + "</tr>")
    rows = []
    for i, r in enumerate(first):
        cells = "".join(f"<td>{_num(m[n]['convergence'][i]['agreement_psnr_db'], '.2f')} / "
                        f"{_num(m[n]['convergence'][i]['noise_floor_psnr_db'], '.2f')}</td>" for n in names)
        rows.append(f"<tr><td>{r['passes']}</td><td>{r['samples']}</td>{cells}</tr>")
    return f"<table class=m>{head}{''.join(rows)}</table>"


def _geometry_table(m: dict) -> str:
    g, mg = m["geometry"], m.get("model_geometry")
    head = "<tr><th>quantity</th><th>rendered hardware</th>" + ("<th>analytic model</th>" if mg else "") + "</tr>"
    rows = "".join(f"<tr><td>{html.escape(_label(k))}</td><td>{_num(v, '.4g') if isinstance(v, float) else v}</td>"
                   + (f"<td>{_num(mg[k], '.4g') if isinstance(mg[k], float) else mg[k]}</td>" if mg else "")
                   + "</tr>" for k, v in g.items())
    return f"<table class=m>{head}{rows}</table>"


def _run_table(m: dict) -> str:
    v = m["versions"]
    samples = (f"hole sampling, {m['rays_per_cell']} rays per cell" if "rays_per_cell" in m
               else f"path-traced photographs, {m['spp']} samples per film pixel")
    rows = [("estimator", f"{samples}, {m['passes']} independent passes (variance: over passes)"),
            ("Mitsuba variant", m["variant"]), ("seed", m["seed"]), ("bias (Eq. 7.4)", m["bias"]),
            ("judged cells", f"{m['judged_cells']} interior cells (dashed box in the images)"),
            ("vcsim / Mitsuba / Dr.Jit", f"{v['vcsim']} / {v['mitsuba']} / {v['drjit']}"),
            ("NumPy / Python", f"{v['numpy']} / {v['python']}")]
    if "git" in m:
        rows.append(("git commit", f"<code>{html.escape(m['git']['commit'])}</code>"
                     + (" (with uncommitted changes)" if m["git"]["dirty"] else "")))
    timing = (f"solve {m['solve']['seconds']:.1f} s ({m['solve']['iterations']} iterations); renders "
              + ", ".join(f"{n} {m[n]['render_seconds']:.1f} s" for n in _cases(m))
              + f"; run total {m['seconds']:.1f} s (report and files: see <code>report_seconds</code> in metrics.json)")
    rows.append(("timings", timing))
    return ("<table class=m>" + "".join(f"<tr><th>{html.escape(k)}</th><td class=l>{v}"
                                        "</td></tr>" for k, v in rows) + "</table>")


def _photo_note(m: dict) -> str:
    c = m[_cases(m)[0]]
    if m["estimator"] == "holes":
        return ("<b>Photographs</b>: what the eye camera (Mitsuba's <code>thinlens</code> sensor) records, estimated "
                "by hole sampling from the same rays as the perceived images: every ray is binned by its perceived "
                f"position into {c['photo']['shape'][1] // m['hardware_cells'][0]}&times;"
                f"{c['photo']['shape'][0] // m['hardware_cells'][1]} squares per light-field cell, exactly the squares "
                "the camera's film pixels integrate (so the photograph's block means are the rendered perceived "
                "image); "
                "the display area only. For Mitsuba's own film, path-traced through the whole camera (noisy: 96% of "
                "camera rays end on the mask), run with <code>--estimator film</code>. ")
    return ("<b>Photographs</b>: the film of the eye camera (Mitsuba's <code>thinlens</code> sensor), path-traced at "
            f"{m['spp']} samples per film pixel. <b>Caution</b>: plain path tracing sends 96% of its rays into the "
            "mask, so below ~1000 samples per film pixel a dark cell is a rare-event estimate whose variance its "
            "passes underestimate, and the per-cell test can fail on a right model; hole sampling (the default "
            "estimator) has no such cells. ")


CSS = """body{font-family:system-ui,sans-serif;margin:1.5em auto;max-width:1400px;color:#222;padding:0 1em}
h1{margin-bottom:.2em} h2{border-bottom:1px solid #ccc;padding-bottom:.2em;margin-top:1.6em}
td,th{padding:3px 7px;text-align:center} table{border-collapse:collapse;margin:.5em 0}
.m td,.m th{border:1px solid #ccc} .m th{background:#f3f3f3} td.l{text-align:left}
tr.diff td{background:#fff3cd;font-weight:bold}
.pass{color:#0a6b1d;font-weight:bold} .fail{color:#b00000;font-weight:bold}
.verdicts{display:flex;gap:1em;margin:1em 0} .v{padding:.5em 1em;border-radius:6px;border:2px solid}
.v.pass{border-color:#0a6b1d;background:#e9f7ec} .v.fail{border-color:#b00000;background:#fdecea}
img.chart{max-width:100%;height:auto} img.px{width:300px;image-rendering:pixelated} figure{margin:.5em 0 1.5em}
figcaption{font-size:.9em;color:#444;max-width:1300px} .note{font-size:.9em;color:#444;max-width:1300px}
code{background:#f3f3f3;padding:0 .2em}"""


def html_report(cfg: DisplayConfig, m: dict, files: list[str]) -> str:
    """The page (see module doc); ``files`` are the folder's files, linked at the end."""
    name = html.escape(cfg.name or "display")
    flags = ("".join(f"<li>{html.escape(f)}</li>" for f in m["flags"])
             or "<li>none: the display and eye are in a well-posed regime</li>")
    g = m["geometry"]
    figures = "".join(
        f"<figure><img class=chart src='{n}_panel.png' alt='{n}: photograph, rendered, predicted, z map, z histogram, "
        f"FLIP map'><figcaption>{_case_caption(n, m)}</figcaption></figure>" for n in _cases(m))
    links = " &middot; ".join(f"<a href='{html.escape(f)}'>{html.escape(f)}</a>" for f in files)
    return f"""<!doctype html><html lang=en><head><meta charset="utf-8"><title>vcsim validation: {name}</title>
<style>{CSS}</style></head><body>
<h1>vcsim validation: {name}</h1>
<p>Mitsuba 3 renders of the hardware against vcsim's analytic model:
{cfg.lightfield_width}&times;{cfg.lightfield_height} pinholes, {g['views_in_pupil']:.3f} views in the pupil,
{g['defocus_diopters']:.3f} D of defocus, spacer n = {m['hardware']['spacer']['index']}. {_model_note(m)}</p>
<p class=note>Verdict per case: <i>pass</i> = the rendered image agrees with the prediction within the render's own
noise, by the per-cell Z-test <code>vcsim regress</code> uses (z = (rendered &minus; predicted)/&radic;variance, the
variance estimated from the render's {m['passes']} independent passes, hence Student t with {m['passes'] - 1} degrees
of freedom; Sidak-corrected level over the {m['judged_cells']} judged cells at &alpha; = 1%; at most 0.2% of the cells
beyond the threshold, and the <i>global z</i>, the summed difference over the judged cells in standard
errors, within &plusmn;4).</p>
{_verdicts(m)}
<h2>Cases</h2>
<p class=note>{_photo_note(m)}Photographs are shown &times;1/exposure (the mask's open area, fill factor and spacer
transmission; the camera records them that much darker), perceived images as linear radiance, sRGB-encoded; the dashed
box marks the judged (interior) cells. Metrics are taken against the target (prefiltered: against the goal, the target
lifted by the bias, which Eq. 7.4 aims at). FLIP (NVIDIA, LDR) at the display's {m['flip_ppd']:.1f} cells per
degree.</p>
{figures}
<h2>Metrics</h2>
{_metrics_table(m)}
<p class=note><b>Contrast.</b> The seed's measure is the <b>Michelson</b> contrast (I<sub>max</sub> &minus;
I<sub>min</sub>)/(I<sub>max</sub> + I<sub>min</sub>), decided by the two most extreme cells: it is &asymp; 1 for every
photograph that holds one near-black and one near-white cell, so it does not separate the methods. The <b>RMS
contrast</b> (standard deviation / mean over the judged cells) weighs every cell: blur lowers it, prefiltering restores
it, but a photograph's large dark and bright areas dominate it. The <b>contrast per octave band</b> of spatial
frequency (the RMS contrast each band holds, Hann-windowed spectrum of the judged cells; the bands' squares sum to the
squared RMS contrast) shows what defocus removes and prefiltering restores: fine detail. <i>Model error</i> =
&radic;max(0, MSE(rendered, predicted) &minus; mean variance): the part of the disagreement the noise does not
explain.</p>
<img class=chart src="contrast.png" alt="Michelson, RMS and per-band contrast per case">
{_band_table(m)}
<h2>Diffraction</h2>
{_diffraction_section(m)}
<h2>Convergence</h2>
<img class=chart src="convergence.png" alt="agreement and noise floor against samples">
<p class=note>The run's own independent passes, accumulated 1, 2, 4, &hellip; at a time: the RMS difference between
the rendered and the predicted perceived image (solid) and the render's noise at that many samples (dashed,
&radic;(mean per-pass variance / passes)). An exact model follows its noise floor down the &minus;1/2 slope; a wrong one
levels off at its own error.</p>
{_convergence_table(m)}
<h2>Across the field</h2>
{field_section(m)}
<h2>Target and pattern</h2>
<table><tr><th>target</th><th>solved panel pattern</th></tr>
<tr><td><img class=px src="target.png" alt="target"></td>
<td><img class=px src="pattern.png" alt="panel pattern"></td></tr></table>
<h2>Geometry</h2>
{_geometry_table(m)}
<p><b>Regime flags</b>:</p><ul>{flags}</ul>
<h2>Configuration</h2>
{_config_table(m)}
<h2>Run</h2>
{_run_table(m)}
<h2>Files</h2>
<p class=note>All numbers on this page: <a href="metrics.json">metrics.json</a>. Images as 32-bit EXR (linear; z and
FLIP maps NaN outside the judged cells) and PNG: {links}</p>
</body></html>
"""


def _case_caption(name: str, m: dict) -> str:
    c, t = m[name], m[name]["z_test"]
    spread = math.sqrt(t["dof"] / (t["dof"] - 2)) if t["dof"] and t["dof"] > 2 else 1.0
    word = ("<span class=pass>agrees within the noise</span>" if t["passed"]
            else "<span class=fail>disagrees beyond the noise</span>")
    return (f"<b>{name}</b>: {word}: agreement {_num(c['agreement_psnr_db'], '.2f')} dB against a noise floor of "
            f"{_num(c['noise_floor_psnr_db'], '.2f')} dB; {100 * t['failing_fraction']:.2f}% of {t['cells']} "
            f"cells beyond |z| = {t['z_threshold']:.2f} (limit 0.2%), global z {t['global_z']:+.2f} s.e. (limit 4), "
            + (f"{t['untested']} cells left out of the test (a variance estimated as 0, yet not equal to the "
               "prediction: every pass missed a faint light); " if t.get("untested") else "")
            + f"z standard deviation "
            f"{t['z_std']:.2f} (expected {spread:.2f}); "
            f"rendered PSNR {_num(c['rendered']['psnr_db'], '.2f')} dB vs predicted "
            f"{_num(c['predicted']['psnr_db'], '.2f')} dB.")


def write_report(folder: Path, cfg: DisplayConfig, run: dict) -> list[str]:
    """Write the charts and ``report.html`` into ``folder`` (beside the images); return their names."""
    m = {**run["metrics"], "hardware_cells": (cfg.lightfield_width, cfg.lightfield_height)}
    written = []
    for name in _cases(m):
        case_panel(folder / f"{name}_panel.png", name, {**run, "metrics": m})
        written.append(f"{name}_panel.png")
    contrast_chart(folder / "contrast.png", m)
    convergence_chart(folder / "convergence.png", m)
    field_chart(folder / "field.png", m)
    written += ["contrast.png", "convergence.png", "field.png", "report.html"]
    if "diffraction_not_modelled" not in m:
        diffraction_chart(folder / "diffraction.png", {**run, "metrics": m})
        written.append("diffraction.png")
    files = sorted({p.name for p in folder.iterdir() if p.is_file()} | set(written) | {"metrics.json"})
    (folder / "report.html").write_text(html_report(cfg, m, [f for f in files if f != "report.html"]))
    return written


def format_validation(cfg: DisplayConfig, m: dict) -> str:
    """``vcsim validate``'s text: per case rendered and predicted PSNR / SSIM, agreement, noise
    floor and the Z-test's verdict; what the wave model changes; for a schematic eye the agreement
    at the display's centre and edges."""
    lines = [f"{'':<14}{'rendered PSNR/SSIM':>20}{'predicted PSNR/SSIM':>21}{'agreement dB':>14}{'noise floor':>12}"
             f"{'beyond Sidak':>14}  verdict"]
    for name in _cases(m):
        r, p, z = m[name]["rendered"], m[name]["predicted"], m[name]["z_test"]
        lines.append(f"{name:<14}{r['psnr_db']:>12.2f}{r['ssim']:>8.3f}{p['psnr_db']:>13.2f}{p['ssim']:>8.3f}"
                     f"{m[name]['agreement_psnr_db']:>14.2f}{m[name]['noise_floor_psnr_db']:>12.2f}"
                     f"{100 * z['failing_fraction']:>13.2f}%  "
                     f"{'agrees within the noise' if z['passed'] else 'DISAGREES'}")
    if "diffraction_not_modelled" in m:
        lines.append(f"diffraction: not modelled, the wave model does not apply ({m['diffraction_not_modelled']})")
    else:
        lines.append(f"diffraction (the renders and predictions above are geometric; the wave model at "
                     f"{cfg.eye.wavelength_nm:g} nm):")
    for name in _cases(m) if "diffraction_not_modelled" not in m else ():
        d = m[name]["diffraction"]
        lines.append(f"  {name:<14}PSNR {d['geometric_psnr_db']:.2f} dB geometric, {d['wave']['psnr_db']:.2f} dB "
                     f"wave ({-d['gap_db']:+.2f} dB); the two {d['z_rms']:.2f} render s.e. apart (RMS): "
                     + ("within the render's noise, its agreement holds for the diffracting hardware"
                        if d["meaningful"] else f"{100 * d['resolved_fraction']:.1f}% of cells beyond the noise, "
                        "the agreement does not carry over to the diffracting hardware"))
    line = field_line(m)
    if line:
        lines.append(line)
    return "\n".join(lines)
