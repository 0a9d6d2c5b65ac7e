"""The thread count of the OpenBLAS libraries a process has loaded (numpy's, scipy's).

Found where threadpoolctl finds them: the shared libraries in ``/proc/self/maps``, through
their own accessors. Where there are none (or no ``/proc``), nothing is changed.
"""

from __future__ import annotations

import contextlib
from collections.abc import Callable, Iterator

BLAS_THREAD_SETTERS = (
    ('scipy_openblas_get_num_threads64_', 'scipy_openblas_set_num_threads64_'),
    ('scipy_openblas_get_num_threads', 'scipy_openblas_set_num_threads'),
    ('openblas_get_num_threads64_', 'openblas_set_num_threads64_'),
    ('openblas_get_num_threads', 'openblas_set_num_threads'),
)
"""OpenBLAS's thread count accessors, by build (numpy's and scipy's wheels, system ones)."""


def limit_blas_threads(count: int = 1) -> Callable[[], None]:
    """Every loaded OpenBLAS on ``count`` threads; returns what sets them back as they were."""
    import ctypes

    restore = []
    try:
        with open('/proc/self/maps', encoding='utf-8') as handle:
            paths = {line.split()[-1] for line in handle if 'openblas' in line.lower()}
    except OSError:
        paths = set()
    for path in sorted(paths):
        try:
            lib = ctypes.CDLL(path)
        except OSError:
            continue
        for get, set_ in BLAS_THREAD_SETTERS:
            if hasattr(lib, get) and hasattr(lib, set_):
                before = int(getattr(lib, get)())
                getattr(lib, set_)(count)
                restore.append((getattr(lib, set_), before))
                break

    def back() -> None:
        for setter, before in restore:
            setter(before)

    return back


@contextlib.contextmanager
def one_blas_thread() -> Iterator[None]:
    """Every loaded OpenBLAS on one thread for the duration, then as it was."""
    back = limit_blas_threads(1)
    try:
        yield
    finally:
        back()
