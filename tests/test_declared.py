"""Knowledge is declared, not found out: no isinstance on a concrete model class, no capability probes, no model names.

The scan reads the package's source with :mod:`ast` (docstrings and comments do not count):

* **isinstance on a concrete model or controller class**: an ``isinstance`` whose class argument
  names a class defined in ``sdreapf/models/`` that is ``@final`` or a subclass of a model base,
  or a class of ``sdreapf/control/`` that declares its method ``kind``, outside the module that
  defines it;
* **capability probes**: ``hasattr(...)`` anywhere, and ``getattr`` with a default (three
  arguments), except in the places listed in :data:`PROBES_ALLOWED` with their reason;
* **model-name comparisons**: a string constant equal to a built-in model's name
  (:data:`sdreapf.models.registry.BUILTIN_MODELS`), outside that model's own module.

``python tests/test_declared.py [SRC]`` prints the three counts for any checkout (``SRC``: its
``src/sdreapf`` folder), e.g. to compare with an earlier commit.
"""

from __future__ import annotations

import ast
import sys
from collections.abc import Iterator
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGE = ROOT / "src" / "sdreapf"

PROBES_ALLOWED = {
    ("accel.py", "py_func"): "numba's dispatcher: the pure function behind a compiled one (a dependency's object, not a model)",
    ("accel.py", "<expr>"): "the ahead-of-time module's exported kernel by its generated name, the JIT one otherwise",
    ("cli/commands.py", "exit_code"): "click's usage errors carry their exit code (a dependency's exception)",
    ("models/kind.py", "input_units"): "the adapter: a user's plain Plant may declare its input units (models/kind.py is where that is read)",
}
"""(file relative to the package, attribute) -> why a getattr with a default is right there."""

MODEL_BASES = {"ModelCapabilities", "RobotKind", "Plant", "SDCModel"}


def _trees(src: Path) -> Iterator[tuple[str, ast.Module]]:
    for path in sorted(src.rglob("*.py")):
        yield path.relative_to(src).as_posix(), ast.parse(path.read_text(), filename=str(path))


def _docstring_nodes(tree: ast.Module) -> set[int]:
    ids = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Module | ast.ClassDef | ast.FunctionDef | ast.AsyncFunctionDef):
            body = node.body
            if body and isinstance(body[0], ast.Expr) and isinstance(body[0].value, ast.Constant) and isinstance(body[0].value.value, str):
                ids.add(id(body[0].value))
        if isinstance(node, ast.Expr) and isinstance(node.value, ast.Constant) and isinstance(node.value.value, str):
            ids.add(id(node.value))  # attribute docstrings
    return ids


def concrete_model_classes(src: Path) -> dict[str, str]:
    """Class name -> defining module: the classes of models/ that are final or derive from a model base, and control/'s method classes."""
    found = {}
    for name, tree in _trees(src):
        if name.startswith("control/"):
            for node in ast.walk(tree):
                if isinstance(node, ast.ClassDef) and any(
                    isinstance(s, ast.Assign) and any(isinstance(t, ast.Name) and t.id == "kind" for t in s.targets) and isinstance(s.value, ast.Constant)
                    for s in node.body
                ):
                    found[node.name] = name
        if not name.startswith("models/"):
            continue
        for node in ast.walk(tree):
            if isinstance(node, ast.ClassDef):
                final = any((isinstance(d, ast.Name) and d.id == "final") for d in node.decorator_list)
                based = any(
                    (isinstance(b, ast.Name) and b.id in MODEL_BASES) or (isinstance(b, ast.Name) and b.id.startswith("_Hexarotor")) for b in node.bases
                )
                if (final or based) and node.name not in MODEL_BASES:
                    found[node.name] = name
    return found


def model_names(src: Path) -> dict[str, str]:
    """Built-in model name -> the module that declares it (``NAME = "..."`` in models/)."""
    names = {}
    for name, tree in _trees(src):
        if not name.startswith("models/"):
            continue
        for node in tree.body:
            if isinstance(node, ast.Assign) and any(isinstance(t, ast.Name) and t.id == "NAME" for t in node.targets):
                if isinstance(node.value, ast.Constant) and isinstance(node.value.value, str):
                    names[node.value.value] = name
    return names or {"hexarotor": "models/hexarotor.py", "planar-arm": "models/planar_arm.py"}  # before the kinds declared them


def scan(src: Path = PACKAGE) -> dict[str, list[str]]:
    """The three lists of findings, each entry ``file:line what``."""
    classes = concrete_model_classes(src)
    names = model_names(src)
    out: dict[str, list[str]] = {"isinstance": [], "probes": [], "model names": []}
    for file, tree in _trees(src):
        docstrings = _docstring_nodes(tree)
        for node in ast.walk(tree):
            if isinstance(node, ast.Call) and isinstance(node.func, ast.Name):
                if node.func.id == "isinstance" and len(node.args) == 2:
                    used = {n.id for n in ast.walk(node.args[1]) if isinstance(n, ast.Name)} | {
                        n.attr for n in ast.walk(node.args[1]) if isinstance(n, ast.Attribute)
                    }
                    for cls in sorted(used & set(classes)):
                        if classes[cls] != file:
                            out["isinstance"].append(f"{file}:{node.lineno} isinstance on {cls}")
                if node.func.id == "hasattr":
                    out["probes"].append(f"{file}:{node.lineno} hasattr")
                if node.func.id == "getattr" and len(node.args) == 3:
                    attr = node.args[1].value if isinstance(node.args[1], ast.Constant) else "<expr>"
                    if (file, attr) not in PROBES_ALLOWED:
                        out["probes"].append(f"{file}:{node.lineno} getattr(..., {attr!r}, default)")
            if isinstance(node, ast.Constant) and isinstance(node.value, str) and id(node) not in docstrings:
                home = names.get(node.value)
                if home is not None and home != file:
                    out["model names"].append(f"{file}:{node.lineno} {node.value!r}")
    return out


@pytest.fixture(scope="module")
def package_findings() -> dict[str, list[str]]:
    """The package's scan, made once for the three rules (each full scan parses every file three times)."""
    return scan()


def test_no_isinstance_on_a_concrete_model_or_controller_class(package_findings):
    found = package_findings["isinstance"]
    assert not found, found


def test_no_capability_probes(package_findings):
    found = package_findings["probes"]
    assert not found, found


def test_no_model_name_compared_outside_its_module(package_findings):
    found = package_findings["model names"]
    assert not found, found


def test_the_scan_finds_what_it_looks_for(tmp_path):
    """Each rule fires on a file that breaks it (the scan is not vacuous)."""
    models = tmp_path / "models"
    models.mkdir()
    (models / "robot.py").write_text('from typing import final\nNAME = "robot"\n@final\nclass Robot:\n    pass\n')
    (tmp_path / "user.py").write_text(
        'from .models.robot import Robot\n\ndef f(m):\n    """Says "robot" in a docstring: fine."""\n'
        '    if isinstance(m, Robot) or hasattr(m, "x") or getattr(m, "y", None):\n        return m == "robot"\n'
    )
    found = scan(tmp_path)
    assert [len(found[k]) for k in ("isinstance", "probes", "model names")] == [1, 2, 1], found


if __name__ == "__main__":
    result = scan(Path(sys.argv[1]) if len(sys.argv) > 1 else PACKAGE)
    for key, entries in result.items():
        print(f"{key}: {len(entries)}")
        for entry in entries:
            print(f"  {entry}")
