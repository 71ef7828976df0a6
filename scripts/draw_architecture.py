r"""Draw docs/figures/architecture.png: the package's layers (left) and the contract between them (right).

Run:  python scripts/draw_architecture.py [--out docs/figures/architecture.png]

Matplotlib only. Each layer imports only the layers below it (tests/test_walkthroughs.py checks
the imports); each contract box names its module, its math and its shapes, and a line joins it to
the layer that defines it.
"""

from __future__ import annotations

import argparse
from dataclasses import dataclass
from pathlib import Path

from matplotlib.axes import Axes
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.patches import FancyArrowPatch, FancyBboxPatch

ROOT = Path(__file__).resolve().parents[1]
OUT = ROOT / "docs" / "figures" / "architecture.png"


@dataclass(frozen=True)
class Box:
    """A titled box: ``title`` in bold, then ``lines``."""

    title: str
    lines: tuple[str, ...]
    colour: str


LAYERS = (
    Box("numerics", ("riccati/: checked CARE solvers (SciPy, fast path)", "accel.py, rk4.py (compiled kernels), errors.py"), "#e8e8e8"),
    Box("models", ("Plant, SDCModel, RobotKind, geometry", "hexarotor, planar arm; registry: build_kind"), "#dbe9f6"),
    Box("avoidance", ("q(d), Q(x) = Q0 + L q(d) diag(w)", "Scene, SceneBuilder, responsibility rules"), "#dff0d8"),
    Box("control", ("Controller, Policy, RunContext, Method registry", "sdre, lqr, apf-force, cbf-qp, orca; limits"), "#fcf0d4"),
    Box("sim", ("Agent, World, SimulationConfig", "TeamLoop: measure, control, record, advance"), "#f6dede"),
    Box("config", ("TOML schema, --set, generators", "build: one registry lookup per robot"), "#e9e0f3"),
    Box("results, experiments", ("results/: folder, summary.json, metrics", "experiments/: sweeps, studies, bench"), "#e0f0f0"),
    Box("viz, cli", ("viz/: figures, 3-D page, video", "cli/: sdreapf run, sweep, study, view, ..."), "#f0f0e0"),
)
"""Bottom to top."""

CONTRACT = (
    (
        1,
        Box(
            "RobotKind  (models/kind.py)",
            (
                r"plant $\dot x = f(x, u)$;  design $f(x, u_{ff} + u) = A(x)\,x + B(x)\,u$",
                r"points $p = h(x)$ (dim,):  $\ddot p = a_0(x) + B_p(x)\,u$,  $B_p$ (dim, m)",
                r"geometry, layout, actuation $u = M a$ with limits, drawing",
                "yours: examples/point_mass_3d.py",
            ),
            "#dbe9f6",
        ),
    ),
    (
        2,
        Box(
            "Scene  (avoidance/scene.py)",
            (
                "points, velocities (N, dim);  centre, surface, avoidance (N, N)",
                r"yields $Y_{ij}$ (N, N): i yields to j;  nearest (N,): min of $d_{ij}$ over those j",
                "obstacle distances (N, n_obs): read-only, once per sample",
            ),
            "#dff0d8",
        ),
    ),
    (
        3,
        Box(
            "Policy, Controller, RunContext  (control/group.py, base.py)",
            (
                "policy.reset(RunContext(dt, t_final, names, kinds, goals), rows)",
                "policy.step(scene, states, channels, outputs): u (m,), u_ff (m,)",
                "PerRobot(controller, range_m) or a group policy (cbf-qp, orca)",
            ),
            "#fcf0d4",
        ),
    ),
    (
        3,
        Box(
            "Method registry  (control/registry.py)",
            (
                "Method(name, factory, section, params, group, point_dynamics, ...)",
                "factory(RobotPlan..., params, MethodContext) -> (Controller, Policy)...",
                'yours: controller.kind = "emergency_braking:method"',
            ),
            "#fcf0d4",
        ),
    ),
    (
        4,
        Box(
            "Agent, simulate  (sim/config.py, simulate.py)",
            (
                "Agent(name, plant, controller, x0, kind=RobotKind, policy=Policy)",
                "simulate(agents, config, world) -> SimulationResult",
            ),
            "#f6dede",
        ),
    ),
)
"""(layer index, box), bottom to top."""

WIDTH, HEIGHT = 16.0, 10.0
LEFT_X, LEFT_W = 0.7, 6.3
RIGHT_X, RIGHT_W = 8.0, 7.8
BOTTOM, TOP = 0.3, 9.35
GAP = 0.16


def _box(ax: Axes, x: float, y: float, w: float, h: float, box: Box, title_size: float, line_size: float) -> None:
    ax.add_patch(FancyBboxPatch((x, y), w, h, boxstyle="round,pad=0.02,rounding_size=0.12", facecolor=box.colour, edgecolor="#555555", linewidth=1.0))
    rows = 1 + len(box.lines)
    step = h / (rows + 0.6)
    ax.text(x + 0.18, y + h - 0.8 * step, box.title, fontsize=title_size, fontweight="bold", va="center", ha="left")
    for k, line in enumerate(box.lines):
        yours = line.startswith("yours:")
        ax.text(
            x + 0.3,
            y + h - (1.8 + k) * step,
            line,
            fontsize=line_size,
            va="center",
            ha="left",
            color="#1a5fa0" if yours else "#222222",
            style="italic" if yours else "normal",
        )


def figure() -> Figure:
    """The architecture picture (not saved)."""
    fig = Figure(figsize=(WIDTH, HEIGHT), dpi=110)
    FigureCanvasAgg(fig)  # no pyplot, no global backend: the figure draws and saves with Agg
    ax = fig.add_axes((0.0, 0.0, 1.0, 1.0))
    ax.set_xlim(0, WIDTH)
    ax.set_ylim(0, HEIGHT)
    ax.axis("off")
    ax.text(LEFT_X, TOP + 0.35, "Layers (each imports only the ones below)", fontsize=14, fontweight="bold", va="center")
    ax.text(RIGHT_X, TOP + 0.35, "The contract between them", fontsize=14, fontweight="bold", va="center")

    layer_h = (TOP - BOTTOM - GAP * (len(LAYERS) - 1)) / len(LAYERS)
    centres = []
    for k, layer in enumerate(LAYERS):
        y = BOTTOM + k * (layer_h + GAP)
        _box(ax, LEFT_X, y, LEFT_W, layer_h, layer, 12.5, 10.5)
        centres.append(y + layer_h / 2)
    ax.add_patch(FancyArrowPatch((0.32, TOP - 0.1), (0.32, BOTTOM + 0.1), arrowstyle="-|>", mutation_scale=18, color="#555555", linewidth=1.6))
    ax.text(0.16, (TOP + BOTTOM) / 2, "imports", rotation=90, fontsize=11, va="center", ha="center", color="#555555")

    box_h = (TOP - BOTTOM - GAP * 2 * (len(CONTRACT) - 1)) / len(CONTRACT)
    for k, (defined_in, contract) in enumerate(CONTRACT):
        y = BOTTOM + k * (box_h + 2 * GAP)
        _box(ax, RIGHT_X, y, RIGHT_W, box_h, contract, 12, 10.5)
        ax.annotate(
            "",
            xy=(LEFT_X + LEFT_W + 0.05, centres[defined_in]),
            xytext=(RIGHT_X - 0.05, y + box_h / 2),
            arrowprops={"arrowstyle": "-", "color": "#777777", "linewidth": 1.2},
        )
    return fig


def main() -> None:
    """Draw and save the picture."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=OUT)
    args = parser.parse_args()
    args.out.parent.mkdir(parents=True, exist_ok=True)
    figure().savefig(args.out)
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
