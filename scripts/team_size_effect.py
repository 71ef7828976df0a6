"""How the cost per agent-step grows with team size alone, the physics held fixed.

A team of K independent copies of ``paper-uav`` (pair k 20 m from pair k+1 along y, each uav2
yielding as in the paper, nearest-neighbour terms: every pair flies exactly the paper's
trajectory) against ``paper-uav`` itself, whose runs are interleaved with the team run
(:class:`sdreapf.experiments.interleave.Interleaved`, the pauses left out of the team's wall time):

    python scripts/team_size_effect.py                 # 4 and 50 copies (8 and 100 robots), 2 rounds
    python scripts/team_size_effect.py --copies 50 --rounds 3

Same per-robot work, so a ratio above 1 is what the team's size costs by itself (caches, the
per-step loops over robots), separate from what a scenario's physics costs (``circle-swap``: robots
in contact, the APF weight changing at every step).
"""

from __future__ import annotations

import argparse
import tempfile
from pathlib import Path

import numpy as np

from sdreapf.config.loading import load_scenario
from sdreapf.config.scenario import build
from sdreapf.experiments.interleave import Interleaved
from sdreapf.experiments.runner import warm_up_kernels

PAIR = """
[[agents]]
name = "uav1_{k}"
model = "hexarotor"
plant = "hover"
initial_state = [1.0, {y}, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0]
goal = [-1.0, {goal_y}, 1.25, 0.05, -0.1, 0.125, 0, 0, 0, 0, 0, 0]
q = [1, 1, 1, 1, 1, 1, 0.5, 0.5, 0.5, 0, 0, 0]
r = [0.01, 0.01, 0.01, 1, 1, 1]

[[agents]]
name = "uav2_{k}"
model = "hexarotor"
plant = "hover"
initial_state = [-1.0, {y}, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0]
goal = [1.0, {goal_y}, 1.25, -0.05, -0.1, 0.125, 0, 0, 0, 0, 0, 0]
q = [0, 0, 0, 0, 0, 0, 0.5, 0.5, 0.5, 0, 0, 0]
avoidance_entries = [1, 1, 1, 1, 1, 1, 0, 0, 0, 0, 0, 0]
r = [0.01, 0.01, 0.01, 1, 1, 1]
"""


def copies_toml(copies: int) -> str:
    """The scenario text: ``paper-uav``'s settings, its two robots repeated ``copies`` times 20 m apart."""
    paper = (Path(__file__).resolve().parents[1] / "src" / "sdreapf" / "scenarios" / "paper-uav.toml").read_text(encoding="utf-8")
    settings = paper[: paper.index("[[agents]]")]
    responsible = ", ".join(f'"uav2_{k}"' for k in range(copies))
    settings = settings.replace('name = "paper-uav"', f'name = "paper-uav-x{copies}"').replace('responsible = ["uav2"]', f"responsible = [{responsible}]")
    return settings + "".join(PAIR.format(k=k, y=20.0 * k, goal_y=20.0 * k - 1.5) for k in range(copies))


def main() -> None:
    """Print one table row per team run."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--copies", type=int, nargs="+", default=[4, 50])
    parser.add_argument("--rounds", type=int, default=2)
    args = parser.parse_args()
    if min(args.copies) < 1 or args.rounds < 1:
        parser.error(f"--copies {args.copies} and --rounds {args.rounds}: each must be >= 1")
    paper = build(load_scenario("paper-uav"))
    warm_up_kernels(load_scenario("paper-uav"))

    def paper_us() -> float:
        r = paper.simulate()
        return r.wall_time_s / r.n_samples / len(paper.agents) * 1e6

    print("| robots | team us/agent-step | paper-uav us/agent-step (mean of 10 interleaved runs) | x |")
    print("|---|---|---|---|")
    with tempfile.TemporaryDirectory() as tmp:
        for _ in range(args.rounds):
            for copies in args.copies:
                path = Path(tmp) / f"copies-{copies}.toml"
                path.write_text(copies_toml(copies), encoding="utf-8")
                team = build(load_scenario(str(path)))
                during = Interleaved(paper_us, 10)
                result = team.simulate(progress=during)
                assert result.status.value == "completed", result.message  # noqa: S101 - a script
                team_us = (result.wall_time_s - during.paused_s) / result.n_samples / len(team.agents) * 1e6
                reference = float(np.mean(during.results))
                print(f"| {len(team.agents)} | {team_us:.1f} | {reference:.1f} | {team_us / reference:.2f} |", flush=True)


if __name__ == "__main__":
    main()
