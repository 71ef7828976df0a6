"""Compile cost of the kernels: how many signatures and libraries a scenario compiles (never wall time).

numba re-optimizes a callee's library, with everything it calls, in every library that links
it, so each extra signature or wrapper level over the CARE solver's call tree costs seconds on a
first run. These tests pin the structure that keeps that cost down.
"""

from __future__ import annotations

import pytest

from sdreapf import accel

pytestmark = pytest.mark.skipif(not accel.AVAILABLE, reason="compiled kernels (numba) not available")


_COUNT_SIGNATURES = """
import json
from sdreapf import accel
from sdreapf.config.scenario import load_scenario
from sdreapf.experiments.runner import warm_up_kernels
warm_up_kernels(load_scenario("paper-uav"))
modules = ("sdreapf.riccati.compiled", "sdreapf.riccati.kernels", "sdreapf.models.hexarotor_kernels")
counts = {}
for made in accel.kernels():  # module attributes and the copies made per kind of model (its SDRE step, its RK4 period)
    module = made.py_func.__module__
    if module in modules:
        counts[module.rsplit(".", 1)[-1] + "." + made.py_func.__name__] = len(made.signatures)
print(json.dumps(counts))
"""


@pytest.mark.slow  # compiles every kernel of paper-uav just in time in a fresh interpreter (about a minute)
def test_paper_uav_compiles_each_kernel_once() -> None:
    # In a fresh interpreter: other tests of this session call kernels with other signatures.
    import json
    import os
    import subprocess
    import sys

    env = {**os.environ, "SDREAPF_AOT": "0"}  # the just-in-time kernels' structure (the ahead-of-time ones compile nothing)
    done = subprocess.run([sys.executable, "-c", _COUNT_SIGNATURES], capture_output=True, text=True, timeout=900, check=False, env=env)
    assert done.returncode == 0, done.stderr[-2000:]
    counts = json.loads(done.stdout.strip().splitlines()[-1])
    assert counts["compiled.warm_solve"] == 1
    # paper-uav's two hexarotors are stepped by one group step and one team RK4, each calling the per-robot kernel inlined
    assert counts["hexarotor_kernels.hover_sdre_group_step"] == 1 and counts["hexarotor_kernels.hover_team_rk4"] == 1
    assert counts["hexarotor_kernels.hover_sdre_step"] <= 1 and counts["hexarotor_kernels.hover_rk4"] <= 1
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
