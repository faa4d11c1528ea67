"""The one matplotlib set-up every chart of vcsim uses: the Agg back-end (files only, no screen).

``from vcsim.reports.plotting import plt`` -- the validation report, the figures, the benches and
the demo draw with this one ``pyplot``; ``PNG`` are the ``savefig`` options of the report's charts.
"""

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

__all__ = ["PNG", "plt"]

PNG = {"pil_kwargs": {"compress_level": 3}}
