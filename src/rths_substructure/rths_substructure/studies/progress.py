"""A progress bar over a study's tests, on stderr and only on a terminal."""

from __future__ import annotations

import sys
from typing import Any


def progress_bar(total: int) -> Any:
    """A ``tqdm`` bar of ``total`` tests on stderr; it shows nothing without a tty.

    Args:
        total: Number of tests the bar counts (``bar.update()`` once per test).

    Returns:
        The bar; close it with ``bar.close()`` when the study ends.
    """
    from tqdm import tqdm

    # No monitor thread (it only tunes the refresh of a bar that stalls): a process without
    # threads of its own can fork its workers (identification's refinement does).
    tqdm.monitor_interval = 0
    return tqdm(total=total, unit='test', file=sys.stderr, disable=None)  # off without a tty
