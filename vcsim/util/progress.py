"""Progress bars (tqdm) for long work: renders, sweeps, solves over a second."""

from __future__ import annotations

import sys

from tqdm import tqdm


def progress_bar(total=None, desc: str = "", enabled: bool = True) -> tqdm:
    """A tqdm bar on stderr that only draws after a second, so short work stays quiet.

    Drawn only on a terminal: logs and pipes get the results, not carriage-return noise.
    """
    return tqdm(total=total, desc=desc, disable=not (enabled and sys.stderr.isatty()),
                file=sys.stderr, delay=1.0,
                leave=False, dynamic_ncols=True)
