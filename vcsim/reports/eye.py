"""What ``vcsim eye`` and ``vcsim psf`` show: the eye model's refraction, wavefront and PSFs.

:func:`eye_summary` is the eye as a clinician would describe it (power vector, sphero-cylinder, OSA
Zernike coefficients for a point on the display at ``distance_mm`` on the axis, over the entrance
pupil). :func:`psf_images` computes the geometric PSF (rays traced through the model,
:func:`vcsim.eyes.geometric_psf`) and the Fourier-optics PSF (thesis Eq. 3.4, the pupil's
diffraction included, :func:`vcsim.eyes.eye_fourier_psf`) on one display-plane grid, with Strehl
ratio and encircled energy; :func:`write_psf` writes them as EXR + PNG + JSON + a comparison chart.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from vcsim.config import DisplayConfig
from vcsim.config.values import MAX_FIELD_DEG
from vcsim.errors import VcsimError
from vcsim.eyes import eye_fourier_psf, eye_model, geometric_psf
from vcsim.eyes import zernike as zk
from vcsim.eyes.psf import airy_first_zero_rad, blur_radius_mm
from vcsim.images.io import write_exr, write_png
from vcsim.util.outputs import json_text

FIELD_NOTES = {"traced": "the analytic solver traces this eye across the field (eye.field = traced): every display "
                          "point's own wavefront (vcsim eye --field-deg X Y prints it)",
               "on-axis": "the analytic solver reduces this eye to its on-axis wavefront (eye.field = on-axis) and "
                          "ignores how it changes across the field"}
SAMPLES_PER_LAMBDA_OVER_D = 4
PSF_OUTPUTS = ("psf_geometric.exr", "psf_fourier.exr", "psf_geometric.png", "psf_fourier.png", "psf.png",
               "psf.json")


def eye_summary(cfg: DisplayConfig, wavelength_nm: float | None = None, field_deg=None) -> dict:
    """The eye of ``cfg`` at ``wavelength_nm`` (default its own) as ``vcsim eye`` prints it, for the
    display point at field angles ``field_deg`` (degrees from the eye's axis; default on it, or for
    a measured field table that does not surround the axis the mean of its points, inside it).

    Returns
    -------
    dict
        model, wavelength_nm, field_deg, pupil_mm (entrance pupil), distance_mm, accommodation_d,
        focus_mm (the best, minimum-RMS focus: the meaning of focus for every model),
        paraxial_focus_mm (where the pupil's centre focuses), power_d (schematic: the paraxial power
        of the eye), refraction {M, J0, J45, sphere_d, cylinder_d, axis_deg} (dioptres;
        negative-cylinder form), zernike_um (OSA j = 0 ... 27, um, OSA signs: a myopic eye has
        c20 > 0), rms_hoa_um (orders n >= 3), and for the schematic eye how the solver models it.
        The focus and power are the eye's on its axis: None (and a note) for a measured field table
        whose points do not surround the axis, which vcsim does not extrapolate.
    """
    eye = eye_model(cfg.eye, wavelength_nm)
    table = getattr(eye, "field_table", None)
    beside = table is not None and table.outside_deg((0.0, 0.0)) > 1e-9
    chosen = field_deg is None and beside                 # no field asked, and the axis lies outside the table
    if field_deg is None:
        field_deg = table.degrees.mean(axis=0) if chosen else (0.0, 0.0)
    field_deg = check_field_deg(field_deg)
    axis = ("focus_mm", "paraxial_focus_mm", "power_d")
    described = {"model": eye.model, "wavelength_nm": eye.wavelength_nm, "pupil_mm": eye.pupil_mm,
                 "distance_mm": eye.distance_mm, "accommodation_d": eye.accommodation_d,
                 **dict.fromkeys(axis)} if beside else eye.describe()
    out = {key: described[key] for key in ("model", "wavelength_nm", "pupil_mm", "distance_mm",
                                           "accommodation_d", *axis)}
    out["field_deg"] = list(field_deg)
    out["refraction"] = eye.refraction(field_deg)
    out["zernike_um"] = [float(v) for v in eye.zernike_at(field_deg, 28)]
    out["rms_hoa_um"] = zk.hoa_rms_um(out["zernike_um"])
    if cfg.eye.model == "schematic":
        out["note"] = FIELD_NOTES[cfg.eye.field or "traced"]
    if beside:
        out["note"] = ("the eye.field points do not surround the eye's axis: its on-axis focus and power are "
                       "not known (vcsim does not extrapolate a measured wavefront)" +
                       ("; the wavefront shown is at the mean of the points (--field-deg X Y picks another)"
                        if chosen else ""))
    return out


def check_field_deg(field_deg) -> tuple[float, float]:
    """``(x, y)`` field angles in degrees, each finite and within :data:`MAX_FIELD_DEG`, or one line."""
    x, y = (float(v) for v in field_deg)
    for name, v in (("x", x), ("y", y)):
        if not (math.isfinite(v) and abs(v) <= MAX_FIELD_DEG):
            raise VcsimError(f"--field-deg {name} = {v:g} is beyond +-{MAX_FIELD_DEG:g} deg (the eye models are "
                             "checked within the central 60 degrees)")
    return x, y


def psf_images(cfg: DisplayConfig, wavelength_nm: float | None = None, n_rays: int = 400_000) -> dict:
    """The geometric and the Fourier PSF of the eye of ``cfg`` on one display-plane grid.

    The grid has four samples per λ/D (the Airy rings resolved) and spans 1.4x the larger of the
    geometric blur and 8 Airy radii. Returns {"geometric": PSF, "fourier": PSF, "summary": dict}.
    """
    eye = eye_model(cfg.eye, wavelength_nm)
    lam_mm = eye.wavelength_nm * 1e-6
    d, dist = eye.pupil_mm, eye.distance_mm
    step = lam_mm * dist / (SAMPLES_PER_LAMBDA_OVER_D * d)
    blur_mm = 2 * blur_radius_mm(eye)
    airy_mm = airy_first_zero_rad(eye.wavelength_nm, d) * dist
    span = 1.4 * max(blur_mm, 8 * airy_mm)
    n_out = 2 * int(math.ceil(span / step / 2)) + 1
    if n_out > 2001:
        raise VcsimError(f"the PSF spans {span:.3g} mm, {n_out} samples of {step * 1e3:.3g} um a side: "
                         "too large a blur to resolve diffraction on one grid (at most 2001)")
    # the wavefront must change by < lambda/4 per pupil sample: n_pupil >= 4 D slope / lambda
    # and the FFT grid (SAMPLES_PER_LAMBDA_OVER_D x n_pupil) must hold the whole output grid
    needed = max(4 * d * blur_mm / (2 * dist) / lam_mm, (n_out + 1) / SAMPLES_PER_LAMBDA_OVER_D, 1.0)
    n_pupil = int(min(2048, max(128, 2 ** math.ceil(math.log2(needed)))))
    fourier = eye_fourier_psf(eye, n_pupil=n_pupil, step_mm=step,
                              n_out=min(n_out, SAMPLES_PER_LAMBDA_OVER_D * n_pupil - 1))
    geometric = geometric_psf(eye, step_mm=step, n_out=fourier.intensity.shape[0], n_rays=n_rays)
    radii = np.linspace(0, fourier.intensity.shape[0] // 2 * step, 60)
    ee_f, ee_g = fourier.encircled_energy(radii), geometric.encircled_energy(radii)

    def radius_at(ee, fraction):
        above = np.flatnonzero(ee >= fraction)
        return float(radii[above[0]]) if above.size else None

    summary = {"eye": eye_summary(cfg, wavelength_nm), "step_mm": step, "samples": fourier.intensity.shape[0],
               "n_pupil": n_pupil, "geometric_rays": n_rays, "geometric_lost_fraction": geometric.lost,
               "strehl": fourier.strehl, "airy_first_zero_mm": airy_mm, "geometric_blur_diameter_mm": blur_mm,
               "encircled_energy": {"radius_mm": radii.tolist(), "fourier": ee_f.tolist(), "geometric": ee_g.tolist()},
               "ee50_radius_mm": {"fourier": radius_at(ee_f, 0.5), "geometric": radius_at(ee_g, 0.5)},
               "ee80_radius_mm": {"fourier": radius_at(ee_f, 0.8), "geometric": radius_at(ee_g, 0.8)},
               "note": "display-plane coordinates (mm at the display, row 0 = +y); intensities sum to the energy "
                       "inside the grid"}
    return {"geometric": geometric, "fourier": fourier, "summary": summary}


def _chart(path: Path, psfs: dict) -> None:
    from vcsim.reports.plotting import plt
    s = psfs["summary"]
    half = psfs["fourier"].intensity.shape[0] // 2 * s["step_mm"]
    fig, axes = plt.subplots(1, 3, figsize=(14, 4.4), dpi=110)
    for ax, kind in zip(axes[:2], ("geometric", "fourier")):
        image = psfs[kind].intensity
        ax.imshow(np.sqrt(image / image.max()), cmap="magma", extent=(-half, half, -half, half))
        detail = f" (Strehl {s['strehl']:.3g})" if kind == "fourier" else " (ray traced)"
        ax.set_title(f"{kind.capitalize()} PSF{detail}\nsqrt(intensity)", fontsize=9)
        ax.set_xlabel("mm on the display")
    ee = s["encircled_energy"]
    axes[2].plot(ee["radius_mm"], ee["geometric"], label="geometric")
    axes[2].plot(ee["radius_mm"], ee["fourier"], "--", label="Fourier (diffraction)")
    axes[2].axvline(s["airy_first_zero_mm"], color="grey", lw=0.8, label="Airy first zero")
    axes[2].set_xlabel("radius on the display (mm)")
    axes[2].set_ylabel("encircled energy")
    axes[2].legend(fontsize=8)
    fig.suptitle(f"{s['eye']['model']} eye, {s['eye']['wavelength_nm']:g} nm, {s['eye']['pupil_mm']:g} mm pupil "
                 f"at {s['eye']['distance_mm']:g} mm", fontsize=10)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)


def write_psf(cfg: DisplayConfig, folder: Path, wavelength_nm: float | None = None) -> dict:
    """Write :func:`psf_images` into ``folder`` (the CLI's staged output folder): EXR + PNG of each
    PSF (PNG scaled to its peak), ``psf.png`` (both, and their encircled energy) and ``psf.json``."""
    psfs = psf_images(cfg, wavelength_nm)
    folder = Path(folder)
    for kind in ("geometric", "fourier"):
        image = psfs[kind].intensity
        write_exr(folder / f"psf_{kind}.exr", image)
        write_png(folder / f"psf_{kind}.png", image / image.max())
    _chart(folder / "psf.png", psfs)
    (folder / "psf.json").write_text(json_text(psfs["summary"]) + "\n")
    return psfs["summary"]


def format_eye_summary(summary: dict, name: str) -> str:
    """``vcsim eye``'s text: model, focus (best and paraxial), power, refraction, the RMS of the higher
    orders and the OSA coefficients of :func:`eye_summary`."""
    r, acc = summary["refraction"], summary["accommodation_d"]
    terms = ", ".join(f"c{j}={c:+.4g}" for j, c in enumerate(summary["zernike_um"]) if abs(c) > 1e-9)
    accommodation = f"   (accommodation {acc:.4g} D)" if acc is not None else ""
    fx, fy = summary["field_deg"]
    where = "on the axis" if (fx, fy) == (0.0, 0.0) else f"at field ({fx:g}, {fy:g}) deg"
    def on_axis(key: str) -> str:
        return "-" if summary[key] is None else f"{summary[key]:.6g}"
    lines = [f"# {name}: {summary['model']} eye at {summary['wavelength_nm']:g} nm, {summary['pupil_mm']:g} mm "
             f"entrance pupil, display at {summary['distance_mm']:g} mm; the display point {where}",
             f"focus_mm         {on_axis('focus_mm')}   (best: minimum RMS, no Zernike defocus){accommodation}",
             f"paraxial_focus   {on_axis('paraxial_focus_mm')}   (where the pupil's centre focuses)",
             f"power_d          {on_axis('power_d')}",
             f"refraction       M {r['M']:+.3f} D, J0 {r['J0']:+.3f} D, J45 {r['J45']:+.3f} D = "
             f"{r['sphere_d']:+.2f} / {r['cylinder_d']:+.2f} x {r['axis_deg']:.0f}",
             f"rms_hoa_um       {summary['rms_hoa_um']:.4g}",
             f"zernike_um (OSA) {terms or 'none'}"]
    return "\n".join(lines + ([f"note: {summary['note']}"] if "note" in summary else []))
