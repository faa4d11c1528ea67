"""Memory guard: estimate what a job needs first, refuse what the machine cannot hold.

Estimates are named in the refusal, so a user sees what to shrink (the panel, the pupil, the
number of rays) instead of a MemoryError after minutes of work, or a crash.
"""

from __future__ import annotations

import os

from vcsim.errors import VcsimError


def available_bytes() -> int:
    """Memory available to a new allocation now (``MemAvailable``; else physical memory)."""
    try:
        with open("/proc/meminfo") as meminfo:
            for line in meminfo:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except OSError:
        pass
    return os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES")


def require(estimate_bytes: float, what: str) -> None:
    """Refuse (one line) work whose estimated memory exceeds what is available."""
    available = available_bytes()
    if estimate_bytes > available:
        raise VcsimError(f"{what} needs about {format_bytes(estimate_bytes)} of memory, more than the "
                         f"{format_bytes(available)} available")


def format_bytes(n: float) -> str:
    """``n`` bytes in binary units (3 digits); beyond a finite float, "more than any machine has"."""
    if not n < float("inf"):
        return "more bytes than any machine has"
    for unit in ("B", "KiB", "MiB", "GiB", "TiB", "PiB"):
        if abs(n) < 1024 or unit == "PiB":
            return f"{n:.3g} {unit}"
        n /= 1024
    return f"{n:.3g} PiB"
