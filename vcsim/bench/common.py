"""What the benches share: timing (medians of repeats), per-cell render noise and the fits of
noise and seconds against samples.
"""

from __future__ import annotations

import math
import statistics
import time

import numpy as np


def timed(fn):
    start = time.perf_counter()
    value = fn()
    return value, time.perf_counter() - start


def median_time(fn, repeats: int) -> float:
    return statistics.median(timed(fn)[1] for _ in range(max(1, repeats)))


def cell_noise(photo, mask) -> dict:
    """Per-cell noise of a render over ``mask``: relative (median variance) and absolute (mean)."""
    mean = float(np.mean(photo.perceived[mask]))
    return {"mean": mean, "noise_rel": math.sqrt(float(np.median(photo.variance[mask]))) / mean,
            "noise": math.sqrt(float(np.mean(photo.variance[mask])))}


def power_fit(samples, noise) -> tuple[float, float]:
    """Least-squares fit noise = c / samples^e in log-log; returns (c, e)."""
    slope, intercept = np.polyfit(np.log(samples), np.log(noise), 1)
    return float(math.exp(intercept)), float(-slope)


def samples_for_noise(samples, noise, aim: float) -> tuple[float, bool]:
    """Samples at which ``noise`` reaches ``aim``: log-log interpolation between the measured points
    (sorted by samples, noise falling), else the power-law fit; returns (samples, extrapolated)."""
    s, n = np.log(np.asarray(samples, float)), np.log(np.asarray(noise, float))
    if n.min() <= math.log(aim) <= n.max():
        for i in range(len(s) - 1):
            if (n[i] - math.log(aim)) * (n[i + 1] - math.log(aim)) <= 0 and n[i] != n[i + 1]:
                t = (math.log(aim) - n[i]) / (n[i + 1] - n[i])
                return float(math.exp(s[i] + t * (s[i + 1] - s[i]))), False
    c, e = power_fit(samples, noise)
    return float((c / aim) ** (1 / e)), True


def seconds_fit(samples, seconds) -> tuple[float, float]:
    """seconds = a + b samples (least squares, a >= 0)."""
    b, a = np.polyfit(np.asarray(samples, float), np.asarray(seconds, float), 1)
    return max(float(a), 0.0), float(b)


def text_table(rows: list[dict], columns: list[tuple]) -> list[str]:
    """A bench's rows as aligned text lines: a header, a rule, one line per row. Each column is
    ``(title, key, spec)``: ``key`` names the row's value or is a function of the row, ``spec`` its
    format (``">9.3f"``); a value that is absent or None prints as ``-``."""
    def width(spec: str) -> str:
        return spec[0] + "".join(c for c in spec[1:].split(".")[0] if c.isdigit())

    def cell(row: dict, key, spec: str) -> str:
        value = key(row) if callable(key) else row.get(key)
        return format("-", width(spec)) if value is None else format(value, spec)

    head = "".join(format(title, width(spec)) for title, _, spec in columns)
    return [head, "-" * len(head)] + ["".join(cell(r, key, spec) for _, key, spec in columns) for r in rows]
