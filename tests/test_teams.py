"""The teams study (studies/teams-*.toml, scripts/teams_report.py, docs/teams.md).

* the five study files load and plan the grid docs/teams.md describes: the methods (rule x
  velocity term x penalised states x law), team sizes, seeds, control periods and the overrides
  each method puts in the run's scenario;
* the symmetric layouts (three-close, circle-swap) plan the shipped layouts whatever seed the engine
  draws, and the two random-encounters files draw the same seeds (paired);
* facts the doc relies on, on short runs of the planned scenarios: three-close under the static rule
  with every robot responsible is exactly symmetric and collides within 0.3 s; under
  farther-yields every close pair has exactly one robot yielding and a pair beyond range plus
  hysteresis none;
* the report on a tiny copy of the studies (same names, a few short runs): the values it reads from
  the rows and the kept results folders match the result's own arrays, its rates use
  ``study_report.wilson``, it fills the doc's blocks and draws every figure.
"""

from __future__ import annotations

import importlib.util
import math
import shutil
import sys
import tomllib
from collections import Counter
from pathlib import Path

import numpy as np
import pytest
import tomli_w

from sdreapf.config.build import build
from sdreapf.config.loading import validate_document
from sdreapf.config.scenario import load_scenario
from sdreapf.experiments import study_report
from sdreapf.experiments.study import Executor, load_study, plan_study, run_study

ROOT = Path(__file__).resolve().parents[1]
STUDIES = ROOT / "studies"

RULES = ("static-all", "static-one", "priority", "farther-yields")
MAIN = [f"{rule}{kv}" for rule in RULES for kv in ("", "+kv1")]
STRONG = [f"{rule}+kv10" for rule in RULES]
EXTRA = [f"{rule}{kv}+vel" for rule in RULES for kv in ("", "+kv1")] + [f"{rule}+inverse" for rule in RULES]
EXTRA_RANDOM = [f"{rule}+vel" for rule in RULES] + [f"{rule}+inverse" for rule in RULES]

GRID = {
    # file: (scenario and N -> runs, methods in order, seeds, dt_s)
    "teams-three-close": ({("three-close", 3): 26}, ["none", *MAIN, *STRONG, *EXTRA, "priority+vel+qmax1e8"], 1, {1e-3}),
    "teams-circle-swap": ({("circle-swap", n): 25 for n in (4, 8, 16)}, ["none", *MAIN, *STRONG, *EXTRA], 1, {1e-3}),
    "teams-random-encounters": ({("random-encounters", 8): 180}, ["none", *MAIN], 20, {1e-3}),
    "teams-random-encounters-extra": ({("random-encounters", 8): 80}, EXTRA_RANDOM, 10, {1e-3}),
    "teams-dt-check": ({("three-close", 3): 8, ("circle-swap", 8): 8}, MAIN, 1, {2.5e-4}),
}
"""What docs/teams.md says the grid is (377 runs)."""

POSITIONS = [1, 1, 1, 1, 1, 1, 0, 0, 0, 0, 0, 0]
VELOCITIES = [0, 0, 0, 0, 0, 0, 1, 1, 1, 0, 0, 0]


@pytest.fixture(scope="module")
def report():
    spec = importlib.util.spec_from_file_location("teams_report", ROOT / "scripts" / "teams_report.py")
    module = importlib.util.module_from_spec(spec)
    sys.modules["teams_report"] = module
    spec.loader.exec_module(module)
    yield module
    sys.modules.pop("teams_report", None)


@pytest.fixture(scope="module")
def plans():
    return {name: plan_study(load_study(STUDIES / f"{name}.toml"), STUDIES) for name in GRID}


# --- the study files ---------------------------------------------------------------------------


def test_the_study_files_plan_the_grid_of_the_doc(plans):
    assert sorted(p.stem for p in STUDIES.glob("teams-*.toml")) == sorted(GRID)
    for name, (sizes, methods, seeds, dts) in GRID.items():
        specs = plans[name]
        assert Counter((s.labels["generator"], s.labels["N"]) for s in specs) == sizes, name
        assert list(dict.fromkeys(s.labels["method"] for s in specs)) == methods, name
        assert {s.labels["seed"] for s in specs} == set(range(seeds)), name
        assert {s.document["simulation"]["dt_s"] for s in specs} == dts, name
        assert {s.document["simulation"]["t_final_s"] for s in specs} == {6.0}, name
        assert {s.arrival_tolerance_m for s in specs} == {0.05}, name
    assert sum(len(p) for p in plans.values()) == 377


def _expected(method: str, names: list[str]) -> dict:
    rule, *flags = method.split("+")
    vel = "vel" in flags
    return {
        "rule": {"none": "static", "static-all": "static", "static-one": "static"}.get(rule, rule),
        "responsible": {"none": [], "static-all": names, "static-one": ["uav1"]}.get(rule),
        "velocity_gain_s_per_m": 10.0 if "kv10" in flags else 1.0 if "kv1" in flags else 0.0,
        "switched": "inverse" not in flags,
        "q_max": 1e8 if not vel or "qmax1e8" in flags else 1e3,
        "entries": VELOCITIES if vel else POSITIONS,
    }


def test_every_method_is_the_variant_its_name_says(plans):
    for name, specs in plans.items():
        for spec in specs:
            doc, names = spec.document, [a["name"] for a in spec.document["agents"]]
            want = _expected(spec.labels["method"], names)
            where = f"{name} {spec.labels['method']} N = {spec.labels['N']}"
            assert doc["responsibility"]["rule"] == want["rule"], where
            if want["responsible"] is not None:  # the other rules ignore the list
                assert doc["avoidance"]["responsible"] == want["responsible"], where
            assert doc["avoidance"]["velocity_gain_s_per_m"] == want["velocity_gain_s_per_m"], where
            assert doc["avoidance"]["switched"] is want["switched"], where
            assert doc["avoidance"]["q_max"] == want["q_max"], where
            assert all(a["avoidance_entries"] == want["entries"] for a in doc["agents"]), where
            assert doc["responsibility"]["range_m"] == 1.5 and doc["avoidance"]["power"] == 7, where


def test_the_symmetric_layouts_are_the_shipped_ones_whatever_the_seed(plans):
    # the engine draws a 63-bit generator.seed; with perturbation_m = 0 it draws nothing
    for name in ("teams-three-close", "teams-circle-swap", "teams-dt-check"):
        for spec in plans[name]:
            generator, n = spec.labels["generator"], spec.labels["N"]
            shipped = load_scenario(generator, [] if generator == "three-close" else [f"generator.agents={n}"]).model_dump(mode="json", exclude_none=True)
            assert spec.labels["generator_seed"] != 0
            for planned, ref in zip(spec.document["agents"], shipped["agents"], strict=True):
                # the same robot, start and goal; only the APF entries are the method's
                assert {k: v for k, v in planned.items() if k != "avoidance_entries"} == {k: v for k, v in ref.items() if k != "avoidance_entries"}, (name, n)


def test_the_random_files_draw_the_same_seeds(plans):
    def seeds(name):
        return {s.labels["seed"]: s.labels["generator_seed"] for s in plans[name]}

    main, extra = seeds("teams-random-encounters"), seeds("teams-random-encounters-extra")
    assert extra == {s: main[s] for s in range(10)}
    assert len(set(main.values())) == 20


# --- physics the doc relies on -------------------------------------------------------------------


def _short(plans, method: str, t_final_s: float):
    spec = next(s for s in plans["teams-three-close"] if s.labels["method"] == method)
    document = {**spec.document, "simulation": {**spec.document["simulation"], "t_final_s": t_final_s}}
    return build(validate_document(document, method)).simulate()


def test_three_close_all_responsible_is_symmetric_and_collides(plans):
    result = _short(plans, "static-all", 0.3)
    assert result.status.value == "completed"
    d = result.distances
    # exact symmetry: the three pair distances coincide at every sample (they hurry together)
    assert np.max(np.ptp(d, axis=1)) < 1e-9
    assert d[0, 0] > 2.0  # they start 3.46 m apart (centres), 2.81 m surface
    assert np.min(d) < 0.0, "the symmetric robots must collide"
    # every robot carries the term all the time (code 3: both yield)
    assert np.all(result.yields == 3)
    q = np.stack([a.channel("apf.q") for a in result.agents])
    assert np.max(np.ptp(q, axis=0)) <= 1e-9 * np.max(q)


def test_farther_yields_has_one_yielder_per_close_pair(plans):
    result = _short(plans, "farther-yields", 0.6)
    codes, d = result.yields, result.distances
    close = d < 1.5  # range_m of the shipped scenario (surface distance)
    far = d >= 1.5 + 0.05  # beyond range + hysteresis
    assert close.any() and far.any()
    assert set(np.unique(codes[close]).tolist()) <= {1, 2}
    assert np.all(codes[far] == 0)
    # the yielder carries the term: its apf.q differs from 1 while its pair is close
    k = int(np.argmax(close.any(axis=1)))
    yielders = {i if c == 1 else j for (i, j), c in zip(result.pairs, codes[k], strict=True) if c}
    assert yielders and all(result.agents[i].channel("apf.q")[k] != 1.0 for i in yielders)


# --- the report on a tiny copy of the studies ------------------------------------------------------

TINY = {
    # file: (methods kept, seeds, t_final_s, team sizes or None)
    "teams-three-close": (["none", "static-all", "static-one", "priority", "farther-yields", "farther-yields+vel"], 1, 1.0, None),
    "teams-circle-swap": (["static-one", "farther-yields", "farther-yields+vel"], 1, 0.3, [4, 8]),  # the random methods: the paths figure draws one
    "teams-random-encounters": (["none", "farther-yields"], 2, 0.3, None),
    "teams-random-encounters-extra": (["farther-yields+vel"], 2, 0.3, None),
    "teams-dt-check": (["static-one"], 1, 0.3, None),
}


def _tiny_copy(name: str, folder: Path) -> Path:
    """The study file with fewer methods, seeds, sizes and a short t_final (the same study name)."""
    methods, seeds, t_final_s, sizes = TINY[name]
    document = tomllib.loads((STUDIES / f"{name}.toml").read_text(encoding="utf-8"))
    document["methods"] = {m: document["methods"][m] for m in methods}
    document["seeds"]["count"] = seeds
    document["overrides"]["simulation.t_final_s"] = t_final_s
    if sizes is not None:
        document["scenarios"] = [e for e in document["scenarios"] if e.get("agents", [None])[0] in sizes]
    path = folder / f"{name}.toml"
    path.write_text(tomli_w.dumps(document), encoding="utf-8")
    return path


@pytest.fixture(scope="module")
def tiny(tmp_path_factory):
    root = tmp_path_factory.mktemp("teams")
    for name in TINY:
        path = _tiny_copy(name, root)
        study = load_study(path)
        out = root / "results" / name.removeprefix("teams-")
        specs = plan_study(study, root, keep_dir=out / "kept")
        outcome = run_study(study, specs, out, Executor("local", 1))
        assert outcome.missing == 0 and len(outcome.rows) == len(specs)
    return root


def test_the_report_reads_what_the_runs_did(tiny, report):
    study = report.read_study(tiny / "results" / "three-close")
    assert study.name == "teams-three-close" and len(study.runs) == 6
    assert all(r.kept is not None for r in study.runs)
    run = next(r for r in study.runs if r.method == "static-one")
    # static-one: uav2 and uav3 carry nothing and meet at t = 0.67 s, within the 1 s run
    spec = next(s for s in plan_study(load_study(tiny / "teams-three-close.toml"), tiny) if s.labels["method"] == "static-one")
    result = build(validate_document(spec.document, "static-one")).simulate()
    d = result.distances
    assert run.free is (not bool(np.any(d < result.config.safety_margin_m))) and run.free is False
    assert math.isclose(run.row["min_separation_m"], float(np.min(d)), rel_tol=0, abs_tol=1e-12)
    k, p = np.unravel_index(int(np.argmin(d)), d.shape)
    i, j = result.pairs[p]
    assert run.get("min_pair") == f"{result.agents[i].name}-{result.agents[j].name}" == "uav2-uav3"
    assert math.isclose(run.get("t_min_s"), float(result.t[k]))
    errors = [np.linalg.norm(a.points - a.goal_point, axis=1) for a in result.agents]
    assert run.arrived == sum(bool(e[-1] <= 0.05) for e in errors)  # arrived (and stays) iff the last sample is within the tolerance
    # the series diagnostics from timeseries.csv (10 significant digits) against the full-precision arrays
    assert math.isclose(run.get("closing_m_s"), report.closing_speed(d, result.t), rel_tol=1e-6)
    lateral = max(report.sideways(a.points, a.goal_point) for a in result.agents)
    assert lateral < 1e-12 and run.get("sideways_m") < 1e-8  # on the straight line, up to the file's precision
    peak = max(float(np.max(np.linalg.norm(np.diff(a.points, axis=0), axis=1))) / result.config.dt_s for a in result.agents)
    assert math.isclose(run.get("peak_speed_m_s"), peak, rel_tol=1e-9)
    # both verdicts occur within the first second: farther-yields+vel brakes in time (its contact is at 2.7 s)
    verdicts = {r.method: r.free for r in study.runs}
    assert verdicts["farther-yields+vel"] is True and verdicts["static-all"] is False
    assert all(r.free is (r.row["min_separation_m"] >= 0.0) for r in study.runs)


def test_the_report_fills_the_doc_and_draws_every_figure(tiny, report, capsys):
    doc = tiny / "teams.md"
    shutil.copyfile(ROOT / "docs" / "teams.md", doc)
    figures = tiny / "figures"
    assert report.main([str(tiny / "results"), "--doc", str(doc), "--figures", str(figures)]) == 0
    out = capsys.readouterr().out
    text = doc.read_text(encoding="utf-8")
    for name in ("runs", "three-close", "circle-swap", "random-encounters", "best", "dt-check"):
        start, end = text.index(f"<!-- teams:{name} -->"), text.index(f"<!-- /teams:{name} -->")
        assert start < end and text[start:end].count("\n") >= 2, name
    three_close = text[text.index("<!-- teams:three-close -->") : text.index("<!-- /teams:three-close -->")]
    assert [line.split(" | ")[0].strip("| ") for line in three_close.splitlines()[3:]] == TINY["teams-three-close"][0]
    random = text[text.index("<!-- teams:random-encounters -->") : text.index("<!-- /teams:random-encounters -->")]
    lines = {line.split(" | ")[0].strip("| "): line.strip("| ").split(" | ") for line in random.splitlines()[3:]}
    assert list(lines) == ["none", "farther-yields", "farther-yields+vel"]  # the main study's methods, then the extra study's
    runs = [r for name in ("random-encounters", "random-encounters-extra") for r in report.read_study(tiny / "results" / name).runs]
    for method, cells in lines.items():
        free = sum(r.free for r in runs if r.method == method)
        lo, hi = study_report.wilson(free, 2)
        assert cells[1] == "0-1" and cells[2] == f"{free}/2 [{lo:.2f}, {hi:.2f}]", method
    dt = text[text.index("<!-- teams:dt-check -->") : text.index("<!-- /teams:dt-check -->")]
    assert "dt = 0.25 ms" in dt and "| three-close N = 3 | static-one |" in dt and "| circle-swap N = 8 | static-one |" in dt
    for png in ("study-random-rates", "study-random-separation", "study-circle-swap-vs-n", "study-circle-swap-8-paths", "study-three-close-rules"):
        assert (figures / f"{png}.png").stat().st_size > 10_000, png
        assert f"figure: {figures / png}.png" in out
    assert (tiny / "results" / "three-close" / report.DIAGNOSTICS_FILE).is_file()


def test_the_report_uses_the_study_engines_wilson_interval(report):
    assert report.wilson is study_report.wilson
    lo, hi = report.wilson(0, 20)
    assert lo == 0.0 and math.isclose(hi, 0.1611, abs_tol=1e-4)
    lo, hi = report.wilson(20, 20)
    assert math.isclose(lo, 0.8389, abs_tol=1e-4) and hi == 1.0
    assert report._rate(2, 20) == f"2/20 [{study_report.wilson(2, 20)[0]:.2f}, {study_report.wilson(2, 20)[1]:.2f}]"
