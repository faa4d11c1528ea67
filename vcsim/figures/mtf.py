"""``mtf``: the single-layer disk MTF and its zeros vs the multilayer envelope (Figs. 4.7, 5.2).

The conventional display's defocus blur is a uniform disk (Eqs. 3.9, 4.11) whose MTF, the jinc
2 J1(pi c rho) / (pi c rho) (Eq. 4.12), has zeros (first at rho = 1.22 / c): those frequencies
cannot be prefiltered on one layer. Two layers at different depths blur differently; the
winner-take-all partition (Eq. 5.11) sees the envelope max_i |MTF_i|, whose minimum over the
band the layer placement maximises (Eq. 5.12, within a 20 mm thickness budget for physical
layers; up to the focus plane for virtual layers of the light-field display, thesis 6.1.3). The
curves are along one frequency axis in cycles per light-field pixel, up to the Nyquist limit 1/2.
The CSV also lists the sampled disk PSF's MTF (its FFT on a 512-cell grid), beside the closed form.
"""

from __future__ import annotations

import numpy as np

from vcsim.config import load_config
from vcsim.figures.blur_sweep import THICKNESS_MM
from vcsim.figures.common import plt, write_figure
from vcsim.optics import JINC_FIRST_ZERO
from vcsim.solvers.multilayer import envelope, layer_stack, search_separation
from vcsim.solvers.singlelayer import blur_diameter_px, disk_kernel, jinc_mtf, otf

NAME = "mtf"
SWEEPS = False
SETS = ()
QUICK_SETS = ()
HEADER = ["frequency_cpp", "mtf_single", "mtf_single_sampled", "envelope_multilayer", "envelope_virtual"]
DEFAULT_CONFIG = "ipod-touch4"


def make(out, *, config=None, overrides=(), scheduler=None, quick=False) -> dict:
    """Write ``mtf.png`` / ``mtf.csv``; return zeros, envelope minima and layer placements."""
    cfg = load_config(config or DEFAULT_CONFIG, list(overrides))
    c = blur_diameter_px(cfg)
    grid = 128 if quick else 512
    rho = np.arange(grid // 2 + 1) / grid                        # FFT frequencies 0 ... 1/2
    single = jinc_mtf(rho, c)
    sampled = otf(disk_kernel(c), (grid, grid))[0, : grid // 2 + 1].real if c < grid / 2 else single * np.nan
    physical, phys_min = search_separation(cfg, 2, THICKNESS_MM, spacings=100 if quick else 400)
    virtual, virt_min = search_separation(cfg, 2, None, virtual=True, spacings=100 if quick else 400)
    env_phys = envelope(layer_stack(cfg, physical), rho)
    env_virt = envelope(layer_stack(cfg, virtual, virtual=True), rho)
    rows = [list(r) for r in zip(rho, single, sampled, env_phys, env_virt)]

    fig, ax = plt.subplots(figsize=(6.5, 4))
    ax.plot(rho, np.abs(single), label=f"single layer |jinc|, c = {c:.2f} px")
    ax.plot(rho, env_phys, label=f"2 layers ({physical[1] - physical[0]:.1f} mm apart), envelope")
    ax.plot(rho, env_virt, "--", label=f"2 virtual layers (at {virtual[1]:.0f} mm), envelope")
    zeros = [z / c for z in (JINC_FIRST_ZERO, 2.2331, 3.2383, 4.2411, 5.2428) if c > 0 and z / c <= 0.5]
    for z in zeros:
        ax.axvline(z, color="grey", lw=0.5, ls=":")
    ax.set(xlabel="spatial frequency (cycles per light-field px)", ylabel="|MTF|", yscale="log",
           ylim=(1e-3, 1.05), title=f"{cfg.name}: MTF zeros vs multilayer envelope")
    ax.legend(fontsize=8)
    fig.tight_layout()
    write_figure(out, NAME, HEADER, rows, fig)

    band = rho <= 0.5
    flags = []
    if zeros:
        flags.append(f"single layer: {len(zeros)} MTF zeros below Nyquist (first at {zeros[0]:.3f} cycles/px): "
                     f"inverse filtering is ill-posed there")
    sampled_err = float(np.nanmax(np.abs(sampled - single)[rho <= 0.25])) if np.all(np.isfinite(sampled)) else None
    return {"config": cfg.name, "blur_px": c, "jinc_zeros_cpp": zeros,
            "single_min_abs_mtf": float(np.abs(single[band]).min()),
            "multilayer_distances_mm": physical, "multilayer_envelope_min": phys_min,
            "virtual_distances_mm": virtual, "virtual_envelope_min": virt_min,
            "sampled_vs_closed_form_max_abs_below_quarter": sampled_err,
            "seed": "Figs. 4.7, 5.2: the single-layer MTF has zeros; the two-layer envelope has none",
            "flags": flags}
