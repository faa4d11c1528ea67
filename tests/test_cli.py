"""The command line as a user drives it: outputs, JSON keys, one-line errors, --force."""

import json

import numpy as np
import pytest

from vcsim.bench.solve import default_pipelines
from vcsim.cli import main
from vcsim.config import load_config
from vcsim.images.io import read_image, write_exr
from vcsim.projection import LightFieldProjection

SMALL = ["--set", "panel.width_px=100", "--set", "panel.height_px=80"]


def run(capsys, *argv):
    code = main(list(argv))
    out, err = capsys.readouterr()
    return code, out, err


def test_info_json_has_stable_keys(capsys):
    code, out, _ = run(capsys, "info", "ipod-touch4", "--json")
    info = json.loads(out)
    assert code == 0
    assert round(info["views_in_pupil"], 2) == 1.66
    for key in ("view_spacing_mm", "viewing_zone_mm", "defocus_diopters", "coc_display_mm",
                "coc_lightfield_px", "coc_panel_px", "lightfield_width", "display_width_mm",
                "bandwidth_conventional_cpmm", "bandwidth_virtual_plane_cpmm",
                "bandwidth_lightfield_cpmm"):
        assert key in info
    code, out, _ = run(capsys, "info", "tablet-300ppi", "--json")
    assert json.loads(out)["lightfield_width"] == 256


def test_info_with_override(capsys):
    _, out, _ = run(capsys, "info", "ipod-touch4", "--set", "spacer.index=1.49", "--json")
    assert json.loads(out)["views_in_pupil"] == pytest.approx(1.115, abs=0.001)


def test_forward_writes_the_perceived_image(tmp_path, capsys):
    pattern = tmp_path / "pattern.exr"
    write_exr(pattern, np.ones((80, 100)))
    code, _, _ = run(capsys, "forward", "ipod-touch4", *SMALL, str(pattern), "--out",
                     str(tmp_path / "seen.exr"))
    assert code == 0
    assert read_image(tmp_path / "seen.exr").shape == (16, 20)


def test_solve_json_report(tmp_path, capsys):
    code, out, _ = run(capsys, "solve", "ipod-touch4", *SMALL, "camera", "--out",
                       str(tmp_path / "p.exr"), "--json", "--perceived", str(tmp_path / "seen.exr"))
    report = json.loads(out)
    assert code == 0
    for key in ("objective", "psnr_db", "contrast", "ssim", "iterations", "seconds"):
        assert key in report and key in report["uncorrected"]
    pattern = read_image(tmp_path / "p.exr")
    assert pattern.shape == (80, 100) and pattern.min() >= 0 and pattern.max() <= 1


def test_solve_resizes_only_on_request(tmp_path, capsys):
    write_exr(tmp_path / "t.exr", np.full((30, 30), 0.5))
    args = ["solve", "ipod-touch4", *SMALL, str(tmp_path / "t.exr"), "--out", str(tmp_path / "p.exr")]
    code, _, err = run(capsys, *args)
    assert code == 2 and "resampling was not asked for" in err
    assert run(capsys, *args, "--resize")[0] == 0


def _bad_pattern(tmp_path, kind):
    path = tmp_path / f"{kind}.exr"
    image = np.full((80, 100), 0.5)
    if kind == "nan":
        image[1, 1] = np.nan
    elif kind == "range":
        image[1, 1] = 1.5
    elif kind == "size":
        image = np.zeros((10, 10))
    if kind != "missing":
        write_exr(path, image)
    return path


@pytest.mark.parametrize("kind,message", [("nan", "NaN"), ("range", "outside"), ("size", "panel is"),
                                          ("missing", "not found")])
def test_bad_patterns_get_one_line_errors(tmp_path, capsys, kind, message):
    path = _bad_pattern(tmp_path, kind)
    code, _, err = run(capsys, "forward", "ipod-touch4", *SMALL, str(path), "--out",
                       str(tmp_path / "o.exr"))
    assert code == 2 and message in err
    assert err.count("\n") == 1 and "Traceback" not in err
    assert not (tmp_path / "o.exr").exists()


@pytest.mark.parametrize("argv,message", [
    (["info", "ipod-touch5"], "unknown preset"),
    (["info", "ipod-touch4", "--set", "eye.pupil_mm=-1"], "eye.pupil_mm"),
    (["info", "ipod-touch4", "--set", "spacer.thickness=2"], "spacer.thickness"),
    (["solve", "ipod-touch4", "nosuchtarget.png", "--out", "x.exr"], "nor an image file"),
])
def test_bad_configs_get_one_line_errors(capsys, argv, message):
    code, _, err = run(capsys, *argv)
    assert code == 2 and message in err and err.count("\n") == 1


def test_outputs_are_kept_without_force(tmp_path, capsys):
    out = tmp_path / "p.exr"
    args = ["solve", "ipod-touch4", *SMALL, "checker", "--out", str(out)]
    assert run(capsys, *args)[0] == 0
    before = out.read_bytes()
    code, _, err = run(capsys, *args)
    assert code == 2 and "--force" in err and out.read_bytes() == before
    assert run(capsys, *args, "--force")[0] == 0


def test_demo_writes_images_and_metrics(tmp_path, capsys):
    out = tmp_path / "demo"
    code, _, _ = run(capsys, "demo", "ipod-touch4", *SMALL, "--out", str(out))
    assert code == 0
    for name in ("pattern.exr", "perceived.exr", "uncorrected.exr", "side_by_side.png", "metrics.json"):
        assert (out / name).is_file()
    summary = json.loads((out / "metrics.json").read_text())
    assert summary["prefiltered"]["psnr_db"] > summary["uncorrected"]["psnr_db"]
    code, _, err = run(capsys, "demo", "ipod-touch4", *SMALL, "--out", str(out))
    assert code == 2 and "--force" in err


def test_bench_solve_prints_side_by_side_rows(capsys):
    code, out, _ = run(capsys, "bench", "solve", "--sizes", "24", "--repeats", "1", "--json")
    rows = json.loads(out)
    assert code == 0
    assert [r["pipeline"] for r in rows] == default_pipelines()
    assert default_pipelines()[:4] == ["seed", "analytic_lbfgsb", "fast", "fast_to_seed_psnr"]
    psnr = {r["pipeline"]: r["psnr_db"] for r in rows}
    assert psnr["fast_to_seed_psnr"] >= psnr["seed"] - 0.01     # stopped at (not below) the seed's PSNR
    assert psnr["fast"] >= psnr["fast_to_seed_psnr"]            # run to convergence, it goes further
    for backend in ("fast_llvm", "fast_cuda"):                  # the Dr.Jit backends solve the same problem
        if backend in psnr:
            assert psnr[backend] == pytest.approx(psnr["fast"], abs=1e-4)


def test_bench_solve_times_chosen_pipelines_on_the_whole_panel(capsys):
    code, out, _ = run(capsys, "bench", "solve", "--set", "panel.width_px=160", "--set", "panel.height_px=120",
                       "--sizes", "full", "--pipelines", "fast", "--repeats", "1")
    lines = out.splitlines()
    assert code == 0 and lines[2].split()[:2] == ["32x24", "fast"] and lines[2].split()[5] == "-"
    assert lines[-1].startswith("peak memory of this run: ") and lines[-1].endswith(" GB")


def test_bench_operator_prints_medians_and_ratios(capsys):
    code, out, _ = run(capsys, "bench", "operator", "ipod-touch4", *SMALL, "--repeats", "1", "--json")
    row, wave = json.loads(out)
    assert code == 0
    assert row["stored"] == LightFieldProjection(load_config("ipod-touch4", SMALL[1::2])).matrix.nnz
    assert (row["optics"], wave["optics"]) == ("none", "wave") and "scipy_apply_s" not in wave
    assert row["terms"] is None and wave["terms"] == 16            # a disk's 32 pupil rows pair up: exact
    assert wave["build_ratio"] == wave["build_s"] / row["build_s"] and wave["versus"] == "thin-lens, none"


def test_bench_operator_puts_the_traced_eye_beside_its_reduction(capsys):
    code, out, _ = run(capsys, "bench", "operator", "ipod-touch4", *SMALL, "--set", "eye.model=schematic",
                       "--repeats", "1", "--json")
    rows = json.loads(out)
    assert code == 0 and [(r["eye"], r["optics"]) for r in rows] == [("on-axis", "none"), ("traced", "none"),
                                                                      ("on-axis", "wave")]
    assert rows[1]["versus"] == "on-axis, none" and rows[1]["apply_ratio"] == rows[1]["apply_s"] / rows[0]["apply_s"]


# ---- one line on stderr, whatever goes wrong -----------------------------------------------------

def test_warnings_never_precede_an_error_and_show_once_on_success(capsys, monkeypatch):
    """A NumPy RuntimeWarning before a refusal is not printed (the one error line is); on success
    each distinct warning is one ``vcsim: warning:`` line."""
    import vcsim.cli.analytic
    from vcsim.errors import VcsimError

    def warns_then(fails):
        def command(args):
            np.log(np.zeros(2))                      # RuntimeWarning: divide by zero, twice alike
            np.log(np.zeros(2))
            if fails:
                raise VcsimError("a refusal")
        return command
    for fails, status in ((True, 2), (False, 0)):
        monkeypatch.setattr(vcsim.cli.analytic, "cmd_info", warns_then(fails))
        code, _, err = run(capsys, "info", "ipod-touch4")
        assert code == status
        expected = (["vcsim: error: a refusal"] if fails else
                    ["vcsim: warning: RuntimeWarning: divide by zero encountered in log"])
        assert err.strip().splitlines() == expected


def test_a_bug_is_one_line_and_exit_70_not_a_traceback(capsys, monkeypatch):
    import vcsim.cli.analytic

    def broken(args):
        raise KeyError("eye.focus_mm")
    monkeypatch.setattr(vcsim.cli.analytic, "cmd_info", broken)
    code, _, err = run(capsys, "info", "ipod-touch4")
    assert code == 70 and err.strip().splitlines() == [
        "vcsim: internal error: KeyError: 'eye.focus_mm' (a bug in vcsim; rerun with VCSIM_DEBUG=1 for the traceback)"]


def test_a_deleted_working_directory_is_named(tmp_path, monkeypatch, capsys):
    gone = tmp_path / "gone"
    gone.mkdir()
    monkeypatch.chdir(gone)
    gone.rmdir()
    code, _, err = run(capsys, "demo", "--out", "d")
    monkeypatch.chdir(tmp_path)
    assert code == 2 and err.strip() == ("vcsim: error: the current directory no longer exists (deleted or moved); "
                                         "cd into an existing folder")


def test_ctrl_c_in_a_sweep_is_one_line(tmp_path):
    """A terminal's Ctrl-C reaches the whole process group, Dask's workers too: only vcsim answers."""
    import os
    import signal
    import subprocess
    import sys
    import time
    proc = subprocess.Popen([sys.executable, "-m", "vcsim.cli", "figure", "tradeoff", "--out", "f"], cwd=tmp_path,
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True, start_new_session=True)
    time.sleep(4)
    deadline = time.monotonic() + 120
    while proc.poll() is None and time.monotonic() < deadline:      # the workers may still be starting
        os.killpg(proc.pid, signal.SIGINT)
        time.sleep(2)
    err = proc.stderr.read()
    assert proc.wait(timeout=30) == 130 and err == "vcsim: interrupted\n", err
    assert list(tmp_path.iterdir()) == []


def test_a_full_disk_under_junit_writes_nothing(tmp_path, monkeypatch, capsys):
    """The JUnit file is written last; when it cannot be, the diagnostics it describes go too."""
    import shutil
    from pathlib import Path

    import vcsim.validate.junit
    refs = Path(__file__).resolve().parents[1] / "validation" / "refs"
    shutil.copytree(refs / "ipod-crop-air", tmp_path / "refs" / "ipod-crop-air")
    write_exr(tmp_path / "refs" / "ipod-crop-air" / "reference.exr",
              1.05 * read_image(refs / "ipod-crop-air" / "reference.exr"))       # fails: diagnostics written

    class Full:
        def __init__(self, path):
            self.path = path

        def __enter__(self):
            raise OSError(28, "No space left on device", str(self.path))

        def __exit__(self, *exc):
            return False
    monkeypatch.setattr(vcsim.validate.junit, "atomic_file", Full)
    monkeypatch.chdir(tmp_path)
    code, _, err = run(capsys, "regress", "ipod-crop-air", "--refs", "refs", "--junit", "j.xml", "--out", "diag")
    assert code == 2 and err.strip() == "vcsim: error: cannot write j.xml: No space left on device"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["refs"]
