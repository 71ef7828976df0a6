"""The on-disk cache of the compiled kernels is keyed on every kernel source, not on the caller's file alone."""

import pathlib
import re
import shutil
import subprocess
import sys
import textwrap

import pytest

from sdreapf import accel

PACKAGE = pathlib.Path(accel.__file__).parent
pytestmark = pytest.mark.skipif(not accel.AVAILABLE, reason="needs the compiled kernels (pip install sdreapf[fast])")


def test_every_file_with_compiled_kernels_is_in_the_stamp():
    users = {
        str(path.relative_to(PACKAGE))
        for path in PACKAGE.rglob("*.py")
        if re.search(r"^@njit|from \.+accel import .*njit", path.read_text(), flags=re.MULTILINE)
    }
    assert users <= set(accel.KERNEL_SOURCES) | {"accel.py"}, users - set(accel.KERNEL_SOURCES)
    assert "riccati/compiled.py" in users and "avoidance/scene.py" in users


def test_a_model_kernel_is_stamped_with_every_kernel_source():
    from sdreapf.models import hexarotor_kernels

    locator = hexarotor_kernels.sdre_step._cache._impl.locator
    assert locator.get_source_stamp() == accel.kernel_sources_stamp()


def test_the_stamp_follows_an_edit_of_the_inlined_solver(tmp_path, monkeypatch):
    copy = tmp_path / "sdreapf"
    for name in accel.KERNEL_SOURCES:
        (copy / name).parent.mkdir(parents=True, exist_ok=True)
        shutil.copy(PACKAGE / name, copy / name)
    monkeypatch.setattr(accel, "_PACKAGE_DIR", str(copy))
    before = accel.kernel_sources_stamp()
    assert before == accel.kernel_sources_stamp()
    with open(copy / "riccati" / "compiled.py", "a") as f:
        f.write("\n# an edit\n")
    assert accel.kernel_sources_stamp() != before


def test_functions_outside_the_package_keep_numbas_own_cache_key(tmp_path):
    script = tmp_path / "user_kernel.py"
    script.write_text(
        textwrap.dedent(
            """
            import numba
            import sdreapf.accel

            @numba.njit(cache=True)
            def plus_one(x):
                return x + 1

            print(type(plus_one._cache._impl.locator).__name__, plus_one(1))
            """
        )
    )
    out = subprocess.run([sys.executable, str(script)], capture_output=True, text=True, check=True, cwd=tmp_path).stdout.split()
    assert out == ["InTreeCacheLocator", "2"]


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
