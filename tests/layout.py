"""Layout checks for figures and video frames that do not depend on font rendering details.

Every text a figure actually draws is recorded with its window extent at the moment it is drawn
(so 3-D texts are measured at their projected position and tick labels outside the view are not
counted); the checks compare those boxes with the canvas and with each other.
"""

from __future__ import annotations

from collections.abc import Iterator
from contextlib import contextmanager
from typing import Any

import numpy as np
from matplotlib.backends.backend_agg import RendererAgg
from matplotlib.figure import Figure
from matplotlib.text import Text
from matplotlib.transforms import Bbox
from mpl_toolkits.mplot3d import Axes3D, proj3d


@contextmanager
def _recording(boxes: list[tuple[str, Any, Bbox]]) -> Iterator[None]:
    """Record each text artist's extent while it draws (multi-line texts reach the renderer line by line, without the artist)."""
    original_draw, original_text = Text.draw, RendererAgg.draw_text
    drawing: list[Text] = []

    def draw(self: Text, renderer: Any) -> None:
        drawing.append(self)
        try:
            original_draw(self, renderer)
        finally:
            drawing.pop()

    def draw_text(self: RendererAgg, gc: Any, x: float, y: float, s: str, prop: Any, angle: float, ismath: Any = False, mtext: Any = None) -> None:
        artist = mtext if mtext is not None else (drawing[-1] if drawing else None)
        if artist is not None and artist.get_text().strip() and not (boxes and boxes[-1][1] is artist):
            boxes.append((artist.get_text(), artist, artist.get_window_extent(self)))
        original_text(self, gc, x, y, s, prop, angle, ismath, mtext)

    Text.draw, RendererAgg.draw_text = draw, draw_text  # type: ignore[method-assign]
    try:
        yield
    finally:
        Text.draw, RendererAgg.draw_text = original_draw, original_text  # type: ignore[method-assign]


def drawn_texts(fig: Figure) -> list[tuple[str, Any, Bbox]]:
    """Draw the figure; (text, artist, window extent in pixels) of every non-blank text drawn, once per text."""
    boxes: list[tuple[str, Any, Bbox]] = []
    with _recording(boxes):
        fig.canvas.draw()
    return boxes


def texts_outside(fig: Figure, drawn: list[tuple[str, Any, Bbox]] | None = None, tol: float = 0.5) -> list[str]:
    """The drawn texts (``drawn``, else drawn now) that reach past the canvas, each as ``text: bounds``; empty when none is clipped."""
    W, H = fig.bbox.width, fig.bbox.height
    return [
        f"{s!r}: {b.bounds}" for s, _, b in (drawn if drawn is not None else drawn_texts(fig)) if b.x0 < -tol or b.y0 < -tol or b.x1 > W + tol or b.y1 > H + tol
    ]


def box_corners_px(ax: Axes3D) -> np.ndarray:
    """(8, 2) pixel positions of the corners of a 3-D axes' box as last drawn."""
    (x0, x1), (y0, y1), (z0, z1) = ax.get_xlim(), ax.get_ylim(), ax.get_zlim()
    c = np.array([[x, y, z] for x in (x0, x1) for y in (y0, y1) for z in (z0, z1)])
    px, py, _ = proj3d.proj_transform(c[:, 0], c[:, 1], c[:, 2], ax.M)
    return np.asarray(ax.transData.transform(np.column_stack([px, py])))


def inside(points: np.ndarray, box: Bbox, tol: float = 0.5) -> bool:
    """Whether every (x, y) pixel point lies in the box."""
    return bool(
        np.all(points[:, 0] >= box.x0 - tol)
        and np.all(points[:, 0] <= box.x1 + tol)
        and np.all(points[:, 1] >= box.y0 - tol)
        and np.all(points[:, 1] <= box.y1 + tol)
    )
