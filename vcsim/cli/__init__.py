"""The ``vcsim`` command line: parse, call the library, print.

Every error is one line on stderr, ``vcsim: error: ...``, with exit status 2; every output is
claimed (:mod:`vcsim.util.outputs`) before any work starts.

Commands live by half: :mod:`~vcsim.cli.analytic`, :mod:`~vcsim.cli.photographs`,
:mod:`~vcsim.cli.studies`; what they share in :mod:`~vcsim.cli.arguments`.
"""

from __future__ import annotations

import argparse
import os
import signal
import sys
import warnings

from vcsim.cli import analytic, photographs, studies
from vcsim.cli.arguments import Parser
from vcsim.errors import VcsimError, one_line
from vcsim.util.outputs import public_path, terminate_on_sigterm
from vcsim.version import __version__


def build_parser() -> argparse.ArgumentParser:
    parser = Parser(prog="vcsim", description="Simulate and check vision-correcting light-field displays "
                                               "(Huang et al. 2014).")
    parser.add_argument("--version", action="version", version=f"vcsim {__version__}")
    sub = parser.add_subparsers(dest="command", required=True)
    for add in (analytic.parse_info, analytic.parse_eye, analytic.parse_solve, analytic.parse_demo,
                photographs.parse_render, photographs.parse_regress, studies.parse_figure, studies.parse_bench):
        add(sub)
    return parser


INTERNAL_ERROR = 70        # EX_SOFTWARE: a bug in vcsim, not bad input


def _os_error(exc: OSError) -> str:
    """One line for a failed file operation, naming the file as the user did (not its staging copy)."""
    verb = "write" if exc.errno in _WRITE_ERRNOS else "access"
    where = public_path(str(exc.filename)) if exc.filename else "a file (the operating system did not say which)"
    return f"cannot {verb} {where}: {exc.strerror or one_line(exc)}"


_WRITE_ERRNOS = {28, 30, 122}     # ENOSPC, EROFS, EDQUOT


def _run(argv) -> int:
    try:
        os.getcwd()
    except OSError:
        print("vcsim: error: the current directory no longer exists (deleted or moved); cd into an existing "
              "folder", file=sys.stderr)
        return 2
    try:
        args = build_parser().parse_args(argv)
        args.func(args)
    except VcsimError as exc:
        print(f"vcsim: error: {one_line(exc)}", file=sys.stderr)
        return 2
    except OSError as exc:
        print(f"vcsim: error: {_os_error(exc)}", file=sys.stderr)
        return 2
    except MemoryError:
        print("vcsim: error: out of memory (the job is larger than this machine; shrink the panel, the pupil "
              "or the samples)", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("vcsim: interrupted", file=sys.stderr)
        return 130
    except SystemExit as exc:          # argparse's refusals, --help, --version, SIGTERM
        return exc.code if isinstance(exc.code, int) else 2
    except Exception as exc:           # noqa: BLE001 -- a bug: one line, not a traceback (VCSIM_DEBUG=1 shows it)
        if os.environ.get("VCSIM_DEBUG"):
            raise
        print(f"vcsim: internal error: {type(exc).__name__}: {one_line(exc)} (a bug in vcsim; rerun with "
              "VCSIM_DEBUG=1 for the traceback)", file=sys.stderr)
        return INTERNAL_ERROR
    return 0


def _interrupt_once(signum, frame):
    """Ctrl-C: stop the work; a second Ctrl-C while vcsim cleans up (closing Dask's workers,
    removing its staging folders) is ignored, so the clean-up finishes and the line is one."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    raise KeyboardInterrupt


def main(argv=None) -> int:
    """Run one command line; returns the exit status (0, 2 for bad input, 130 interrupted, 70 a bug).

    Python warnings (NumPy's ``RuntimeWarning``, ...) never add lines before an error: a failed
    command prints its one error line only; a successful one prints each distinct warning once,
    as one ``vcsim: warning:`` line.
    """
    terminate_on_sigterm()
    previous = signal.signal(signal.SIGINT, _interrupt_once)
    try:
        with warnings.catch_warnings(record=True) as caught:
            status = _run(argv)
    finally:
        if signal.getsignal(signal.SIGINT) is _interrupt_once:    # not interrupted: as it was; else the
            signal.signal(signal.SIGINT, previous)                # process exits ignoring more Ctrl-C
    if status == 0:
        for text in dict.fromkeys(f"{w.category.__name__}: {one_line(w.message)}" for w in caught):
            print(f"vcsim: warning: {text}", file=sys.stderr)
    return status
