"""Reference runs made inside a long run, so that a ratio compares the same moments of a shared machine.

The speed of the 2-core guests here drifts by tens of percent within a minute. A long run (the
SciPy loop, a 100-robot team) averages that drift over its length; short reference runs made only
before or after it may catch a fast or a slow stretch. :class:`Interleaved` is a progress callback
for :func:`sdreapf.sim.simulate.simulate` that makes one reference run after each
``1 / marks`` of the long run and records how long it paused, so the caller takes the pauses out
of the long run's wall time.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Generic, TypeVar

T = TypeVar("T")


class Interleaved(Generic[T]):
    """Progress callback: ``reference()`` once at each of the fractions 1/marks, 2/marks, ..., 1 of a run.

    At most one reference run per callback: a run that reports progress less often than ``marks``
    times gets fewer. ``results`` holds what the reference runs returned, in order; ``paused_s``
    the wall seconds spent in them (s), to subtract from the long run's wall time.
    """

    def __init__(self, reference: Callable[[], T], marks: int = 10) -> None:
        if marks < 0:
            raise ValueError(f"marks = {marks}: must be >= 0")
        self.reference = reference
        self.marks = marks
        self.results: list[T] = []
        self.paused_s = 0.0
        self._next = 1

    def __call__(self, fraction: float) -> None:
        """Make the next reference run if the long run has passed its mark (``fraction`` of it done)."""
        if self._next <= self.marks and fraction >= self._next / self.marks:
            started = time.perf_counter()
            self.results.append(self.reference())
            self._next += 1
            self.paused_s += time.perf_counter() - started
