"""``diffraction``: what the pinholes' diffraction costs the prototype, by hole size and panel density.

Beyond the seed, which chose 75 um pinholes "to optimize light throughput and avoid diffraction"
(ch. 7) and modelled geometric optics only. For the prototype (a crop of the iPod touch 4 display
of fixed physical size; the seed's eye), two sweeps:

* pinhole size, 25-150 um at the iPod's 326 PPI;
* panel density, 200-600 PPI, the holes scaled with the pixel (75 um at 326 PPI), the gap kept;

and at each point (:func:`vcsim.solvers.methods.diffraction_comparison`, 555 nm): the PSNR of a geometric
prefilter as its own model predicts it, of the same pattern seen through the diffracting holes
(the wave model, :mod:`vcsim.optics.wave`), and of a wave-aware prefilter; and the mask's light
throughput (its open fraction). Smaller holes diffract more (lambda / s), larger ones blur the
views geometrically (a hole as wide as a pixel mixes neighbouring views), and the light grows as
s^2: the summary names the hole with the best wave-aware PSNR and the largest within 0.5 dB of it.
"""

from __future__ import annotations

from vcsim.config import load_config
from vcsim.figures.common import plt, write_figure
from vcsim.util.sweep import map_tasks

NAME = "diffraction"
SWEEPS = True
SETS = ("panel.width_px", "panel.height_px", "panel.pitch_mm", "mask.pinhole_size_mm", "optics.diffraction")
QUICK_SETS = ()
HEADER = ["pinhole_um", "ppi", "throughput", "psnr_db_geometric_judged_wave", "psnr_db_wave_aware",
          "psnr_db_geometric_self"]
DEFAULT_CONFIG = "ipod-touch4"
TARGET = "camera"
SEED_PINHOLE_UM = 75.0
PINHOLES_UM = (25.0, 37.5, 50.0, 62.5, 75.0, 100.0, 125.0, 150.0)
PPIS = (200.0, 250.0, 300.0, 326.0, 400.0, 500.0, 600.0)
WIDTH_MM, HEIGHT_MM = 18.72, 12.48       # 48 x 32 of the iPod's pinholes (quick: 24 x 18)
NEAR_BEST_DB = 0.5


def sized(cfg, width_mm: float, height_mm: float):
    """``cfg`` cut to the whole pinholes that fit ``width_mm`` x ``height_mm`` (same optics)."""
    kp = cfg.pinhole_pitch_mm
    return cfg.cropped(max(3, round(width_mm / kp)), max(3, round(height_mm / kp)))


def sweep_configs(base, quick: bool) -> list:
    """The sweep's displays: first the pinhole sizes at the base density, then the densities."""
    width, height = (WIDTH_MM, HEIGHT_MM) if not quick else (WIDTH_MM / 2, HEIGHT_MM * 18 / 32)
    holes = (25.0, 75.0, 150.0) if quick else PINHOLES_UM
    ppis = (200.0, 326.0, 600.0) if quick else PPIS
    out = [sized(base.replace("mask", pinhole_size_mm=um / 1000), width, height) for um in holes]
    for ppi in ppis:
        pitch = 25.4 / ppi
        dense = base.replace("panel", pitch_mm=pitch).replace(
            "mask", pinhole_size_mm=base.mask.pinhole_size_mm * pitch / base.panel.pitch_mm)
        out.append(sized(dense, width, height))
    return out


def compare(cfg) -> dict:
    """One sweep point (module level, for Dask): :func:`vcsim.solvers.methods.diffraction_comparison`."""
    from vcsim.images.targets import make_target
    from vcsim.solvers.methods import diffraction_comparison
    target = make_target(TARGET, cfg.lightfield_width, cfg.lightfield_height)
    return diffraction_comparison(cfg, target)


def make(out, *, config=None, overrides=(), scheduler=None, quick=False) -> dict:
    """Write ``diffraction.png`` / ``diffraction.csv``; return the best hole and what 75 um costs."""
    base = load_config(config or DEFAULT_CONFIG, list(overrides))
    configs = sweep_configs(base, quick)
    results = map_tasks(compare, configs, scheduler=scheduler, desc="diffraction")
    n_holes = len(configs) - (3 if quick else len(PPIS))
    rows, points = [], []
    for cfg, r in zip(configs, results):
        point = {"pinhole_um": 1000 * cfg.mask.pinhole_size_mm, "ppi": 25.4 / cfg.panel.pitch_mm, **r}
        points.append(point)
        rows.append([round(point["pinhole_um"], 3), round(point["ppi"], 2), round(r["throughput"], 5),
                     round(r["psnr_db_geometric_judged_wave"], 4), round(r["psnr_db_wave_aware"], 4),
                     round(r["psnr_db_geometric_self"], 4)])
    by_hole, by_ppi = points[:n_holes], points[n_holes:]

    fig, axes = plt.subplots(1, 2, figsize=(13, 4.8))
    for ax, series, key, label in ((axes[0], by_hole, "pinhole_um", "pinhole size (um)"),
                                   (axes[1], by_ppi, "ppi", "panel density (PPI), holes scaled with the pixel")):
        x = [p[key] for p in series]
        ax.plot(x, [p["psnr_db_geometric_self"] for p in series], "o--", color="#888",
                label="geometric prefilter, by its own model")
        ax.plot(x, [p["psnr_db_geometric_judged_wave"] for p in series], "s-", color="#c0392b",
                label="geometric prefilter, seen through diffracting holes")
        ax.plot(x, [p["psnr_db_wave_aware"] for p in series], "^-", color="#1f5fa8", label="wave-aware prefilter")
        ax.set_xlabel(label)
        ax.set_ylabel("PSNR (dB, judged cells)")
        ax.grid(alpha=0.3)
    light = axes[0].twinx()                        # (the density sweep keeps the open fraction: 3.7 %)
    light.plot([p["pinhole_um"] for p in by_hole], [100 * p["throughput"] for p in by_hole], ":", color="#2a8f3a")
    light.set_ylabel("mask throughput (%, dotted)", color="#2a8f3a")
    light.tick_params(axis="y", colors="#2a8f3a")
    axes[0].axvline(SEED_PINHOLE_UM, color="k", lw=0.8, ls=":")
    axes[0].annotate("seed: 75 um", (SEED_PINHOLE_UM, axes[0].get_ylim()[0]), fontsize=8, xytext=(3, 3),
                     textcoords="offset points")
    axes[1].axvline(25.4 / base.panel.pitch_mm, color="k", lw=0.8, ls=":")
    axes[1].legend(fontsize=8, loc="upper right")
    fig.suptitle(f"{base.name}: pinhole diffraction at {base.eye.wavelength_nm:g} nm ({TARGET}, "
                 f"{configs[0].lightfield_width}x{configs[0].lightfield_height} pinholes at 326 PPI)", fontsize=10)
    fig.tight_layout()
    write_figure(out, NAME, HEADER, rows, fig)

    best = max(by_hole, key=lambda p: p["psnr_db_wave_aware"])
    near = max((p for p in by_hole if p["psnr_db_wave_aware"] >= best["psnr_db_wave_aware"] - NEAR_BEST_DB),
               key=lambda p: p["pinhole_um"])
    seed = min(by_hole, key=lambda p: abs(p["pinhole_um"] - SEED_PINHOLE_UM))
    sizes = [p["pinhole_um"] for p in by_hole]
    spread = 1e3 * base.eye.wavelength_nm * 1e-6 / (best["pinhole_um"] / 1000)
    if sizes[0] < best["pinhole_um"] < sizes[-1]:
        why = (f"below {best['pinhole_um']:g} um the holes' diffraction (lambda/s = {spread:.1f} mrad there, growing "
               "as the hole shrinks) blurs the views more than a narrower hole sharpens them; above it the hole's own "
               "width mixes neighbouring views")
    else:
        why = (f"the best hole is at the end of the sweep ({best['pinhole_um']:g} um): "
               + ("diffraction dominates throughout" if best["pinhole_um"] == sizes[-1]
                  else "the hole's width dominates throughout"))
    flags = []
    if seed["lost_db"] > 1:
        flags.append(f"at the seed's 75 um a geometric prefilter loses {seed['lost_db']:.1f} dB to diffraction; "
                     f"a wave-aware one wins back {seed['won_back_db']:.1f} dB")
    return {"name": NAME, "config": base.name, "target": TARGET, "wavelength_nm": base.eye.wavelength_nm,
            "quick": quick, "seed": {"pinhole_um": SEED_PINHOLE_UM, "claim": "75 um pinholes 'optimize light "
                                     "throughput and avoid diffraction' (ch. 7); diffraction never measured"},
            "ours": {"best_pinhole_um": best["pinhole_um"], "lost_db_at_75um": seed["lost_db"],
                     "won_back_db_at_75um": seed["won_back_db"]},
            "points": points, "best_pinhole_um": best["pinhole_um"],
            "best_psnr_db_wave_aware": best["psnr_db_wave_aware"],
            "largest_within_0_5_db_um": near["pinhole_um"], "largest_within_0_5_db_throughput": near["throughput"],
            "seed_75um": {k: seed[k] for k in ("psnr_db_geometric_self", "psnr_db_geometric_judged_wave",
                                                 "psnr_db_wave_aware", "lost_db", "won_back_db", "throughput")},
            "why": why, "flags": flags}
