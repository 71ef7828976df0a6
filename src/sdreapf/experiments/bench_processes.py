"""Whole-process parts of ``sdreapf bench``: the first run's compile cost, and what a user waits for.

Fresh ``python -m sdreapf`` processes, timed from outside (every figure a ratio against a baseline
measured in the same run):

* **compile** (:func:`compile_cost`): ``sdreapf run paper-uav --no-plot`` in a fresh process with
  an empty ``NUMBA_CACHE_DIR`` and again with the cache filled: the first-run extra wall time, in
  paper-uav loop times, with the ahead-of-time kernels as installed and with ``SDREAPF_AOT=0``.
* **user** (:func:`user_wait`): wall time of whole processes (best of ``repeats``):
  ``sdreapf run paper-uav`` with and without figures against the loop time it reports
  (``wall_time_s`` of its summary), ``sdreapf list`` and ``sdreapf --help`` against importing the
  library (``import sdreapf`` and touching ``build``, ``simulate``, ``SDREController``: what
  ``run`` needs).
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import tempfile
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from .. import accel


def _cli(args: Sequence[str], env: dict[str, str] | None = None) -> tuple[float, subprocess.CompletedProcess[str]]:
    started = time.perf_counter()
    done = subprocess.run([sys.executable, "-m", "sdreapf", *args], capture_output=True, text=True, env=env, timeout=3600, check=False)
    return time.perf_counter() - started, done


def _python(code: str) -> float:
    started = time.perf_counter()
    subprocess.run([sys.executable, "-c", code], capture_output=True, check=True, timeout=600)
    return time.perf_counter() - started


def _loop_wall(folder: Path) -> float:
    return float(json.loads((folder / "summary.json").read_text(encoding="utf-8"))["wall_time_s"])


def _first_and_cached(tmp: Path, label: str, extra_env: dict[str, str]) -> dict[str, Any]:
    env = {**os.environ, **extra_env, "NUMBA_CACHE_DIR": str(tmp / f"cache-{label}")}
    first, done = _cli(["run", "paper-uav", "--no-plot", "--no-view", "--no-progress", "--out", str(tmp / f"{label}-a")], env)
    if done.returncode != 0:
        return {"error": done.stderr.strip()[-300:]}
    warm, _ = _cli(["run", "paper-uav", "--no-plot", "--no-view", "--no-progress", "--out", str(tmp / f"{label}-b")], env)
    loop = _loop_wall(tmp / f"{label}-b")
    summary = json.loads((tmp / f"{label}-a" / "summary.json").read_text(encoding="utf-8"))
    return {
        "first_process_s": first,
        "cached_process_s": warm,
        "first_run_extra_s": first - warm,
        "paper_uav_loop_s": loop,
        "extra_in_paper_uav_runs": (first - warm) / loop,
        "kernel_warm_up_s": summary.get("kernel_warm_up_s"),
        "progress_notice_shown": "compiling kernels" in done.stderr,
    }


def compile_cost() -> dict[str, Any]:
    """First ``run paper-uav`` with an empty numba cache against the same run with it filled (fresh processes).

    ``ahead_of_time``: as installed (the extension of :mod:`sdreapf.aot_build` when it is built);
    ``just_in_time``: ``SDREAPF_AOT=0``, numba compiles on first use. ``aot_build_s``: building
    the extension (in a temporary folder), the part of ``pip install`` that replaces the compile.
    """
    out: dict[str, Any] = {"aot_installed": accel.aot_module() is not None}
    with tempfile.TemporaryDirectory() as tmp:
        for label, extra in (("ahead_of_time", {}), ("just_in_time", {"SDREAPF_AOT": "0"})):
            out[label] = _first_and_cached(Path(tmp), label, extra)
        build = f"from sdreapf import aot_build; cc = aot_build.compiler(); cc.output_dir = {str(tmp)!r}; cc.compile()"
        out["aot_build_s"] = _python(build) if accel.AVAILABLE else None
    return out


def user_wait(repeats: int = 3) -> dict[str, Any]:
    """What a user waits for: whole processes against the loop time, light commands against the library import."""
    best: dict[str, float] = {}
    loops: dict[str, float] = {}
    heavy = "import sdreapf; sdreapf.build; sdreapf.simulate; sdreapf.SDREController"
    with tempfile.TemporaryDirectory() as tmp:
        for _ in range(repeats):
            for label, args in (
                ("run paper-uav", ["run", "paper-uav", "--no-progress"]),
                ("run paper-uav --no-plot", ["run", "paper-uav", "--no-plot", "--no-progress"]),
            ):
                folder = Path(tmp) / label.replace(" ", "_")
                wall, done = _cli([*args, "--out", str(folder), "--overwrite"])
                if done.returncode == 0:
                    best[label] = min(best.get(label, np.inf), wall)
                    loops[label] = min(loops.get(label, np.inf), _loop_wall(folder))
            for label, args in (("sdreapf list", ["list"]), ("sdreapf --help", ["--help"])):
                wall, _ = _cli(args)
                best[label] = min(best.get(label, np.inf), wall)
            best["library import"] = min(best.get("library import", np.inf), _python(heavy))
            best["python -c pass"] = min(best.get("python -c pass", np.inf), _python("pass"))
    out: dict[str, Any] = {"process_s": best, "loop_s": loops}
    for label, loop in loops.items():
        out[f"{label}: x loop"] = best[label] / loop
    for label in ("sdreapf list", "sdreapf --help"):
        out[f"{label}: x library import"] = best[label] / best["library import"]
    return out


def compile_table(r: dict[str, Any]) -> list[str]:
    """The markdown table of :func:`compile_cost` (ahead of time, just in time), the build time, and a blank line."""
    lines = [
        "| kernels | first run, empty numba cache s | same run, cache filled s | first-run extra s | in paper-uav loop times | progress line shown |",
        "|---|---|---|---|---|---|",
    ]
    for label, name in (("ahead_of_time", "ahead of time" + ("" if r.get("aot_installed") else " (not built)")), ("just_in_time", "just in time")):
        v = r.get(label, {})
        if "error" in v:
            lines.append(f"| {name} | failed: {v['error']} | | | | |")
        elif v:
            lines.append(
                f"| {name} | {v['first_process_s']:.1f} | {v['cached_process_s']:.1f} | {v['first_run_extra_s']:.1f} "
                f"| {v['extra_in_paper_uav_runs']:.1f} | {'yes' if v['progress_notice_shown'] else 'no'} |"
            )
    if r.get("aot_build_s") is not None:
        lines.append(f"\nbuilding the ahead-of-time extension (part of pip install): {r['aot_build_s']:.1f} s")
    lines.append("")
    return lines


def user_table(r: dict[str, Any]) -> list[str]:
    """The markdown table of :func:`user_wait` (one row per process, with what it is compared with), and a blank line."""
    lines = ["| process | wall s | against | x |", "|---|---|---|---|"]
    for label, wall in r["process_s"].items():
        if label in r["loop_s"]:
            lines.append(f"| {label} | {wall:.2f} | its loop {r['loop_s'][label]:.2f} s | {wall / r['loop_s'][label]:.1f} |")
        elif label in ("sdreapf list", "sdreapf --help"):
            lines.append(f"| {label} | {wall:.2f} | library import {r['process_s']['library import']:.2f} s | {r[f'{label}: x library import']:.2f} |")
        else:
            lines.append(f"| {label} | {wall:.2f} | | |")
    lines.append("")
    return lines
