"""What every figure shares: the CSV + PNG writer."""

from __future__ import annotations

import csv
from pathlib import Path

from vcsim.reports.plotting import plt


def write_figure(out: Path, name: str, header: list[str], rows: list[list], fig) -> tuple[Path, Path]:
    """Write ``out/name.csv`` (header row, then rows) and ``out/name.png`` (the matplotlib figure)."""
    csv_path, png_path = out / f"{name}.csv", out / f"{name}.png"
    with csv_path.open("w", newline="") as handle:
        writer = csv.writer(handle)
        writer.writerow(header)
        writer.writerows(rows)
    fig.savefig(png_path, dpi=120, bbox_inches="tight")
    plt.close(fig)
    return csv_path, png_path
