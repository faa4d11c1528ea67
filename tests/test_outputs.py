"""The one safe writer: --force replaces only vcsim's own output; temporaries never outlive a run."""

from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from vcsim.cli import main
from vcsim.errors import VcsimError
from vcsim.images.io import write_exr, write_png
from vcsim.util.outputs import STAGING_PREFIX, STAMP, Outputs, is_marked, marked, read_stamp
from vcsim.validate.junit import JUnitCase, write_junit

SMALL = ["ipod-touch4", "--set", "panel.width_px=100", "--set", "panel.height_px=80"]
REFS = Path(__file__).resolve().parents[1] / "validation" / "refs"


def _staging(folder: Path) -> list[str]:
    return [p.name for p in folder.iterdir() if p.name.startswith(STAGING_PREFIX)]


def _vcsim_folder(folder: Path, names=("a.exr", "b.png")) -> Path:
    """A folder as vcsim leaves it: its files and a stamp of them."""
    with Outputs() as out:
        staged = out.folder(folder)
        for name in names:
            (write_exr if name.endswith(".exr") else write_png)(staged / name, np.zeros((2, 2)))
    return folder


def test_force_replaces_vcsims_own_folder_with_normal_permissions(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert main(["demo", *SMALL, "--out", "d"]) == 0
    first = read_stamp(tmp_path / "d")
    assert {"pattern.exr", "metrics.json", "side_by_side.png"} <= set(first)
    assert set(os.listdir(tmp_path / "d")) == set(first) | {STAMP}
    umask = os.umask(0)
    os.umask(umask)
    assert (tmp_path / "d").stat().st_mode & 0o777 == 0o777 & ~umask
    assert main(["demo", *SMALL, "--target", "checker", "--out", "d", "--force"]) == 0
    assert set(read_stamp(tmp_path / "d")) == set(first) and read_stamp(tmp_path / "d") != first
    assert not _staging(tmp_path)


def test_a_folder_that_contains_the_working_directory_is_refused(tmp_path, monkeypatch):
    (tmp_path / "a" / "b").mkdir(parents=True)
    monkeypatch.chdir(tmp_path / "a" / "b")
    for target in (".", "..", str(tmp_path)):
        with pytest.raises(VcsimError, match="current directory"):
            Outputs(force=True).folder(target)


def test_files_added_to_a_folder_replace_only_unchanged_listed_ones(tmp_path):
    folder = _vcsim_folder(tmp_path / "figs", ["a.png"])
    (folder / "b.png").write_bytes(b"the user's")
    with Outputs(force=True) as out:                                     # claimable; nothing written
        out.into_folder(folder, ["a.png"])
    with pytest.raises(VcsimError, match="exists"):
        Outputs(force=False).into_folder(folder, ["a.png"])
    with pytest.raises(VcsimError, match="not written by vcsim"):
        Outputs(force=True).into_folder(folder, ["b.png"])
    (folder / "a.png").write_bytes(b"edited by the user since")
    with pytest.raises(VcsimError, match="changed since"):
        Outputs(force=True).into_folder(folder, ["a.png"])


def test_an_empty_sub_folder_of_the_users_is_not_vcsims(tmp_path):
    folder = _vcsim_folder(tmp_path / "d")
    (folder / "my-notes").mkdir()
    with pytest.raises(VcsimError, match="did not write.*my-notes"):
        Outputs(force=True).folder(folder)
    assert (folder / "my-notes").is_dir()


def test_a_failed_run_leaves_neither_output_nor_temporary(tmp_path):
    with pytest.raises(RuntimeError):
        with Outputs() as out:
            (out.folder(tmp_path / "out") / "half.exr").write_bytes(b"half")
            write_exr(out.file(tmp_path / "also.exr", "exr"), np.zeros((2, 2)))
            raise RuntimeError("the solve failed")
    assert list(tmp_path.iterdir()) == []


def test_what_the_user_saves_into_the_folder_while_the_run_goes_is_kept(tmp_path):
    folder = _vcsim_folder(tmp_path / "d")
    with Outputs(force=True) as out:
        write_exr(out.folder(folder) / "a.exr", np.ones((2, 2)))
        (folder / "notes.txt").write_text("saved while the run went")
        (folder / "sub").mkdir()
    assert (folder / "notes.txt").read_text() == "saved while the run went" and (folder / "sub").is_dir()
    assert not (folder / "b.png").exists() and set(read_stamp(folder)) == {"a.exr"}
    assert "notes.txt" in out.notes[0]
    with pytest.raises(VcsimError, match="a.exr appeared while the run went"):   # where a new file goes
        with Outputs(force=True) as out:
            write_exr(out.folder(tmp_path / "e") / "a.exr", np.ones((2, 2)))
            (tmp_path / "e").mkdir()
            (tmp_path / "e" / STAMP).write_text('{"files": {}}')
            (tmp_path / "e" / "a.exr").write_text("the user's")
    assert (tmp_path / "e" / "a.exr").read_text() == "the user's" and not _staging(tmp_path)


def test_a_file_of_an_output_folder_is_in_its_stamp(tmp_path):
    """validate --junit DIR/junit.xml: the JUnit file is one of the folder's files, so vcsim does
    not refuse its own folder the next time."""
    folder = tmp_path / "v"
    for force in (False, True):
        with Outputs(force=force) as out:
            write_exr(out.folder(folder) / "a.exr", np.zeros((2, 2)))
            write_junit(out.file(folder / "junit.xml", "junit"), "suite", [JUnitCase("a", "c", True)])
        assert set(read_stamp(folder)) == {"a.exr", "junit.xml"}


def test_marks_tell_vcsims_files_from_the_users(tmp_path):
    import OpenEXR
    from PIL import Image
    own = {"exr": write_exr(tmp_path / "own.exr", np.zeros((2, 2))),
           "png": write_png(tmp_path / "own.png", np.zeros((2, 2)))}
    for kind, text in (("toml", "a = 1\n"), ("scene", '<?xml version="1.0"?>\n<scene/>\n'),
                       ("junit", "<?xml version='1.0'?>\n<testsuites/>\n")):
        own[kind] = tmp_path / f"own.{kind}"
        own[kind].write_text(marked(kind, text))
    theirs = {"exr": tmp_path / "their.exr", "png": tmp_path / "their.png", "toml": tmp_path / "their.toml",
              "scene": tmp_path / "their.xml", "junit": tmp_path / "their.xml"}
    with OpenEXR.File({"type": OpenEXR.scanlineimage}, {"Y": np.zeros((2, 2), np.float32)}) as exr:
        exr.write(str(theirs["exr"]))
    Image.fromarray(np.zeros((2, 2), np.uint8)).save(theirs["png"])
    theirs["toml"].write_text("# mine\na = 1\n")
    theirs["scene"].write_text('<?xml version="1.0"?>\n<scene version="3.0.0"/>\n')
    for kind, path in own.items():
        assert is_marked(path, kind) and not is_marked(theirs[kind], kind), kind
    assert not is_marked(own["scene"], "junit")           # a scene is not a JUnit report


def test_outputs_follow_the_umask(tmp_path):
    umask = os.umask(0o027)
    try:
        with Outputs() as out:
            write_junit(out.file(tmp_path / "j.xml", "junit"), "suite", [JUnitCase("a", "c", True)])
            write_exr(out.file(tmp_path / "a.exr", "exr"), np.zeros((2, 2)))
    finally:
        os.umask(umask)
    assert {p.name: p.stat().st_mode & 0o777 for p in tmp_path.iterdir()} == {"j.xml": 0o640, "a.exr": 0o640}


_CLAIM_AND_WAIT = ("import signal, sys, time\n"
                   "from vcsim.util.outputs import Outputs, terminate_on_sigterm\n"
                   "signal.signal(signal.SIGINT, signal.default_int_handler)\n"   # Ctrl-C even when started in the
                   "terminate_on_sigterm()\n"                                     # background (where it is ignored)
                   "with Outputs() as out:\n"
                   "    (out.folder(sys.argv[1]) / 'part.exr').write_bytes(b'x')\n"
                   "    print('staged', flush=True)\n"
                   "    time.sleep(60)\n")


def _claimer(target: Path) -> subprocess.Popen:
    proc = subprocess.Popen([sys.executable, "-c", _CLAIM_AND_WAIT, str(target)], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)
    assert proc.stdout.readline().strip() == "staged"
    return proc


@pytest.mark.parametrize("signum", [signal.SIGTERM, signal.SIGINT])
def test_a_signal_removes_the_staging_folder(tmp_path, signum):
    """A run killed while it writes (SIGTERM from a job scheduler, Ctrl-C) leaves no .vcsim-* folder."""
    proc = _claimer(tmp_path / "out")
    assert _staging(tmp_path)
    proc.send_signal(signum)
    start = time.monotonic()
    proc.wait(timeout=30)
    assert time.monotonic() - start < 30
    assert proc.returncode != 0
    assert list(tmp_path.iterdir()) == []


def test_another_live_run_is_not_disturbed_and_a_dead_ones_staging_is_removed(tmp_path):
    """Two runs on one output: the second is refused while the first lives; after kill -9 (no
    clean-up possible) the next run removes the dead run's staging folder and writes."""
    proc = _claimer(tmp_path / "out")
    try:
        with pytest.raises(VcsimError, match=f"being written by another vcsim run \\(process {proc.pid}\\)"):
            with Outputs() as out:
                out.folder(tmp_path / "out")
        with Outputs() as out:                             # the same parent, another target: fine
            out.folder(tmp_path / "other")
    finally:
        proc.kill()
        proc.wait(timeout=30)
    dead = _staging(tmp_path)
    assert len(dead) == 1 and dead[0].startswith(f"{STAGING_PREFIX}{proc.pid}-")
    with Outputs() as out:
        write_exr(out.folder(tmp_path / "out") / "a.exr", np.zeros((2, 2)))
    assert not _staging(tmp_path) and sorted(os.listdir(tmp_path / "out")) == [STAMP, "a.exr"]


def test_regress_out_never_deletes(tmp_path, monkeypatch):
    """Diagnostics go into a vcsim folder beside what is there; a reference folder is refused."""
    shutil.copytree(REFS, tmp_path / "refs")
    before = sorted(p.relative_to(tmp_path).as_posix() for p in (tmp_path / "refs").rglob("*"))
    monkeypatch.chdir(tmp_path)
    assert main(["regress", "ipod-crop-air", "--refs", "refs", "--out", "refs"]) == 2
    assert main(["regress", "ipod-crop-air", "--refs", "refs", "--out", "refs/ipod-crop-air"]) == 2
    assert sorted(p.relative_to(tmp_path).as_posix() for p in (tmp_path / "refs").rglob("*")) == before


def test_a_failing_figure_leaves_no_figure(tmp_path, monkeypatch, capsys):
    """figure all: the last figure failing leaves none of the ten made before it."""
    import vcsim.figures
    names, made = list(vcsim.figures.FIGURES), []

    def make(name, out, **options):
        if len(made) == len(names) - 1:
            raise VcsimError(f"figure {name} failed")
        made.append(name)
        (Path(out) / f"{name}.png").write_bytes(b"png")
        return {}
    monkeypatch.setattr(vcsim.figures, "make_figure", make)
    monkeypatch.chdir(tmp_path)
    assert main(["figure", "all", "--quick", "--out", "figs"]) == 2
    assert made == names[:-1] and list(tmp_path.iterdir()) == []
    assert capsys.readouterr().err.strip().splitlines() == [f"vcsim: error: figure {names[-1]} failed"]


def test_a_full_disk_is_one_line_and_leaves_nothing(tmp_path, monkeypatch, capsys):
    """OpenEXR's RuntimeError and Python's OSError on a full disk: one line naming the file as the
    user gave it, exit 2, and neither the outputs written before it nor a staging folder."""
    import OpenEXR
    monkeypatch.chdir(tmp_path)

    def no_space(self, path):
        raise RuntimeError(f'Failed to write pixel data to image file "{path}". No space left on device.')
    monkeypatch.setattr(OpenEXR.File, "write", no_space)
    assert main(["solve", *SMALL, "camera", "--out", "p.exr", "--perceived", "q.exr"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "cannot write p.exr" in err[0] and "No space left" in err[0], err
    assert list(tmp_path.iterdir()) == []


def test_a_real_full_disk(tmp_path, monkeypatch, capsys):
    """The same on a real, full file system (a 64 KiB tmpfs; needs mount rights, as root in CI)."""
    mount = tmp_path / "tiny"
    mount.mkdir()
    if subprocess.run(["mount", "-t", "tmpfs", "-o", "size=64k", "tmpfs", str(mount)],
                      capture_output=True).returncode != 0:
        pytest.skip("cannot mount a tmpfs here (not root)")
    try:
        monkeypatch.chdir(mount)
        assert main(["demo", *SMALL, "--out", "d"]) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and "No space left on device" in err[0], err
        assert os.listdir(mount) == []
    finally:
        monkeypatch.chdir(tmp_path)
        subprocess.run(["umount", str(mount)], check=True)


def test_stamps_of_earlier_versions_are_trusted_by_name(tmp_path):
    folder = tmp_path / "old"
    folder.mkdir()
    (folder / "a.exr").write_bytes(b"x")
    (folder / STAMP).write_text(json.dumps({"files": ["a.exr"]}))
    assert read_stamp(folder) == {"a.exr": None}
    with Outputs(force=True) as out:
        write_exr(out.folder(folder) / "b.exr", np.zeros((2, 2)))
    assert sorted(os.listdir(folder)) == [STAMP, "b.exr"]
