"""JUnit XML for CI systems: one test case per image, from ``vcsim validate`` and ``vcsim regress``.

The format is the common subset CI systems read (Jenkins, GitLab, GitHub test reporters):
``<testsuites>`` holding one ``<testsuite>`` with ``tests``/``failures``/``errors``/``skipped``/
``time`` counts, optional ``<properties>``, and one ``<testcase classname name time>`` per image,
a failing one carrying ``<failure message type>`` with the numbers, every one a ``<system-out>``
with its figures. :func:`validation_cases` turns ``vcsim validate``'s metrics into cases (pass:
the rendered image agrees with the analytic prediction within the render's noise, i.e. the
Sidak-corrected per-cell Z-test passes); :func:`regression_cases` does the same for
``vcsim regress``'s results (pass: the render agrees with the committed reference).
"""

from __future__ import annotations

import datetime
import socket
import xml.etree.ElementTree as ET
from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from pathlib import Path

from vcsim.errors import VcsimError
from vcsim.util.outputs import atomic_file, marked


@dataclass
class JUnitCase:
    """One test case: an image that passed or failed."""

    name: str
    classname: str
    passed: bool
    seconds: float = 0.0
    message: str = ""       # one line: why it failed (shown by CI beside the case)
    details: str = ""       # the figures, as text (system-out; also the failure's body)


def write_junit(path, suite: str, cases: Iterable[JUnitCase], *, properties: Mapping[str, object] | None = None,
                timestamp: datetime.datetime | None = None) -> Path:
    """Write ``cases`` as one JUnit test suite named ``suite`` to ``path`` (replaced atomically).

    Returns the path. The parent folder must exist (the CLI claims ``path`` first,
    :class:`vcsim.util.outputs.Outputs`); the file is marked as vcsim's (:func:`vcsim.util.outputs.marked`) and
    gets the user's normal permissions.
    """
    cases = list(cases)
    path = Path(path)
    if not path.parent.is_dir():
        raise VcsimError(f"cannot write JUnit file {path}: folder {path.parent} does not exist")
    failures = sum(not c.passed for c in cases)
    seconds = f"{sum(c.seconds for c in cases):.3f}"
    stamp = (timestamp or datetime.datetime.now(datetime.UTC)).replace(microsecond=0).isoformat()
    root = ET.Element("testsuites", name=suite, tests=str(len(cases)), failures=str(failures), errors="0",
                      time=seconds)
    element = ET.SubElement(root, "testsuite", name=suite, tests=str(len(cases)), failures=str(failures),
                            errors="0", skipped="0", time=seconds, timestamp=stamp, hostname=socket.gethostname())
    if properties:
        props = ET.SubElement(element, "properties")
        for key, value in properties.items():
            ET.SubElement(props, "property", name=str(key), value=str(value))
    for case in cases:
        node = ET.SubElement(element, "testcase", classname=case.classname, name=case.name,
                             time=f"{case.seconds:.3f}")
        if not case.passed:
            failure = ET.SubElement(node, "failure", message=case.message or "failed", type="AssertionError")
            failure.text = case.details or case.message
        if case.details:
            ET.SubElement(node, "system-out").text = case.details
    ET.indent(root)
    text = marked("junit", ET.tostring(root, encoding="unicode", xml_declaration=True) + "\n")
    with atomic_file(path) as temporary:
        temporary.write_text(text, encoding="utf-8")
    return path


def _z_line(test: dict) -> str:
    beyond = f"|z| > {test['z_threshold']:.2f}" if "z_threshold" in test else "p < Sidak level"
    return (f"{100 * test['failing_fraction']:.3f}% of {test['cells']} cells beyond {beyond} (limit 0.2%), "
            f"global z {test['global_z']:+.2f} s.e. (limit 4)")


def validation_cases(metrics: Mapping) -> list[JUnitCase]:
    """One case per validated image (conventional, uncorrected, prefiltered) from ``vcsim validate``'s
    metrics: passed when its rendered image agrees with the prediction within the noise."""
    classname = f"vcsim.validate.{metrics.get('config') or 'display'}"
    cases = []
    for name in metrics["cases"]:
        m = metrics[name]
        test = m["z_test"]
        details = (f"{_z_line(test)}; agreement {_fmt(m['agreement_psnr_db'])} dB, noise floor "
                   f"{_fmt(m['noise_floor_psnr_db'])} dB, model error {m['model_error_rms']:.3g} RMS; "
                   f"rendered PSNR {_fmt(m['rendered']['psnr_db'])} dB vs predicted "
                   f"{_fmt(m['predicted']['psnr_db'])} dB")
        message = ("" if test["passed"] else
                   f"rendered {name} image disagrees with the model beyond the noise: {_z_line(test)}")
        cases.append(JUnitCase(name, classname, bool(test["passed"]), float(m.get("render_seconds", 0.0)),
                               message, details))
    return cases


def regression_cases(results: Mapping[str, Mapping], diagnostics: Path | str = "") -> list[JUnitCase]:
    """One case per ``vcsim regress`` case from :func:`vcsim.validate.regress.run_regression`'s results; a
    failing case names its diagnostics under the folder ``diagnostics``."""
    cases = []
    for name, r in results.items():
        details = _z_line(r) + (f"; diagnostics in {Path(diagnostics) / r['diagnostics']}" if "diagnostics" in r
                                else "")
        message = "" if r["passed"] else f"image regression: {_z_line(r)}"
        cases.append(JUnitCase(name, "vcsim.validate.regress", bool(r["passed"]), float(r.get("seconds", 0.0)),
                               message, details))
    return cases


def _fmt(value) -> str:
    return "n/a" if value is None else f"{value:.2f}"
