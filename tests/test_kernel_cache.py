"""The on-disk cache of the compiled kernels is keyed on every kernel source, not on the caller's file alone."""

import importlib
import json
import os
import pathlib
import pkgutil
import shutil
import subprocess
import sys
import textwrap

import numpy as np
import pytest

import sdreapf
from sdreapf import accel

PACKAGE = pathlib.Path(accel.__file__).parent
pytestmark = pytest.mark.skipif(not accel.AVAILABLE, reason="needs the compiled kernels (pip install sdreapf[fast])")


def _package_copy(tmp_path: pathlib.Path) -> pathlib.Path:
    """A copy of the package's sources (no caches, no extension) under ``tmp_path / "src"``."""
    copy = tmp_path / "src" / "sdreapf"
    shutil.copytree(PACKAGE, copy, ignore=shutil.ignore_patterns("__pycache__", "_aot_*"))
    return copy


def _defs(text: str) -> list[tuple[int, str]]:
    return [(n, line) for n, line in enumerate(text.splitlines()) if line.lstrip().startswith("def ")]


def test_every_file_with_compiled_kernels_is_in_the_stamp():
    """Every kernel the package makes, in whatever style (``@njit``, ``accel.njit(copy)``), has its file stamped."""
    for module in pkgutil.walk_packages(sdreapf.__path__, "sdreapf."):
        if not module.name.rpartition(".")[2].startswith(("_aot_", "__main__")):
            importlib.import_module(module.name)
    files = {str(pathlib.Path(getattr(k, "py_func", k).__code__.co_filename).resolve().relative_to(PACKAGE.resolve())) for k in accel.kernels()}
    files = {f.replace(os.sep, "/") for f in files}
    assert files <= set(accel.kernel_sources()), files - set(accel.kernel_sources())
    # the styles in use: decorated module functions, orca_lp's compiled copies made by calling accel.njit,
    # and the copies of one template bound to each model's kernels (accel.njit_specialized: the RK4 periods)
    assert {"riccati/compiled.py", "avoidance/measure.py", "control/orca_lp.py", "rk4.py"} <= files
    assert {"accel.py", "aot_build.py"} <= set(accel.kernel_sources())


_NEW_KERNEL_FILES = {
    "decorated": "from ..accel import njit\n\n\n@njit\ndef plus(x):\n    return x + 1.0\n",
    "copy compiled by a call": "from .. import accel\n\n\ndef plus(x):\n    return x + 1.0\n\n\nPLUS = accel.njit(plus)\n",
    "numba directly": "import numba\n\n\n@numba.jit(nopython=True, cache=True)\ndef plus(x):\n    return x + 1.0\n",
}


@pytest.mark.parametrize("text", list(_NEW_KERNEL_FILES.values()), ids=list(_NEW_KERNEL_FILES))
def test_a_new_file_with_a_kernel_joins_the_stamp(tmp_path, monkeypatch, text):
    copy = _package_copy(tmp_path)
    monkeypatch.setattr(accel, "_PACKAGE_DIR", str(copy))
    before = accel.kernel_sources_stamp()
    (copy / "control" / "extra_kernels.py").write_text(text)
    monkeypatch.setattr(accel, "_scanned", {})  # a new process: a file outside the stamp is not watched during a session
    assert "control/extra_kernels.py" in accel.kernel_sources()
    with_file = accel.kernel_sources_stamp()
    assert with_file != before
    (copy / "control" / "extra_kernels.py").write_text(text.replace("x + 1.0", "x + 2.0"))  # a body edit: no def line moves
    assert accel.kernel_sources_stamp() != with_file


def test_files_without_kernels_stay_out_of_the_stamp(tmp_path, monkeypatch):
    """Only kernels and what they import: an edit of the command line or a new plain module recompiles nothing."""
    copy = _package_copy(tmp_path)
    monkeypatch.setattr(accel, "_PACKAGE_DIR", str(copy))
    before = accel.kernel_sources_stamp()
    assert "cli.py" not in accel.kernel_sources()
    with open(copy / "cli.py", "a") as f:
        f.write("\n# an edit\n")
    (copy / "control" / "plain.py").write_text("def plus(x):\n    return x + 1.0\n")
    monkeypatch.setattr(accel, "_scanned", {})  # a new process reads the whole package again
    assert accel.kernel_sources_stamp() == before


@pytest.mark.parametrize(
    ("name", "old", "new"),
    [
        # the inlined solver of every model's control step
        ("riccati/compiled.py", "def warm_solve(", "def warm_solve("),
        # ORCA's cone leg scaled by 1.01: a helper's body, no def line moves (numba keys _team on _team's own bytecode)
        ("control/orca_lp.py", "return True, unit_ww, _scale(leg - ww_length, unit_ww)", "return True, unit_ww, _scale(1.01 * (leg - ww_length), unit_ww)"),
        # a constant the compiled solver reads from another file (numba freezes globals into the code)
        ("riccati/core.py", "SHRINK = 0.9", "SHRINK = 0.8"),
    ],
    ids=["inlined solver", "orca cone leg", "imported constant"],
)
def test_the_stamp_follows_an_edit_of_a_kernel_source(tmp_path, monkeypatch, name, old, new):
    copy = _package_copy(tmp_path)
    monkeypatch.setattr(accel, "_PACKAGE_DIR", str(copy))
    before = accel.kernel_sources_stamp()
    assert before == accel.kernel_sources_stamp()
    text = (copy / name).read_text()
    assert text.count(old) == 1
    edited = text.replace(old, new) + ("\n# an edit\n" if old == new else "")
    assert _defs(edited) == _defs(text)
    (copy / name).write_text(edited)
    assert name in accel.kernel_sources()
    assert accel.kernel_sources_stamp() != before


_NEIGHBOURS = """
import json
import numpy as np
from sdreapf.control import orca_lp
points = np.random.default_rng(0).uniform(-2.0, 2.0, (12, 3))
compiled, reference = orca_lp.neighbor_table(points, 1.5, 4), orca_lp.neighbor_table(points, 1.5, 4, compiled=False)
print(json.dumps([int(compiled.min()), int(reference.min())]))
"""


def test_an_edit_of_orca_lp_is_compiled_not_loaded_stale(tmp_path):
    """The compiled ORCA neighbour table after an edit numba's own key cannot see (a constant; same bytecode, same lines).

    Two processes share a numba cache: the first compiles ``_knn`` (pads -1), the second runs
    the edited source (pads -2) and must compile it again rather than load the first one's code.
    """
    copy = _package_copy(tmp_path)
    env = {**os.environ, "PYTHONPATH": str(copy.parent), "NUMBA_CACHE_DIR": str(tmp_path / "cache"), "SDREAPF_AOT": "0"}

    def pads() -> list[int]:
        done = subprocess.run([sys.executable, "-c", _NEIGHBOURS], capture_output=True, text=True, timeout=600, check=False, env=env, cwd=tmp_path)
        assert done.returncode == 0, done.stderr[-2000:]
        return list(json.loads(done.stdout.strip().splitlines()[-1]))

    assert pads() == [-1, -1]
    source = copy / "control" / "orca_lp.py"
    text = source.read_text()
    assert text.count("            out[i, slot] = -1\n") == 1
    edited = text.replace("            out[i, slot] = -1\n", "            out[i, slot] = -2\n")
    knn = [next(c for c in compile(t, "orca_lp.py", "exec").co_consts if getattr(c, "co_name", "") == "_knn") for t in (text, edited)]
    assert knn[0].co_code == knn[1].co_code  # numba's own index key (the bytecode) does not change
    source.write_text(edited)
    assert pads() == [-2, -2]


def test_a_model_kernel_is_stamped_with_every_kernel_source():
    from sdreapf.control.compiled_step import sdre_step_of
    from sdreapf.models import hexarotor_kernels

    for kernel in (sdre_step_of(hexarotor_kernels.HOVER).kernel, hexarotor_kernels.HOVER.rk4, hexarotor_kernels.hover_sdc):
        locator = accel.dispatcher(kernel)._cache._impl.locator
        assert locator.get_source_stamp() == accel.kernel_sources_stamp()


def test_each_generated_kernel_has_cache_files_of_its_own():
    """The models' RK4 periods share one template (same file, same bytecode): only their names keep their cache files apart."""
    from sdreapf.control.compiled_step import sdre_step_of
    from sdreapf.models import hexarotor_kernels, planar_arm_kernels

    kinds = (hexarotor_kernels.HOVER, planar_arm_kernels.ARM)
    for made in ([k.rk4 for k in kinds], [sdre_step_of(k).kernel for k in kinds]):
        functions = [accel.python_function(k) for k in made]
        assert functions[0].__code__ is functions[1].__code__
        names = {accel.dispatcher(k)._cache._impl._filename_base for k in made}
        assert len(names) == 2, names
        assert all(k.options["cache"] for k in made if isinstance(k, accel._LazyKernel))


def test_a_kernel_generated_over_a_function_outside_the_package_is_not_cached(tmp_path, monkeypatch):
    """The package's stamp does not cover a user's file: a compiled copy linking a user's kernel is compiled afresh, never loaded stale."""
    from sdreapf import rk4

    (tmp_path / "user_dynamics.py").write_text("from sdreapf.accel import njit\n\n\n@njit\ndef f(x, u, p):\n    return -p[0] * x + u\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    user = importlib.import_module("user_dynamics")
    period = rk4.compiled_rk4(user.f, 2, "user_dynamics", "user_rk4")
    dispatcher = accel.dispatcher(period)
    assert type(dispatcher._cache).__name__ == "NullCache"  # not cached
    from sdreapf.models import hexarotor_kernels

    assert type(accel.dispatcher(hexarotor_kernels.HOVER.rk4)._cache).__name__ != "NullCache"  # over the package's own f: cached
    x, u, p = np.array([1.0, -2.0]), np.array([0.5, 0.0]), np.array([2.0])
    reference = rk4.rk4_period(lambda x_, u_: user.f(x_, u_, p), x, u, 0.01, 3)
    assert np.array_equal(period(x, u, 0.01, 3, p), reference)
    with pytest.raises(ValueError, match="no global named"):
        accel.njit_specialized(rk4._period, "user_dynamics", "nothing", _no_such_name=user.f)


_LOCATORS = """
import json
import numba
import numpy as np
from numba.core import caching

@numba.njit(cache=True)
def before_ours(x):
    return x + 1

from sdreapf import accel
from sdreapf.riccati import compiled

kernel = accel.dispatcher(compiled._fro)  # binds every kernel: the package's locators are now first in numba's list
assert caching.CacheImpl._locator_classes[0].__name__.startswith("sdreapf")

@numba.njit(cache=True)
def after_ours(x):
    return x + 1

user = after_ours._cache._impl.locator
print(json.dumps({
    "numba_picks": type(before_ours._cache._impl.locator).__name__,
    "user": type(user).__name__,
    "user_class_is_numbas": type(user).__module__ == caching.__name__,
    "user_stamp_is_numbas": user.get_source_stamp() == before_ours._cache._impl.locator.get_source_stamp(),
    "package": type(kernel._cache._impl.locator).__name__,
    "package_stamp": kernel._cache._impl.locator.get_source_stamp() == accel.kernel_sources_stamp(),
    "result": after_ours(1),
}))
"""


@pytest.mark.parametrize("cache_dir", [None, "numba-cache"], ids=["numba's default folder", "NUMBA_CACHE_DIR set"])
def test_functions_outside_the_package_keep_numbas_own_cache_key(tmp_path, cache_dir):
    """Whichever locator numba picks for the environment: a user's function gets that one, the package's kernels ours."""
    (tmp_path / "user_kernels.py").write_text(_LOCATORS)
    env = {k: v for k, v in os.environ.items() if k != "NUMBA_CACHE_DIR"}
    if cache_dir is not None:
        env["NUMBA_CACHE_DIR"] = str(tmp_path / cache_dir)
    done = subprocess.run([sys.executable, "user_kernels.py"], capture_output=True, text=True, timeout=600, check=False, env=env, cwd=tmp_path)
    assert done.returncode == 0, done.stderr[-2000:]
    out = json.loads(done.stdout.strip().splitlines()[-1])
    picks = "UserProvidedCacheLocator" if cache_dir is not None else "InTreeCacheLocator"
    assert out == {
        "numba_picks": picks,
        "user": picks,
        "user_class_is_numbas": True,
        "user_stamp_is_numbas": True,
        "package": f"sdreapf{picks}",
        "package_stamp": True,
        "result": 2,
    }


def test_numba_is_imported_when_a_kernel_is_first_needed():
    code = textwrap.dedent(
        """
        import sys
        import numpy as np
        from sdreapf.riccati import compiled
        before = "numba" in sys.modules
        kernel = compiled._fro  # the package's stand-in until a kernel is needed
        value = kernel(np.ones((2, 2)))  # compiles (or loads) it: every kernel now has its dispatcher
        print(before, type(kernel).__name__, value, "numba" in sys.modules, type(compiled._fro).__name__)
        """
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout.split()
    assert out == ["False", "_LazyKernel", "2.0", "True", "CPUDispatcher"]
