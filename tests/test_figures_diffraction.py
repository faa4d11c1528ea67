"""``vcsim figure diffraction`` in quick mode: the fixed CSV header and what the physics demands of it."""

import csv
import json

import numpy as np

from vcsim.figures import make_figure
from vcsim.figures.diffraction import HEADER


def test_diffraction_figure_sweeps_holes_and_densities(tmp_path):
    summary = make_figure("diffraction", tmp_path, scheduler="inline", quick=True)
    with (tmp_path / "diffraction.csv").open() as handle:
        rows = list(csv.reader(handle))
    assert rows[0] == HEADER == ["pinhole_um", "ppi", "throughput", "psnr_db_geometric_judged_wave",
                                 "psnr_db_wave_aware", "psnr_db_geometric_self"]
    data = np.array(rows[1:], dtype=float)
    assert data.shape == (6, 6) and np.all(np.isfinite(data))
    holes, dense = data[:3], data[3:]
    # the mask passes its open fraction: (s / kp)^2
    np.testing.assert_allclose(holes[:, 2], (holes[:, 0] / 1000 / (5 * 0.078)) ** 2, rtol=1e-3)
    np.testing.assert_allclose(dense[:, 2], dense[0, 2], rtol=1e-3)          # holes scaled with the pixel
    # judged by the diffracting display, the geometric prefilter is worse than its own model says,
    # the wave-aware one is better than it, and diffraction hurts most for the smallest holes
    judged, aware, own = data[:, 3], data[:, 4], data[:, 5]
    assert np.all(judged < own) and np.all(aware > judged)
    lost = own[:3] - judged[:3]
    assert lost[0] > lost[1] > lost[2]
    assert (dense[2, 5] - dense[2, 3]) > (dense[0, 5] - dense[0, 3])         # denser panels: more loss
    written = json.loads((tmp_path / "diffraction.json").read_text())
    assert written["best_pinhole_um"] == summary["best_pinhole_um"] in holes[:, 0]
    assert written["quick"] is True and written["seed"]["pinhole_um"] == 75.0
    assert (tmp_path / "diffraction.png").stat().st_size > 1000
