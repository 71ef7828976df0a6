"""``sdreapf view`` and ``sdreapf animate``: an interactive page or a video of a results folder."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from ..errors import SdreapfError
from .common import fail, load_run, out_console


def register(app: typer.Typer) -> None:
    """Add this module's commands to ``app``."""
    app.command()(view)
    app.command()(animate)


def view(
    folder: Annotated[Path, typer.Argument(help="A results folder of a run, or a sweep or study folder (or any folder holding run folders).")],
    out: Annotated[
        Path | None, typer.Option("--out", "-o", help="Output HTML file (default FOLDER/view.html for a run, FOLDER/index.html for a sweep or study).")
    ] = None,
    max_frames: Annotated[int, typer.Option("--max-frames", min=2, help="Most frames the page carries (the run is thinned to them).")] = 800,
    pages: Annotated[
        bool, typer.Option("--pages/--no-pages", help="For a sweep or study: write each run's page too (when missing or older than the run).")
    ] = True,
) -> None:
    """Write an offline interactive 3-D page of a run (one HTML file, no network), or an index of a sweep or study."""
    from ..results.files import is_results_folder
    from ..viz.viewer import write_index, write_page

    if not folder.is_dir():
        raise fail(f"{folder} is not a folder")
    try:
        if not is_results_folder(folder):
            path = write_page(folder, out, max_frames=max_frames, run=load_run(folder))
        else:
            path = write_index(folder, out, pages=pages, max_frames=max_frames)
    except SdreapfError as err:
        raise fail(str(err)) from None
    except (OSError, ValueError, KeyError) as err:
        raise fail(f"cannot write the page of {folder}: {err}") from None
    out_console.print(str(path), markup=False)


def animate(
    folder: Annotated[Path, typer.Argument(help="A results folder of a run (hexarotor teams, planar arms, any model).")],
    out: Annotated[
        Path | None,
        typer.Option("--out", "-o", help="Output .gif, or .mp4 with the 'video' extra (default FOLDER/arms.gif for arms, FOLDER/run.gif otherwise)."),
    ] = None,
    fps: Annotated[int, typer.Option("--fps", help="Frames per second.")] = 25,
    duration: Annotated[
        float | None, typer.Option("--duration", help="Length of the clip in seconds (default: real time; arms always, other runs up to 20 s).")
    ] = None,
) -> None:
    """Animate a run (GIF via Pillow; MP4 via the optional imageio-ffmpeg): arms in their workspace, other robots in 3-D with a top view."""
    from ..viz.video import default_name, write_video

    if duration is not None and not duration > 0:
        raise fail(f"--duration = {duration}: must be > 0")
    run = load_run(folder)
    try:
        path = write_video(run, out if out is not None else folder / default_name(run), fps=fps, duration_s=duration)
    except SdreapfError as err:
        raise fail(str(err)) from None
    except (OSError, ValueError, KeyError) as err:
        raise fail(f"cannot animate {folder}: {err}") from None
    out_console.print(str(path), markup=False)
