"""How the cost per agent-step grows with team size alone, the physics held fixed.

A team of K independent copies of ``paper-uav`` (pair k 20 m from pair k+1 along y, each uav2
yielding as in the paper, nearest-neighbour terms: every pair flies exactly the paper's
trajectory) against ``paper-uav`` itself, whose runs are interleaved with the team run
(:class:`sdreapf.experiments.interleave.Interleaved`, the pauses left out of the team's wall time):

    python scripts/team_size_effect.py                 # 4 and 50 copies (8 and 100 robots), 2 rounds
    python scripts/team_size_effect.py --copies 50 --rounds 3

Same per-robot work, so a ratio above 1 is what the team's size costs by itself (caches, the
per-step loops over robots), separate from what a scenario's physics costs (``circle-swap``: robots
in contact, the APF weight changing at every step). The measurement is
:func:`sdreapf.experiments.bench_copies.copies_cost`; ``sdreapf bench --parts scaling`` runs it
beside the scaling table.
"""

from __future__ import annotations

import argparse

from sdreapf.blas import single_blas_thread
from sdreapf.config.loading import load_scenario
from sdreapf.experiments.bench_copies import copies_cost
from sdreapf.experiments.runner import warm_up_kernels


def main() -> None:
    """Print one table row per team run."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--copies", type=int, nargs="+", default=[4, 50])
    parser.add_argument("--rounds", type=int, default=2)
    args = parser.parse_args()
    if min(args.copies) < 1 or args.rounds < 1:
        parser.error(f"--copies {args.copies} and --rounds {args.rounds}: each must be >= 1")
    warm_up_kernels(load_scenario("paper-uav"))
    print("| robots | team us/agent-step | paper-uav us/agent-step (mean of 10 interleaved runs) | x |")
    print("|---|---|---|---|")
    with single_blas_thread():
        for _ in range(args.rounds):
            for copies in args.copies:
                r = copies_cost(copies)
                assert r["status"] == "completed", r["status"]  # noqa: S101 - a script
                print(f"| {r['robots']} | {r['us_per_agent_step']:.1f} | {r['paper_uav_us_per_agent_step']:.1f} | {r['x_vs_paper_uav']:.2f} |", flush=True)


if __name__ == "__main__":
    main()
