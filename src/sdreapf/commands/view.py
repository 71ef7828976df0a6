"""``sdreapf animate`` (and, to come, ``sdreapf view``): moving pictures of a results folder."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from ..errors import SdreapfError
from .common import fail, out_console, require_results_folder


def register(app: typer.Typer) -> None:
    """Add this module's commands to ``app``."""
    app.command()(animate)


def animate(
    folder: Annotated[Path, typer.Argument(help="A results folder of a planar-arm run.")],
    out: Annotated[Path | None, typer.Option("--out", "-o", help="Output .gif, or .mp4 with the 'video' extra (default FOLDER/arms.gif).")] = None,
    fps: Annotated[int, typer.Option("--fps", help="Frames per second.")] = 25,
    duration: Annotated[float | None, typer.Option("--duration", help="Length of the clip in seconds (default: real time).")] = None,
) -> None:
    """Animate the arms of a results folder (GIF via Pillow; MP4 via the optional imageio-ffmpeg)."""
    from ..experiments.results import load_results
    from ..viz.arm import animate as write_animation

    require_results_folder(folder)
    if duration is not None and not duration > 0:
        raise fail(f"--duration = {duration}: must be > 0")
    try:
        path = write_animation(load_results(folder), out if out is not None else folder / "arms.gif", fps=fps, duration_s=duration)
    except SdreapfError as err:
        raise fail(str(err)) from None
    except (OSError, ValueError, KeyError) as err:
        raise fail(f"cannot animate {folder}: {err}") from None
    out_console.print(str(path), markup=False)
