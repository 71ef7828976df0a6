"""Sensitivity of the paper's arm claims (Section IV-A) to the parameters the paper leaves out.

The paper's Table I is missing, so the arm scenarios run on assumed parameters. This script
re-runs the five ``paper-arms-*`` scenarios under one-at-a-time changes of those assumptions
(link lengths, masses, base offset, gravity treatment, elbow branch, time step) and tabulates,
for each variant, whether each claim of the paper holds:

* C1: simulation 1 collides with L = 0 (``paper-arms-1-off``) and not with L = 1 (``paper-arms-1``);
* C2: simulation 2 with the right arm responsible (``paper-arms-2``) does not collide and the right
  arm arrives first;
* C3: simulation 2 collides with the term on both arms (``paper-arms-2-both``), and, as the paper
  says, without any term (``paper-arms-2-off``).

Nothing is tuned: the variants are fixed below, and every run uses the scenario as shipped plus
the variant's overrides. A second part measures how the both-responsible outcome depends on
exact mirror symmetry (perturbing one start point by 1e-9 ... 1e-2 m).

Usage::

    python examples/arm_sensitivity.py --out /tmp/arm-study [--jobs 2] [--quick]

writes ``sensitivity.md`` (the tables quoted in docs/reproduction.md) and ``sensitivity.json``;
``--c1-grid`` instead runs simulation 1 over a Cartesian grid of the assumptions (``c1_grid.md``).
Every run halves its control period until ``max|eig(A - B G_K)| dt <= 1`` (at most three times).
"""

from __future__ import annotations

import argparse
import itertools
import json
import math
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path
from typing import Any

import numpy as np

from sdreapf.blas import single_blas_thread
from sdreapf.config.scenario import BuiltScenario, build, load_scenario
from sdreapf.results.metrics import settling_time
from sdreapf.riccati.core import solve_care
from sdreapf.sim.trajectory import SimulationResult

CASES = {
    "1-on": "paper-arms-1",
    "1-off": "paper-arms-1-off",
    "2": "paper-arms-2",
    "2-off": "paper-arms-2-off",
    "2-both": "paper-arms-2-both",
}
ARRIVAL_TOL_M = (0.05, 0.02)


def _both(key: str, left: str, right: str | None = None) -> list[str]:
    return [f"agents.left.params.{key}={left}", f"agents.right.params.{key}={right if right is not None else left}"]


# theta1 in [0, 2 pi) keeps the flipped right arm's start and goal on one turn, as mirror images of the left
RIGHT_FLIPPED = ["agents.right.params.elbow_sign=-1", "agents.right.params.theta1_min_rad=0.0"]
MAX_SAMPLING_RATIO = 1.0
MAX_REFINEMENTS = 3

VARIANTS: dict[str, list[str]] = {
    "default (a = 0.5 m, m = 5 kg, d = 0.5 m)": [],
    "masses 1 kg": _both("masses_kg", "[1.0, 1.0]"),
    "masses 2 kg": _both("masses_kg", "[2.0, 2.0]"),
    "masses 10 kg": _both("masses_kg", "[10.0, 10.0]"),
    "links 0.4 m": _both("link_lengths_m", "[0.4, 0.4]"),
    "links 0.6 m": _both("link_lengths_m", "[0.6, 0.6]"),
    "base offset d = 0.4 m": _both("base_m", "[-0.4, 0.0]", "[0.4, 0.0]"),
    "base offset d = 0.6 m": _both("base_m", "[-0.6, 0.0]", "[0.6, 0.0]"),
    "gravity in the SDC (paper form)": _both("gravity_treatment", '"sdc"'),
    "left elbow flipped (not mirror images)": ["agents.left.params.elbow_sign=1"],
    "right elbow flipped (not mirror images)": [*RIGHT_FLIPPED],
    "both elbows flipped (mirror images)": ["agents.left.params.elbow_sign=1", *RIGHT_FLIPPED],
    "control period halved": ["simulation.dt_s=HALF"],
}
QUICK = ("default (a = 0.5 m, m = 5 kg, d = 0.5 m)", "masses 1 kg", "control period halved")


def sampling_ratio(built: BuiltScenario, result: SimulationResult, stride: int) -> float:
    """Largest ``max|eig(A - B G_K)| * dt`` over every ``stride``-th sample (and the closest one).

    The input is held over each control period, so the sampled loop needs this well below 2
    (a real closed-loop pole lambda maps to about 1 + lambda dt); small values mean the run
    resolves the continuous design.
    """
    d = result.distances.min(axis=1) if result.pairs else np.full(result.n_samples, np.inf)
    rows = sorted(set(range(0, result.n_samples, stride)) | {int(np.argmin(d))})
    worst = 0.0
    for agent, trace in zip(built.agents, result.agents, strict=True):
        ctrl = agent.controller
        for k in rows:
            x = trace.states[k]
            A, B = ctrl.model.A(x), ctrl.model.B(x)
            res = solve_care(A, B, ctrl.weight(float(d[k])).Q, ctrl.R)
            worst = max(worst, float(np.abs(np.linalg.eigvals(A - B @ res.gain)).max()) * result.config.dt_s)
    return worst


def arrival_time(t: np.ndarray, points: np.ndarray, goal: np.ndarray, tol_m: float) -> float | None:
    """First time after which the end-effector stays within ``tol_m`` of its goal point."""
    err = np.linalg.norm(points - goal, axis=1)
    return settling_time(t, err, tol_m / err[0]) if err[0] > tol_m else float(t[0])


def mirror_asymmetry(result: SimulationResult) -> float:
    """``max_t |theta_r1 - (pi - theta_l1)| + |theta_r2 + theta_l2|`` (rad): 0 for exact mirror images."""
    left, right = result.agents[0].states, result.agents[1].states
    return float(np.max(np.abs(right[:, 0] - (math.pi - left[:, 0])) + np.abs(right[:, 1] + left[:, 1])))


def run_case(scenario: str, overrides: list[str]) -> dict[str, Any]:
    """Run one scenario; halve the control period until the sampling ratio is at most 1 (3 times at most)."""
    dt = load_scenario(scenario).simulation.dt_s
    resolved = [o.replace("HALF", repr(dt / 2)) for o in overrides]
    dt = load_scenario(scenario, resolved).simulation.dt_s
    for refinement in range(MAX_REFINEMENTS + 1):
        out = run_once(scenario, [*resolved, f"simulation.dt_s={dt!r}"])
        out["refinements"] = refinement
        if out["sampling_ratio"] <= MAX_SAMPLING_RATIO:
            break
        dt /= 2
    return out


def run_once(scenario: str, overrides: list[str]) -> dict[str, Any]:
    """Run one scenario with overrides and return its figures of merit."""
    built = build(load_scenario(scenario, overrides))
    started = time.perf_counter()
    result = built.simulate()
    wall = time.perf_counter() - started
    d = result.centre_distances[:, 0]  # between the end-effectors, as the paper reports
    k = int(np.argmin(d))
    out: dict[str, Any] = {
        "status": result.status.value,
        "min_distance_m": float(d[k]),
        "t_min_s": float(result.t[k]),
        "collided": bool(result.distances[k, 0] < built.config.safety_margin_m),  # the tool spheres touch
        "first_collision_s": result.first_collision_s,
        "riccati_failures": result.riccati.failures,
        "guard_activations": result.floor_activations + result.cap_activations,
        "max_q": float(max(np.nanmax(tr.q) for tr in result.agents)),
        "mirror_asymmetry_rad": mirror_asymmetry(result),
        "wall_s": wall,
        "dt_s": built.config.dt_s,
    }
    for tr in result.agents:
        out[f"{tr.name}_final_error_m"] = float(np.linalg.norm(tr.points[-1] - tr.goal_point))
        for tol in ARRIVAL_TOL_M:
            out[f"{tr.name}_arrival_{tol:g}_s"] = arrival_time(result.t, tr.points, tr.goal_point, tol)
    with single_blas_thread():
        out["sampling_ratio"] = sampling_ratio(built, result, stride=max(1, result.n_samples // 200))
    return out


def claims(r: dict[str, dict[str, Any]]) -> dict[str, bool]:
    """Evaluate the paper's claims on one variant's runs."""
    two = r["2"]
    arrivals = [(two[f"right_arrival_{tol:g}_s"], two[f"left_arrival_{tol:g}_s"]) for tol in ARRIVAL_TOL_M]
    right_first = all(right is not None and (left is None or right < left) for right, left in arrivals)
    return {
        "C1 L=0 collides": r["1-off"]["collided"],
        "C1 L=1 avoids": not r["1-on"]["collided"],
        "C2 right-only avoids": not two["collided"],
        "C2 right arrives first": right_first,
        "C3 both collide": r["2-both"]["collided"],
        "C3 no term collides": r["2-off"]["collided"],
    }


def _fmt_d(run: dict[str, Any]) -> str:
    mark = " (hit)" if run["collided"] else ""
    return f"{run['min_distance_m']:.3f}{mark}"


def _markdown(results: dict[str, dict[str, dict[str, Any]]], symmetry: list[dict[str, Any]]) -> str:
    lines = [
        "## Minimum end-effector distance (m) per variant; (hit) = below the 0.05 m collision radius",
        "",
        "| variant | 1 (L=1) | 1-off (L=0) | 2 (right) | 2-off | 2-both | right/left arrival 2 cm (s) | dt used (ms), 1 / 2 / 2-both |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for name, r in results.items():
        two = r["2"]
        ra, la = two["right_arrival_0.02_s"], two["left_arrival_0.02_s"]
        arr = f"{'-' if ra is None else f'{ra:.2f}'} / {'-' if la is None else f'{la:.2f}'}"
        cells = [_fmt_d(r[c]) for c in CASES]
        dts = " / ".join(f"{max(r[c]['dt_s'] for c in group) * 1e3:g}" for group in (("1-on", "1-off"), ("2", "2-off"), ("2-both",)))
        lines.append(f"| {name} | {' | '.join(cells)} | {arr} | {dts} |")
    lines += ["", "## Claims per variant (yes = the paper's claim holds)", ""]
    keys = list(claims(next(iter(results.values()))))
    lines += ["| variant | " + " | ".join(keys) + " |", "|---" * (len(keys) + 1) + "|"]
    for name, r in results.items():
        c = claims(r)
        lines.append(f"| {name} | " + " | ".join("yes" if c[k] else "**no**" for k in keys) + " |")
    if symmetry:
        lines += ["", "## Both responsible: dependence on exact mirror symmetry", ""]
        lines += ["| right start x offset (m) | min distance (m) | collided | first contact (s) | max mirror asymmetry (rad) |", "|---|---|---|---|---|"]
        for row in symmetry:
            first = "-" if row["first_collision_s"] is None else f"{row['first_collision_s']:.4f}"
            lines.append(f"| {row['offset_m']:g} | {row['min_distance_m']:.4f} | {row['collided']} | {first} | {row['mirror_asymmetry_rad']:.3g} |")
    return "\n".join(lines) + "\n"


C1_GRID = {
    "masses_kg": (1.0, 2.0, 5.0, 10.0),
    "link_m": (0.4, 0.5, 0.6),
    "half_offset_m": (0.4, 0.5, 0.6),
    "elbows": ("-1/+1", "+1/+1", "-1/-1", "+1/-1"),
    "gravity": ("compensate", "sdc"),
}


def c1_overrides(masses: float, link: float, half_offset: float, elbows: str, gravity: str) -> list[str]:
    """Overrides of simulation 1 for one point of the C1 grid (elbows: left/right elbow_sign)."""
    left, right = elbows.split("/")
    out = [*_both("masses_kg", f"[{masses}, {masses}]"), *_both("link_lengths_m", f"[{link}, {link}]")]
    out += _both("base_m", f"[{-half_offset}, 0.0]", f"[{half_offset}, 0.0]") + _both("gravity_treatment", f'"{gravity}"')
    out += [f"agents.left.params.elbow_sign={int(left)}", f"agents.right.params.elbow_sign={int(right)}"]
    return out + (["agents.right.params.theta1_min_rad=0.0"] if right == "-1" else [])


def c1_grid(pool: ProcessPoolExecutor) -> list[dict[str, Any]]:
    """Simulation 1 with and without the term over the whole C1 grid (one row per setting)."""
    points = list(itertools.product(*C1_GRID.values()))
    futures = [(pt, pool.submit(run_case, "paper-arms-1", c1_overrides(*pt)), pool.submit(run_case, "paper-arms-1-off", c1_overrides(*pt))) for pt in points]
    rows = []
    for pt, on, off in futures:
        r_on, r_off = on.result(), off.result()
        outcome = {"d_on_m": r_on["min_distance_m"], "d_off_m": r_off["min_distance_m"], "on_collided": r_on["collided"], "off_collided": r_off["collided"]}
        rows.append({**dict(zip(C1_GRID, pt, strict=True)), **outcome})
    return rows


def c1_markdown(rows: list[dict[str, Any]]) -> str:
    """Counts of the four outcomes of simulation 1 over the grid, and the settings that reproduce C1."""
    n = len(rows)
    both = [r for r in rows if r["off_collided"] and not r["on_collided"]]
    lines = [f"## Simulation 1 over {n} settings ({' x '.join(f'{k} {list(v)}' for k, v in C1_GRID.items())})", ""]
    lines += ["| L = 0 collides | L = 1 collides | settings |", "|---|---|---|"]
    for off in (True, False):
        for on in (True, False):
            lines.append(f"| {off} | {on} | {sum(r['off_collided'] == off and r['on_collided'] == on for r in rows)} |")
    lines += ["", f"Settings that reproduce the paper's claim (L = 0 collides, L = 1 does not): {len(both)}", ""]
    if both:
        keys = list(C1_GRID)
        lines += ["| " + " | ".join(keys) + " | d (L=1) | d (L=0) |", "|---" * (len(keys) + 2) + "|"]
        lines += ["| " + " | ".join(str(r[k]) for k in keys) + f" | {r['d_on_m']:.3f} | {r['d_off_m']:.3f} |" for r in both]
    return "\n".join(lines) + "\n"


def main() -> None:
    """Run the study and write the tables."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, required=True)
    parser.add_argument("--jobs", type=int, default=2)
    parser.add_argument("--quick", action="store_true", help="only a few variants")
    parser.add_argument("--c1-grid", action="store_true", help="only the simulation-1 grid (c1_grid.md)")
    args = parser.parse_args()
    args.out.mkdir(parents=True, exist_ok=True)
    if args.c1_grid:
        with ProcessPoolExecutor(args.jobs) as pool:
            rows = c1_grid(pool)
        (args.out / "c1_grid.json").write_text(json.dumps(rows, indent=1) + "\n")
        (args.out / "c1_grid.md").write_text(c1_markdown(rows))
        print(c1_markdown(rows))
        return
    variants = {k: v for k, v in VARIANTS.items() if not args.quick or k in QUICK}
    offsets = (0.0, 1e-9, 1e-6, 1e-3, 1e-2)
    with ProcessPoolExecutor(args.jobs) as pool:
        futures = {(name, case): pool.submit(run_case, scenario, overrides) for name, overrides in variants.items() for case, scenario in CASES.items()}
        sym = {
            off: pool.submit(run_case, "paper-arms-2-both", [f"agents.right.initial_point=[{0.5 + off!r}, 0.5]", "simulation.t_final_s=3.0"]) for off in offsets
        }
        results: dict[str, dict[str, dict[str, Any]]] = {name: {} for name in variants}
        for (name, case), fut in futures.items():
            results[name][case] = fut.result()
            print(f"{name:42s} {case:7s} d_min {results[name][case]['min_distance_m']:.4f} ({results[name][case]['wall_s']:.1f} s)", flush=True)
        symmetry = [{"offset_m": off, **fut.result()} for off, fut in sym.items()]
    (args.out / "sensitivity.json").write_text(json.dumps({"variants": results, "symmetry": symmetry}, indent=1, default=float) + "\n")
    (args.out / "sensitivity.md").write_text(_markdown(results, symmetry))
    print(_markdown(results, symmetry))


if __name__ == "__main__":
    main()
