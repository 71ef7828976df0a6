"""Build hook: the ahead-of-time compiled kernels (``sdreapf.aot_build``); everything else is in pyproject.toml.

The extension is optional: without a C compiler, or with ``SDREAPF_AOT=0`` in the environment,
the package installs without it and numba compiles the kernels on their first use instead.
"""

import os
import sys

from setuptools import setup


def _aot_extensions() -> list:
    if os.environ.get("SDREAPF_AOT", "1") == "0":
        return []
    sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), "src"))
    try:
        from sdreapf import aot_build

        return [aot_build.extension()]
    except Exception as exc:  # noqa: BLE001 - any failure here only costs the first run a compile
        print(f"sdreapf: building without ahead-of-time kernels ({type(exc).__name__}: {exc})", file=sys.stderr)
        return []
    finally:
        sys.path.pop(0)


# Package data is what pyproject.toml lists ([tool.setuptools.package-data]), not what the manifest holds:
# the manifest also lists the extension's sources, numba's C helpers given by absolute paths, which
# setuptools refuses there ("setup script specifies an absolute path"): pip install, -e or not, failed (setuptools 84).
setup(ext_modules=_aot_extensions(), include_package_data=False)
