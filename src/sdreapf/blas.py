"""The BLAS thread policy of the control loop, in one place (below every layer that uses it)."""

from __future__ import annotations

import contextlib
from collections.abc import Iterator

from threadpoolctl import threadpool_limits


@contextlib.contextmanager
def single_blas_thread() -> Iterator[None]:
    """Limit BLAS to one thread inside the block, restoring the caller's setting after.

    Multithreaded OpenBLAS makes SciPy's CARE 20-40x slower on these small matrices (see
    docs/performance.md). The limit is scoped so that code outside the control loop keeps its own
    setting.
    """
    with threadpool_limits(limits=1, user_api="blas"):
        yield
