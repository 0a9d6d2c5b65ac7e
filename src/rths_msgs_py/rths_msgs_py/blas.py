"""The thread count of the OpenBLAS libraries a process has loaded (numpy's, scipy's).

Found where threadpoolctl finds them: the shared libraries in ``/proc/self/maps``, through
their own accessors. Where there are none (or no ``/proc``), nothing is changed.
"""

from __future__ import annotations

import contextlib
from collections.abc import Callable, Iterator
from typing import Any

BLAS_THREAD_SETTERS = (
    ('scipy_openblas_get_num_threads64_', 'scipy_openblas_set_num_threads64_'),
    ('scipy_openblas_get_num_threads', 'scipy_openblas_set_num_threads'),
    ('openblas_get_num_threads64_', 'openblas_set_num_threads64_'),
    ('openblas_get_num_threads', 'openblas_set_num_threads'),
)
"""OpenBLAS's thread count accessors, by build (numpy's and scipy's wheels, system ones)."""


def _accessors() -> list[tuple[Any, Any]]:
    """Every loaded OpenBLAS's ``(get, set)`` thread count functions, by library path."""
    import ctypes

    try:
        with open('/proc/self/maps', encoding='utf-8') as handle:
            paths = {line.split()[-1] for line in handle if 'openblas' in line.lower()}
    except OSError:
        paths = set()
    found = []
    for path in sorted(paths):
        try:
            lib = ctypes.CDLL(path)
        except OSError:
            continue
        for get, set_ in BLAS_THREAD_SETTERS:
            if hasattr(lib, get) and hasattr(lib, set_):
                found.append((getattr(lib, get), getattr(lib, set_)))
                break
    return found


def blas_threads() -> list[int]:
    """The thread count of every loaded OpenBLAS, by library path."""
    return [int(get()) for get, _ in _accessors()]


def limit_blas_threads(count: int = 1) -> Callable[[], None]:
    """Every loaded OpenBLAS on ``count`` threads; returns what sets them back as they were."""
    restore = []
    for get, set_ in _accessors():
        restore.append((set_, int(get())))
        set_(count)

    def back() -> None:
        for set_, before in restore:
            set_(before)

    return back


@contextlib.contextmanager
def one_blas_thread() -> Iterator[None]:
    """Every loaded OpenBLAS on one thread for the duration, then as it was."""
    back = limit_blas_threads(1)
    try:
        yield
    finally:
        back()
