"""Compare two runs of the same study row by row: outcomes, separations and core time.

A study's ``rows.csv`` has one row per run. This script pairs the rows of two folders by
(method, N, seed index) (not by ``run_id``, which also hashes the scenario document, so it changes
when a new version adds a key to it) and prints, per method and N, how many runs changed outcome (status, success, collision, deadlock), the
largest change of the closest surface separation, makespan and path-length ratio, and the core time
(the sum of the runs' ``run_wall_s``) of each side with their ratio:

    python scripts/compare_study_rows.py docs/data/benchmarks/random-encounters results/re-run

Only the runs present in both folders are compared; the counts of the others are printed.
"""

from __future__ import annotations

import argparse
import csv
import math
from collections import defaultdict
from pathlib import Path

OUTCOMES = ("status", "success", "collision", "deadlock")
MEASURES = ("min_separation_m", "makespan_s", "path_length_ratio")


def _rows(folder: Path) -> dict[tuple[str, str, str], dict[str, str]]:
    path = folder / "rows.csv" if folder.is_dir() else folder
    with path.open(newline="") as f:
        return {(r["method"], r["N"], r["seed"]): r for r in csv.DictReader(f)}


def _number(text: str) -> float:
    try:
        return float(text)
    except ValueError:
        return math.nan


def _change(a: str, b: str) -> float:
    x, y = _number(a), _number(b)
    if math.isnan(x) and math.isnan(y):
        return 0.0
    return abs(x - y)


def main() -> None:
    """Print the comparison table."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("before", type=Path, help="a study folder (or its rows.csv): the earlier run")
    parser.add_argument("after", type=Path, help="a study folder (or its rows.csv): the re-run")
    args = parser.parse_args()
    before, after = _rows(args.before), _rows(args.after)
    common = [k for k in after if k in before]
    groups: dict[tuple[str, int], list[tuple[str, str, str]]] = defaultdict(list)
    for k in common:
        groups[(after[k]["method"], int(after[k]["N"]))].append(k)
    print(f"runs: {len(common)} in both, {len(before) - len(common)} only before, {len(after) - len(common)} only after\n")
    header = ["method", "N", "runs", "outcome changed", *(f"largest change of {m}" for m in MEASURES), "core s before", "core s after", "after / before"]
    print("| " + " | ".join(header) + " |")
    print("|" + "---|" * len(header))
    total_before = total_after = 0.0
    for (method, n), keys in sorted(groups.items(), key=lambda g: (g[0][1], g[0][0])):
        changed = sum(any(before[k][o] != after[k][o] for o in OUTCOMES) for k in keys)
        worst = [max(_change(before[k][m], after[k][m]) for k in keys) for m in MEASURES]
        core_before = sum(_number(before[k]["run_wall_s"]) for k in keys)
        core_after = sum(_number(after[k]["run_wall_s"]) for k in keys)
        total_before += core_before
        total_after += core_after
        cells = [
            method,
            str(n),
            str(len(keys)),
            str(changed),
            *(f"{w:.3g}" for w in worst),
            f"{core_before:.0f}",
            f"{core_after:.0f}",
            f"{core_after / core_before:.3f}",
        ]
        print("| " + " | ".join(cells) + " |")
    if common:
        print(f"\ncore time: {total_before:.0f} s before, {total_after:.0f} s after: {total_after / total_before:.3f} of the earlier run")


if __name__ == "__main__":
    main()
