"""The analysis figures (conditioning, tradeoff, depth-range, off-axis) in quick mode: fixed CSV
headers, a JSON summary beside the seed's, and the trends the thesis predicts."""

import csv
import json

import numpy as np
import pytest

from vcsim.cli import main
from vcsim.figures import make_figure

HEADERS = {
    "conditioning": ["views_in_pupil", "kernel_px", "condition_number"],
    "tradeoff": ["k", "views_in_pupil", "bias", "contrast", "psnr_db"],
    "depth-range": ["distance_mm", "psnr_db_single", "psnr_db_stacked"],
    "off-axis": ["offset_mm", "psnr_db_single", "psnr_db_stacked"],
}


@pytest.fixture(scope="module")
def figures(tmp_path_factory):
    out = tmp_path_factory.mktemp("figures")
    return out, {name: make_figure(name, out, scheduler="inline", quick=True) for name in HEADERS}


def read_csv(path):
    with path.open() as handle:
        rows = list(csv.reader(handle))
    return rows[0], np.array(rows[1:], dtype=float)


@pytest.mark.parametrize("name", list(HEADERS))
def test_every_figure_writes_png_csv_json_with_the_fixed_header(figures, name):
    out, summaries = figures
    header, data = read_csv(out / f"{name}.csv")
    assert header == HEADERS[name]
    assert data.shape[0] >= 4 and np.all(np.isfinite(data))
    assert (out / f"{name}.png").stat().st_size > 1000
    summary = json.loads((out / f"{name}.json").read_text())
    assert summary["name"] == name and summary["quick"] is True
    assert "seed" in summary and "ours" in summary and isinstance(summary["flags"], list)


def test_condition_number_falls_as_views_rise(figures):
    out, summaries = figures
    _, data = read_csv(out / "conditioning.csv")
    for kernel in np.unique(data[:, 1]):
        line = data[data[:, 1] == kernel]
        line = line[np.argsort(line[:, 0])]
        assert np.all(np.diff(line[:, 2]) < 0), f"kernel {kernel}: {line[:, 2]}"
        assert line[0, 2] > 2 * line[-1, 2]            # 0.7 views vs 2.5 views
    # a larger blur kernel is harder to invert
    grid = np.array(summaries["conditioning"]["condition_number"])
    assert np.all(grid[1] > grid[0])


def test_bias_trades_contrast_for_psnr_and_more_views_do_better(figures):
    out, summaries = figures
    _, data = read_csv(out / "tradeoff.csv")
    for k in np.unique(data[:, 0]):
        line = data[data[:, 0] == k]
        assert np.all(np.diff(line[:, 3]) < 0)          # contrast falls as the bias rises
        assert np.all(np.diff(line[:, 4]) > 0)          # PSNR against the scaled target rises
    few, many = data[data[:, 0] == data[:, 0].min()], data[data[:, 0] == data[:, 0].max()]
    assert np.all(many[:, 4] > few[:, 4] + 1)           # 1.66 views beat 0.66 views at every bias
    assert any(flag.startswith("k=2: ill-conditioned") for flag in summaries["tradeoff"]["flags"])


def test_off_axis_stacking_keeps_the_worst_offset_watchable(figures):
    out, summaries = figures
    _, data = read_csv(out / "off-axis.csv")
    single, stacked = data[:, 1], data[:, 2]
    s = summaries["off-axis"]
    assert single.argmax() == 0
    assert stacked.min() > single.min() + 5
    assert 0 < s["ours"]["peak_cost_db"] < 10
    # with the unseen pixels black (a solver started from zero), the minimum sits at half the period
    zone = s["viewing_zone_mm"]
    assert abs(s["ours"]["dark_argmin_offset_mm"] - zone / 2) <= zone / 8
    assert any("misaligned eye" in flag for flag in s["flags"])


def test_depth_range_stacking_widens_the_range(figures):
    out, summaries = figures
    _, data = read_csv(out / "depth-range.csv")
    ours = summaries["depth-range"]["ours"]
    assert ours["range_mm_stacked"] > 1.3 * ours["range_mm_single"]
    assert ours["min_db_in_stack_stacked"] > ours["min_db_in_stack_single"] + 2
    d0 = summaries["depth-range"]["solve_distance_mm"]
    at = np.argmin(np.abs(data[:, 0] - d0))
    assert data[at, 1] == data[:, 1].max()              # the single solve peaks where it was solved


def test_figure_command_refuses_to_overwrite_and_names_unknown_figures(figures, capsys):
    out, _ = figures
    # the fixture wrote through the library, which leaves no stamp: the folder is not vcsim's to change
    assert main(["figure", "conditioning", "--out", str(out), "--quick", "--scheduler", "inline"]) == 2
    assert "holds files vcsim did not write" in capsys.readouterr().err
    assert main(["figure", "nonsense", "--out", str(out)]) == 2
    assert "unknown figure" in capsys.readouterr().err
