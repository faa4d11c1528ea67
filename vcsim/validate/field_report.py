"""The "Across the field" part of a validation: agreement and noise floor per eccentricity ring
(``field.png``, the table beside it) and the one line ``vcsim validate`` prints about it.

The eye the analytic side believes is named from the model's configuration: a thin-lens or
Zernike eye is the same across the field; a schematic eye is traced across it (``eye.field =
"traced"``) or reduced to its on-axis wavefront (``"on-axis"``), whose error grows off the axis.
"""

from __future__ import annotations

from pathlib import Path

from vcsim.images.metrics import CENTRE_FRACTION, EDGE_FRACTION
from vcsim.reports.plotting import PNG, plt

__all__ = ["CASE_COLOURS", "believed_eye", "field_chart", "field_line", "field_section"]

CASE_COLOURS = {"conventional": "#7f7f7f", "uncorrected": "#d62728", "prefiltered": "#1f77b4"}


def believed_eye(m: dict) -> str:
    """The analytic side's eye in a few words."""
    eye = m["model"]["eye"]
    if eye["model"] == "zernike" and eye.get("field"):
        return f"Zernike eye measured at {len(eye['field'])} field points"
    if eye["model"] != "schematic":
        return f"{eye['model']} eye (the same across the field)"
    if eye.get("field", "traced") == "on-axis":
        return "schematic eye reduced to its on-axis wavefront (isoplanatic)"
    return "schematic eye traced across the field"


def _cases(m: dict) -> list[str]:
    return [c for c in m["cases"] if "field" in m.get(c, {})]


def field_chart(path: Path, m: dict) -> None:
    """Agreement (solid) and noise floor (dashed), dB, per eccentricity ring, per case."""
    fig, ax = plt.subplots(figsize=(7.2, 3.8), dpi=100, layout="tight")
    for name in _cases(m):
        rings = [r for r in m[name]["field"].get("rings", []) if r["cells"]]
        x = [(r["from_deg"] + r["to_deg"]) / 2 for r in rings]
        ax.plot(x, [r["noise_floor_psnr_db"] for r in rings], "--", color=CASE_COLOURS[name], lw=1,
                label=f"{name}: noise floor")
        ax.plot(x, [r["agreement_psnr_db"] for r in rings], "o-", color=CASE_COLOURS[name], lw=1.4, ms=4,
                label=f"{name}: agreement")
    ax.set_xlabel("eccentricity: angle from the eye's line of sight (deg)")
    ax.set_ylabel("rendered vs predicted, PSNR (dB)")
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=7, ncol=3, loc="lower left")
    ax.set_title(f"across the field: {believed_eye(m)} vs the exact-eye render", fontsize=10)
    fig.savefig(path, **PNG)
    plt.close(fig)


def field_section(m: dict) -> str:
    """The report's HTML: the chart, then agreement / noise floor per ring and at centre and edges."""
    names = _cases(m)
    rings = m[names[0]]["field"].get("rings", []) if names else []
    head = "".join(f"<th>{r['from_deg']:.1f}&ndash;{r['to_deg']:.1f}&deg;</th>" for r in rings)

    def cell(f):
        return (f"<td>{f['agreement_psnr_db']:.2f} / {f['noise_floor_psnr_db']:.2f} ({f['cells']})</td>"
                if f["cells"] else "<td>&ndash;</td>")
    rows = "".join(f"<tr><td>{n}</td>{''.join(cell(r) for r in m[n]['field'].get('rings', []))}"
                   f"{cell(m[n]['field']['centre'])}{cell(m[n]['field']['edges'])}</tr>" for n in names)
    note = ("The rendered eye is the exact schematic eye, traced surface by surface; the analytic side believes the "
            f"{believed_eye(m)}: where they part, the agreement falls below the noise floor."
            if m["hardware"]["eye"]["model"] == "schematic" else
            f"The analytic side and the render share the {believed_eye(m)}: every ring should agree alike.")
    return (f"<img class=chart src='field.png' alt='agreement and noise floor per eccentricity ring'>"
            f"<p class=note>{note} Agreement / noise floor in dB (judged cells) per ring of eccentricity (the "
            f"angle from the line of sight), at the centre (within {100 * CENTRE_FRACTION:.0f}% of the half-size) "
            f"and at the edges (beyond {100 * EDGE_FRACTION:.0f}%).</p>"
            f"<table><tr><th>case</th>{head}<th>centre</th><th>edges</th></tr>{rows}</table>")


def field_line(m: dict) -> str | None:
    """What ``vcsim validate`` prints about the field for an eye that varies across it (schematic, a
    measured Zernike eye; None for the others)."""
    eye = m["hardware"]["eye"]
    if eye["model"] != "schematic" and not eye.get("field"):
        return None
    f = m["prefiltered"]["field"]
    rings = [r for r in f.get("rings", []) if r["cells"]]
    if not rings:
        return None
    per_ring = ", ".join(f"{r['agreement_psnr_db']:.1f}/{r['noise_floor_psnr_db']:.1f} dB at "
                         f"{(r['from_deg'] + r['to_deg']) / 2:.1f} deg" for r in rings)
    return f"{believed_eye(m)} vs the exact-eye render, prefiltered (agreement/noise floor): {per_ring}"
