"""One look for every figure: rc settings, agent colours, line widths, legends below the axes, agent keys.

The backend is not chosen here: the CLI picks a non-interactive one, a library user keeps theirs.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import TYPE_CHECKING, Any

import matplotlib.pyplot as plt
import numpy as np
from matplotlib.artist import Artist
from matplotlib.figure import Figure
from matplotlib.lines import Line2D

if TYPE_CHECKING:
    from matplotlib.typing import RcKeyType

STYLE: dict[RcKeyType, Any] = {
    "figure.dpi": 110,
    "savefig.dpi": 200,
    "font.size": 9,
    "axes.grid": True,
    "grid.alpha": 0.3,
    "axes.spines.top": False,
    "axes.spines.right": False,
    "legend.fontsize": 8,
    "legend.frameon": False,
}
COLORS = plt.rcParams["axes.prop_cycle"].by_key()["color"]

#: Legends list at most this many agents; beyond it a colour bar names them.
MAX_LEGEND_AGENTS = 24


def agent_colors(n: int) -> list[tuple[float, float, float, float] | str]:
    """One colour per agent: the default cycle up to 10, ``tab20`` up to 20, ``turbo`` beyond."""
    if n <= 10:
        return list(COLORS[:n])
    if n <= 20:
        return [plt.get_cmap("tab20")(i) for i in range(n)]
    return [plt.get_cmap("turbo")(v) for v in np.linspace(0.05, 0.95, n)]


def line_width(n: int) -> float:
    """Thinner lines for larger teams, so 16 curves stay readable."""
    return 1.5 if n <= 4 else (1.0 if n <= 10 else 0.7)


def legend_below(fig: Figure, handles: Sequence[Artist], labels: Sequence[str], *, ncols: int | None = None) -> float:
    """Put one legend under the axes (never on the data); return the figure fraction it takes.

    The number of columns is reduced until the legend fits the figure's width. Lay the axes out
    above it, e.g. ``fig.tight_layout(rect=(0, frac, 1, 1))``.
    """
    if not labels:
        return 0.0
    cols = max(1, min(ncols or 4, len(labels)))
    renderer = fig.canvas.get_renderer()  # type: ignore[attr-defined]
    width = fig.bbox.width
    while True:
        legend = fig.legend(list(handles), list(labels), loc="lower center", ncols=cols, bbox_to_anchor=(0.5, 0.0), handlelength=1.8, columnspacing=1.2)
        box = legend.get_window_extent(renderer)
        if box.width <= 0.98 * width or cols == 1:
            break
        legend.remove()
        cols -= 1
    return float(min(0.5, box.height / fig.bbox.height + 0.01))


def _name_ticks(bar: Any, agents: Sequence[str]) -> None:
    """Label about six of a colour bar's agents by name, at their colours (the first and the last among them)."""
    ticks = np.unique(np.linspace(0, len(agents) - 1, min(len(agents), 6)).round().astype(int))
    bar.set_ticks(list(ticks), labels=[agents[i] for i in ticks])
    bar.minorticks_off()


def agent_key(fig: Figure, axes: Sequence[Any], agents: Sequence[str], colors: Sequence[Any], lw: float, extra: Sequence[tuple[Any, str]] = ()) -> float:
    """Name the agents by colour under the axes (and ``extra`` (handle, label) entries); return the figure fraction taken.

    Up to :data:`MAX_LEGEND_AGENTS` agents: one legend (:func:`legend_below`). More: a colour bar
    in scenario order, beside ``axes`` (one subplot, or a column of subplots laid out again in a
    grid with the bar, so that ``tight_layout`` still applies) or, when
    ``axes`` is empty (figures laid out by hand), horizontal under everything, above the legend
    of the ``extra`` entries.
    """
    if len(agents) <= MAX_LEGEND_AGENTS:
        handles = [Line2D([], [], color=c, lw=max(lw, 1.2)) for c in colors] + [h for h, _ in extra]
        labels = list(agents) + [lab for _, lab in extra]
        return legend_below(fig, handles, labels, ncols=len(labels) if len(labels) <= 6 else 8)
    from matplotlib.cm import ScalarMappable
    from matplotlib.colors import BoundaryNorm, ListedColormap
    from matplotlib.gridspec import GridSpec

    frac = legend_below(fig, [h for h, _ in extra], [lab for _, lab in extra]) if extra else 0.0
    mappable = ScalarMappable(BoundaryNorm(np.arange(len(agents) + 1) - 0.5, len(agents)), ListedColormap(list(colors)))
    if axes:
        # the bar's axes come from a grid, as the plots' do, so that tight_layout lays both out
        if len(axes) == 1:
            bar = fig.colorbar(mappable, ax=axes[0], use_gridspec=True, pad=0.02, fraction=0.03)
        else:  # a column of plots: a grid of two columns, the plots in the first, the bar along the second
            grid = GridSpec(len(axes), 2, figure=fig, width_ratios=(1.0, 0.03))
            for row, ax in enumerate(axes):
                ax.set_subplotspec(grid[row, 0])
            bar = fig.colorbar(mappable, cax=fig.add_subplot(grid[:, 1]))
        bar.set_label("agent (scenario order)")
        _name_ticks(bar, agents)
        return frac
    renderer = fig.canvas.get_renderer()  # type: ignore[attr-defined]
    bar_h = 10.0 / fig.bbox.height  # 10 px high, ticks and the label under it
    cax = fig.add_axes((0.3, frac + 0.01, 0.4, bar_h))
    bar = fig.colorbar(mappable, cax=cax, orientation="horizontal")
    bar.set_label("agent (scenario order)", fontsize=8)
    _name_ticks(bar, agents)
    cax.tick_params(labelsize=7)
    below = cax.get_tightbbox(renderer)
    shift = max(0.0, frac + 0.01 - below.y0 / fig.bbox.height) if below is not None else 0.0
    cax.set_position((0.3, frac + 0.01 + shift, 0.4, bar_h))
    return float(min(0.5, frac + 0.02 + shift + bar_h))
