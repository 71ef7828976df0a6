"""Compile cost of the kernels: how many signatures and libraries a scenario compiles (never wall time).

numba re-optimizes a callee's library, with everything it calls, in every library that links
it, so each extra signature or wrapper level over the CARE solver's call tree costs seconds on a
first run. These tests pin the structure that keeps that cost down.
"""

from __future__ import annotations

import pytest

from sdreapf import accel

pytestmark = pytest.mark.skipif(not accel.AVAILABLE, reason="compiled kernels (numba) not available")


def _dispatchers() -> dict[str, object]:
    from numba.core.registry import CPUDispatcher

    from sdreapf.models import hexarotor_kernels
    from sdreapf.riccati import compiled, kernels

    found = {}
    for module in (compiled, kernels, hexarotor_kernels):
        for name, value in vars(module).items():
            if isinstance(value, CPUDispatcher) and value.py_func.__module__ == module.__name__:
                found[f"{module.__name__.rsplit('.', 1)[-1]}.{name}"] = value
    return found


def test_paper_uav_compiles_each_kernel_once() -> None:
    from sdreapf.config.scenario import load_scenario
    from sdreapf.experiments.runner import warm_up_kernels

    warm_up_kernels(load_scenario("paper-uav"))
    counts = {name: len(d.signatures) for name, d in _dispatchers().items()}  # type: ignore[attr-defined]
    assert counts["compiled.warm_solve"] == 1
    assert counts["hexarotor_kernels.sdre_step"] == 1
    # Inlined into their compiled callers: no library of their own over the solver's call tree.
    assert counts["compiled.warm_core"] == 0
    assert counts["compiled.control_step"] == 0
    # One signature per kernel (no layout, readonly or int/float duplicates); _copy: real C and complex F sources.
    extra = {name: n for name, n in counts.items() if n > (2 if name == "compiled._copy" else 1)}
    assert extra == {}


def test_solver_kernels_do_not_pull_string_formatting() -> None:
    """Slice assignment and ``sum(axis=...)`` bring numba's formatted error messages (unicode code) into a kernel."""
    import inspect
    import io
    import tokenize

    from sdreapf.riccati import compiled

    tokens = tokenize.generate_tokens(io.StringIO(inspect.getsource(compiled)).readline)
    code = " ".join(t.string for t in tokens if t.type not in (tokenize.COMMENT, tokenize.STRING))
    assert "[ : , : ] =" not in code
    assert ". sum ( axis" not in code
