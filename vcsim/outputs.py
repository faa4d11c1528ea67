"""One safe writer: every file and folder vcsim writes is claimed here before any work starts.

The rule is structural: ``--force`` replaces only what vcsim itself wrote.

* A single output file (``--out pattern.exr``) may replace an existing file only with ``force``,
  only if it is a regular file of the kind asked for (the same suffix), and never one of the
  command's inputs.
* An output folder (``demo``/``validate --out DIR``) carries a stamp, :data:`STAMP`, listing every
  file vcsim put there. ``force`` replaces a folder only when its stamp lists everything in it.
  Refused always: the current directory or a folder that contains it, the home directory, a
  repository root (a folder holding ``.git``), the file-system root and the regression references.
* Two outputs of one command on the same path are refused, and every output's parent must exist
  and be writable.

Folders are written into a temporary sibling (``.vcsim-*``) and renamed into place at the end; the
temporary goes on any exit, SIGINT and SIGTERM included (:func:`terminate_on_sigterm` turns
SIGTERM into an exception so ``finally`` blocks run).
"""

from __future__ import annotations

import contextlib
import json
import math
import os
import shutil
import signal
import tempfile
from collections.abc import Iterable, Iterator
from pathlib import Path

from vcsim import __version__
from vcsim.errors import VcsimError, one_line

STAMP = ".vcsim-output.json"
REFERENCE_MARK = "case.json"      # a regression reference case folder holds one


def terminate_on_sigterm() -> None:
    """Make SIGTERM raise ``SystemExit(143)`` so temporary outputs are cleaned up on the way out."""
    def handler(signum, frame):
        raise SystemExit(128 + signum)
    signal.signal(signal.SIGTERM, handler)


def _writable_parent(path: Path, what: str) -> None:
    parent = path.parent
    if not parent.is_dir():
        raise VcsimError(f"cannot write {what} {path}: folder {parent} does not exist")
    try:                                     # a real probe: permissions, read-only mounts, root alike
        with tempfile.TemporaryFile(dir=parent, prefix=".vcsim-probe-"):
            pass
    except OSError as exc:
        raise VcsimError(f"cannot write {what} {path}: folder {parent} is not writable "
                         f"({exc.strerror or one_line(exc)})") from None


def _protected_reason(folder: Path, protected: Iterable[Path]) -> str | None:
    """Why ``folder`` may never be an output folder, or None."""
    real = folder.resolve()
    cwd = Path.cwd().resolve()
    if real == cwd or real in cwd.parents:
        return "it is the current directory or contains it"
    if real == Path.home().resolve():
        return "it is the home directory"
    if real == Path(real.anchor):
        return "it is the file-system root"
    if (real / ".git").exists():
        return "it is a repository root"
    if real.is_dir() and any((case / REFERENCE_MARK).is_file() for case in [real, *real.glob("*/")]):
        return "it holds regression references"
    for other in protected:
        other = Path(other).resolve()
        if real == other or real in other.parents or other in real.parents:
            return f"it overlaps the reference folder {other}"
    return None


def read_stamp(folder: Path) -> set[str] | None:
    """The files (relative paths) vcsim wrote into ``folder``, or None if it carries no stamp."""
    try:
        data = json.loads((folder / STAMP).read_text())
        return set(data["files"])
    except (OSError, ValueError, KeyError, TypeError):
        return None


def _foreign_files(folder: Path) -> list[str]:
    """Entries of ``folder`` its stamp does not list (everything, if it has no stamp)."""
    listed = read_stamp(folder) or set()
    entries = [p.relative_to(folder).as_posix() for p in sorted(folder.rglob("*"))
               if not p.is_dir() or p.is_symlink()]
    return [name for name in entries if name != STAMP and name not in listed]


def _refuse_foreign(folder: Path) -> None:
    foreign = _foreign_files(folder)
    if foreign:
        shown = ", ".join(foreign[:3]) + (f" and {len(foreign) - 3} more" if len(foreign) > 3 else "")
        raise VcsimError(f"output folder {folder} holds files vcsim did not write ({shown}); "
                         "choose a new folder")


def claim_files(paths: Iterable, force: bool, inputs: Iterable = ()) -> list[Path]:
    """Check single output files before any work (see module doc); return them as Paths.

    ``None`` entries (options not given) are skipped.
    """
    claimed, seen = [], {}
    sources = {Path(p).resolve() for p in inputs if p is not None}
    for path in paths:
        if path is None:
            continue
        path = Path(path)
        real = path.resolve()
        if real in seen:
            raise VcsimError(f"two outputs of one command on the same path: {seen[real]} and {path}")
        seen[real] = path
        if real in sources:
            raise VcsimError(f"output {path} is also an input of this command; choose another path")
        if path.is_dir():
            raise VcsimError(f"output {path} is a folder; give a file path")
        _writable_parent(path, "output")
        if path.exists() or path.is_symlink():
            if not force:
                raise VcsimError(f"{path} exists (use --force to replace it)")
            if path.is_symlink() or not path.is_file():
                raise VcsimError(f"output {path} exists and is not a regular file; not replacing it")
        claimed.append(path)
    return claimed


def _existing_folder(path, protected: Iterable) -> Path | None:
    """``path`` as an existing folder (None if missing); refuses protected folders and non-folders."""
    folder = Path(path)
    reason = _protected_reason(folder, protected)
    if reason:
        raise VcsimError(f"refusing to use {path} as an output folder: {reason}")
    if not (folder.exists() or folder.is_symlink()):
        return None
    if folder.is_symlink() or not folder.is_dir():
        raise VcsimError(f"output folder {path} exists and is not a folder")
    return folder


def claim_folder(path, force: bool, protected: Iterable = ()) -> Path:
    """Check an output folder that a run replaces as a whole (``demo``, ``validate``)."""
    folder = _existing_folder(path, protected)
    if folder is not None:
        if not force:
            raise VcsimError(f"output folder {path} exists (use --force to replace vcsim's earlier output)")
        if read_stamp(folder) is None:
            raise VcsimError(f"output folder {path} was not written by vcsim (no {STAMP}); choose a new folder")
        _refuse_foreign(folder)
    _writable_parent(Path(path), "output folder")
    return Path(path)


def claim_into_folder(path, names: Iterable[str], force: bool, protected: Iterable = ()) -> Path:
    """Check a folder that a run adds named files to (``figure``, ``bench render``, ``regress``).

    The folder may be missing (it is created, stamped), empty, or one vcsim stamped. A named file
    that exists is replaced only with ``force`` and only if the stamp lists it.
    """
    folder = _existing_folder(path, protected)
    if folder is not None:
        listed = read_stamp(folder)
        if listed is None and any(folder.iterdir()):
            raise VcsimError(f"output folder {path} holds files vcsim did not write; choose a new folder")
        for name in names:
            if (folder / name).exists():
                if not force:
                    raise VcsimError(f"{folder / name} exists (use --force to replace it)")
                if name not in (listed or set()):
                    raise VcsimError(f"{folder / name} was not written by vcsim; not replacing it")
    _writable_parent(Path(path), "output folder")
    return Path(path)


def _write_stamp(folder: Path, files: Iterable[str]) -> None:
    (folder / STAMP).write_text(json.dumps({"written_by": f"vcsim {__version__}",
                                            "files": sorted(set(files))}, indent=1))


def _listing(folder: Path) -> list[str]:
    return [p.relative_to(folder).as_posix() for p in folder.rglob("*") if p.is_file() and p.name != STAMP]


def _normal_permissions(path: Path, mode: int) -> None:
    """``chmod`` to ``mode`` less the user's umask (what a plain ``open``/``mkdir`` would give)."""
    umask = os.umask(0)
    os.umask(umask)
    path.chmod(mode & ~umask)


@contextlib.contextmanager
def _temporary_sibling(folder: Path) -> Iterator[Path]:
    staging = Path(tempfile.mkdtemp(prefix=".vcsim-", dir=folder.absolute().parent))
    try:
        _normal_permissions(staging, 0o777)
        yield staging
    finally:
        shutil.rmtree(staging, ignore_errors=True)


@contextlib.contextmanager
def staged_folder(folder) -> Iterator[Path]:
    """Yield a temporary sibling of a claimed folder; on success it replaces ``folder``, stamped.

    A failure (or a signal) leaves the old ``folder`` untouched and no temporary behind.
    """
    folder = Path(folder)
    with _temporary_sibling(folder) as staging:
        yield staging
        _write_stamp(staging, _listing(staging))
        if folder.exists():
            old = folder.absolute().parent / f"{staging.name}-old"
            folder.rename(old)
            staging.rename(folder)
            shutil.rmtree(old)
        else:
            staging.rename(folder)


@contextlib.contextmanager
def staged_files(folder) -> Iterator[Path]:
    """Yield a temporary folder; on success its files move into ``folder`` (created, stamped).

    For :func:`claim_into_folder` outputs: nothing in ``folder`` is deleted, and a failure
    leaves neither the new files nor a new, empty ``folder``.
    """
    folder = Path(folder)
    with _temporary_sibling(folder) as staging:
        yield staging
        names = _listing(staging)
        created = not folder.exists()
        if created:
            folder.mkdir()
        listed = read_stamp(folder) or set()
        for name in names:
            (folder / name).parent.mkdir(parents=True, exist_ok=True)
            os.replace(staging / name, folder / name)
        _write_stamp(folder, listed | set(names))


@contextlib.contextmanager
def atomic_file(path) -> Iterator[Path]:
    """A temporary path beside ``path`` that replaces it on success (no half-written file)."""
    path = Path(path)
    fd, name = tempfile.mkstemp(prefix=f".{path.stem}.", suffix=path.suffix, dir=path.absolute().parent)
    os.close(fd)
    temporary = Path(name)
    try:
        yield temporary
        _normal_permissions(temporary, 0o666)
        os.replace(temporary, path)
    finally:
        temporary.unlink(missing_ok=True)


NULL_MEANINGS = {    # what an infinite value of a key means (keys matched whole, then by suffix)
    "noise_floor_psnr_db": "the render's variance is 0 in every judged cell",
    "agreement_psnr_db": "the rendered and predicted images are identical over the judged cells (MSE 0)",
    "psnr_db": "identical to the reference over the judged cells (MSE 0)",
}


def json_safe(data, reasons: dict | None = None, where: str = ""):
    """``data`` with every non-finite float replaced by None (JSON has no Infinity or NaN).

    Each replacement is recorded in ``reasons`` as ``{"key.path": "+inf" | "-inf" | "nan"}``, an
    infinity with what it means for keys of :data:`NULL_MEANINGS` (``"+inf: identical ..."``).
    """
    if isinstance(data, float) and not math.isfinite(data):
        if reasons is not None:
            kind = "nan" if math.isnan(data) else ("+inf" if data > 0 else "-inf")
            key = where.rsplit(".", 1)[-1]
            meaning = NULL_MEANINGS.get(key) or next((text for suffix, text in NULL_MEANINGS.items()
                                                      if key.endswith(suffix)), None)
            reasons[where] = f"{kind}: {meaning}" if meaning and kind == "+inf" else kind
        return None
    if isinstance(data, dict):
        return {k: json_safe(v, reasons, f"{where}.{k}" if where else str(k)) for k, v in data.items()}
    if isinstance(data, (list, tuple)):
        return [json_safe(v, reasons, f"{where}[{i}]") for i, v in enumerate(data)]
    if hasattr(data, "tolist") and hasattr(data, "dtype"):     # NumPy scalars and arrays
        return json_safe(data.tolist(), reasons, where)
    if isinstance(data, Path):
        return str(data)
    return data


def json_text(data) -> str:
    """Strict JSON of ``data``; non-finite numbers become null, listed under ``"null_because"``.

    E.g. a PSNR of two identical images is +inf: ``"psnr_db": null`` and
    ``"null_because": {"prefiltered.psnr_db": "+inf: identical to the reference ... (MSE 0)"}``.
    """
    reasons: dict[str, str] = {}
    clean = json_safe(data, reasons)
    if reasons and isinstance(clean, dict):
        clean["null_because"] = reasons
    return json.dumps(clean, indent=2, allow_nan=False)
