"""``vcsim bench eye``: per eye model, the analytic model's cost and its error against an exact-eye render."""

import csv
import json

from vcsim.bench.eye import EYE_CSV_COLUMNS, EYE_OUTPUTS
from vcsim.cli import main


def test_bench_eye_writes_its_outputs_and_ranks_the_models(tmp_path, capsys, renderer):
    out = tmp_path / "bench"
    assert main(["bench", "eye", "ipod-touch4", "--set", "panel.width_px=200", "--set", "panel.height_px=160",
                 "--repeats", "1", "--out", str(out)]) == 0
    capsys.readouterr()
    assert all((out / name).is_file() for name in EYE_OUTPUTS)
    with (out / "bench_eye.csv").open() as handle:
        rows = list(csv.DictReader(handle))
    assert list(rows[0]) == list(EYE_CSV_COLUMNS) and len(rows) == 8
    models = json.loads((out / "bench_eye.json").read_text())["models"]
    # the thin lens, the Zernike eye and the traced schematic eye are exact in both halves: their
    # error is the render's noise
    for name in ("thin-lens", "zernike", "schematic, traced"):
        assert models[name]["rms_vs_exact_render"] < 1.5 * models[name]["noise_floor"]
    # the schematic eye's on-axis (isoplanatic) reduction misses the exact eye by more than the noise
    assert models["schematic, on-axis"]["rms_vs_exact_render"] > 2 * models["schematic, on-axis"]["noise_floor"]
    for m in models.values():      # hole sampling needs fewer samples per cell than path tracing for 1 %
        assert m["estimators"]["holes"]["samples_for_1pct"] < m["estimators"]["film"]["samples_for_1pct"]
