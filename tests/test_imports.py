"""Lazy imports: the package root and the command line load the heavy parts only when a command needs them."""

import json
import subprocess
import sys

import pytest

HEAVY = ("matplotlib", "numba", "scipy", "scipy.linalg", "pydantic", "rich", "sdreapf.config.schema", "sdreapf.riccati")


def _loaded_after(code: str) -> list[str]:
    probe = f"import json, sys\n{code}\nprint(json.dumps([m for m in {HEAVY!r} if m in sys.modules]))"
    out = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True, check=True, timeout=120)
    return json.loads(out.stdout.strip().splitlines()[-1])


@pytest.mark.parametrize(
    "code",
    [
        "import sdreapf",
        "import sdreapf.cli.commands",
        "import sdreapf.cli.commands\ntry:\n    sdreapf.cli.commands.main(['list'])\nexcept SystemExit:\n    pass",
        "import sdreapf.cli.commands\ntry:\n    sdreapf.cli.commands.main(['--help'])\nexcept SystemExit:\n    pass",
    ],
    ids=["package", "cli", "list", "help"],
)
def test_light_entry_points_load_no_heavy_module(code):
    assert _loaded_after(code) == []


def test_every_public_name_resolves_on_first_use():
    import sdreapf

    for name in sdreapf.__all__:
        assert getattr(sdreapf, name) is not None
    assert sdreapf.simulate.__module__ == "sdreapf.sim.simulate"
    with pytest.raises(AttributeError, match="no attribute 'nope'"):
        _ = sdreapf.nope


def test_the_list_command_still_lists_the_scenarios(capsys):
    from sdreapf import cli
    from sdreapf.config.loading import builtin_scenarios

    with pytest.raises(SystemExit) as done:
        cli.main(["list"])
    assert done.value.code == 0
    out = capsys.readouterr().out
    for name in builtin_scenarios():
        assert name in out
