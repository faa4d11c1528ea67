"""The one safe writer: --force replaces only vcsim's own output; temporaries never outlive a run."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time

import pytest

from vcsim.cli import main
from vcsim.errors import VcsimError
from vcsim.outputs import STAMP, claim_folder, claim_into_folder, read_stamp, staged_folder

SMALL = ["ipod-touch4", "--set", "panel.width_px=100", "--set", "panel.height_px=80"]


def test_force_replaces_vcsims_own_folder_with_normal_permissions(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert main(["demo", *SMALL, "--out", "d"]) == 0
    first = read_stamp(tmp_path / "d")
    assert {"pattern.exr", "metrics.json", "side_by_side.png"} <= first
    assert set(os.listdir(tmp_path / "d")) == first | {STAMP}
    umask = os.umask(0)
    os.umask(umask)
    assert (tmp_path / "d").stat().st_mode & 0o777 == 0o777 & ~umask
    assert main(["demo", *SMALL, "--target", "checker", "--out", "d", "--force"]) == 0
    assert read_stamp(tmp_path / "d") == first
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".vcsim-")]


def test_a_folder_that_contains_the_working_directory_is_refused(tmp_path, monkeypatch):
    (tmp_path / "a" / "b").mkdir(parents=True)
    monkeypatch.chdir(tmp_path / "a" / "b")
    for target in (".", "..", str(tmp_path)):
        with pytest.raises(VcsimError, match="current directory"):
            claim_folder(target, force=True)


def test_files_added_to_a_folder_replace_only_listed_ones(tmp_path):
    folder = tmp_path / "figs"
    folder.mkdir()
    claim_into_folder(folder, ["a.png"], force=False)          # an empty folder is adopted
    (folder / STAMP).write_text('{"files": ["a.png"]}')
    (folder / "a.png").write_bytes(b"old")
    (folder / "b.png").write_bytes(b"the user's")
    claim_into_folder(folder, ["a.png"], force=True)
    with pytest.raises(VcsimError, match="exists"):
        claim_into_folder(folder, ["a.png"], force=False)
    with pytest.raises(VcsimError, match="not written by vcsim"):
        claim_into_folder(folder, ["b.png"], force=True)


def test_a_failed_run_leaves_neither_output_nor_temporary(tmp_path):
    with pytest.raises(RuntimeError):
        with staged_folder(tmp_path / "out") as staging:
            (staging / "half.exr").write_bytes(b"half")
            raise RuntimeError("the solve failed")
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize("signum", [signal.SIGTERM, signal.SIGINT])
def test_a_signal_removes_the_temporary_folder(tmp_path, signum):
    """A run killed while it writes (SIGTERM from a job scheduler, Ctrl-C) leaves no .vcsim-* folder."""
    script = ("import sys, time\n"
              "from vcsim.outputs import staged_folder, terminate_on_sigterm\n"
              "terminate_on_sigterm()\n"
              "with staged_folder(sys.argv[1]) as staging:\n"
              "    (staging / 'part.exr').write_bytes(b'x')\n"
              "    print('staged', flush=True)\n"
              "    time.sleep(60)\n")
    proc = subprocess.Popen([sys.executable, "-c", script, str(tmp_path / "out")], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)
    assert proc.stdout.readline().strip() == "staged"
    assert [p.name for p in tmp_path.iterdir() if p.name.startswith(".vcsim-")]
    proc.send_signal(signum)
    start = time.monotonic()
    proc.wait(timeout=30)
    assert time.monotonic() - start < 30
    assert proc.returncode != 0
    assert list(tmp_path.iterdir()) == []


def test_regress_out_never_deletes(tmp_path, monkeypatch):
    """Diagnostics go into a vcsim folder beside what is there; a reference folder is refused."""
    import shutil
    from pathlib import Path
    refs = Path(__file__).resolve().parents[1] / "validation" / "refs"
    shutil.copytree(refs, tmp_path / "refs")
    before = sorted(p.relative_to(tmp_path).as_posix() for p in (tmp_path / "refs").rglob("*"))
    monkeypatch.chdir(tmp_path)
    assert main(["regress", "ipod-crop-air", "--refs", "refs", "--out", "refs"]) == 2
    assert main(["regress", "ipod-crop-air", "--refs", "refs", "--out", "refs/ipod-crop-air"]) == 2
    assert sorted(p.relative_to(tmp_path).as_posix() for p in (tmp_path / "refs").rglob("*")) == before
