"""What every ``sdreapf`` command shares: the consoles, the exit codes, the one-line failure."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Any

import typer

if TYPE_CHECKING:
    from rich.console import Console

    from ..results.files import LoadedRun


class LazyConsole:
    """A rich ``Console`` made on first use, so that ``sdreapf list`` and ``--help`` never import rich.

    Attributes are the console's (``print``, ``is_terminal``, ...); :attr:`console` is the console
    itself, for rich objects that take one (``Progress(console=...)``).
    """

    def __init__(self, **options: Any) -> None:
        self._options = options
        self._console: Console | None = None

    @property
    def console(self) -> Console:
        """The console (made now if it was not yet)."""
        if self._console is None:
            from rich.console import Console

            self._console = Console(**self._options)
        return self._console

    def __getattr__(self, name: str) -> Any:
        if name.startswith("_"):  # e.g. a copy made without __init__: no console to ask
            raise AttributeError(name)
        return getattr(self.console, name)


err_console = LazyConsole(stderr=True, highlight=False)
out_console = LazyConsole(highlight=False, soft_wrap=True)

EXIT_USAGE = 2
EXIT_FAILED_RUN = 1
EXIT_INTERRUPTED = 130

OVERWRITE_HELP = "Write into OUT even if it holds files of something else (only sdreapf's own result files are replaced)."
TOLERANCE_HELP = "Arrival tolerance of the collision point in m (default per model: hexarotor 0.05, planar-arm 0.02, others 0.05)."


def fail(message: str, code: int = EXIT_USAGE) -> typer.Exit:
    """Print ``error: message`` on stderr; return the exit (code 2, or ``code``) for the caller to raise."""
    err_console.print(f"error: {message}", markup=False, soft_wrap=True)
    return typer.Exit(code)


def load_run(folder: Path) -> LoadedRun:
    """Read the results folder ``folder``, or exit with code 2 and one line (not a results folder, a damaged or unreadable file)."""
    from ..errors import SdreapfError
    from ..results.files import load_results, require_results_folder

    try:
        require_results_folder(folder)
        return load_results(folder)
    except SdreapfError as err:
        raise fail(str(err)) from None
    except OSError as err:
        raise fail(f"cannot read {err.filename or folder}: {err.strerror or err}") from None
