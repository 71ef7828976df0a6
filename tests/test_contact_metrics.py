"""The summary's collision figures from the full-rate contact log: exact whatever the record keeps."""

import json

import numpy as np
import pytest

from sdreapf.config.loading import load_scenario
from sdreapf.config.scenario import build
from sdreapf.results import metrics
from sdreapf.results.files import save_run
from sdreapf.results.summary import RunSummary, console_lines, summarize
from sdreapf.sim.trajectory import ContactLog, Recording

# 4 hexarotors swapping places on a ring, ideal loop: the pairs crash in the middle at t ~ 0.374 s for one
# to four samples of 2 ms, between the samples a record of every 10th sample keeps
SWAP = ["generator.agents=4", "simulation.t_final_s=1.0", "simulation.dt_s=0.002", "realism.profile=ideal"]
EVERY = 10


def _run(recording, *extra):
    return build(load_scenario("circle-swap", [*SWAP, *extra])).simulate(recording=recording)


def _summary(recording, *extra):
    return summarize(_run(recording, *extra), "circle-swap")


def _collision_figures(s):
    """The run's collision figures and, per pair, its contact figures (the smallest surface distance where it had contact)."""
    run = (s.collision, s.outcome, s.contacts, s.first_collision_s, s.max_penetration_m, s.min_distance_m, s.t_min_distance_s, s.min_distance_pair)
    pairs = {
        p.pair: (p.contacts, p.first_contact_s, p.max_penetration_m) + ((p.min_distance_m, p.t_min_distance_s) if p.contacts else ())
        for p in s.pairs
        if p.contacts or p.max_penetration_m
    }
    return run, pairs


@pytest.fixture(scope="module")
def full_rate():
    """Every sample recorded, no contact log: the reference."""
    result = _run(Recording(every=1))
    return result, summarize(result, "circle-swap")


@pytest.fixture(scope="module")
def thinned_with_log():
    return _summary(Recording(every=EVERY, contacts=True))


def test_the_contacts_fall_between_the_samples_a_thinned_record_keeps(full_rate):
    result, full = full_rate
    assert full.contacts > 0 and full.collision and full.max_penetration_m > 0
    k, _ = np.nonzero(result.distances < result.config.safety_margin_m)
    assert k.size and np.all(k % EVERY != 0)  # no contact sample is a kept one
    thin = _summary(Recording(every=EVERY))
    # without the log the summary misses them: the thinned record never saw a pair below the margin
    assert thin.contacts == 0 and not thin.collision and thin.first_collision_s is None and thin.max_penetration_m == 0.0
    assert thin.outcome != "collision" and full.outcome == "collision"
    assert thin.min_distance_m is not None and full.min_distance_m is not None and thin.min_distance_m > 0 > full.min_distance_m
    assert thin.contact_distance_m is None and thin.collision_source is None
    assert not {"contact_distance_m", "contact_log_rows", "collision_source"} & set(thin.to_dict())
    assert not any("robot collisions:" in line for line in console_lines(thin))


def test_with_the_log_a_thinned_run_counts_every_contact_exactly(full_rate, thinned_with_log):
    _, full = full_rate
    s = thinned_with_log
    assert s.samples < full.samples / (EVERY - 1)  # the record is thinned
    assert s.collisions_from_contact_log and s.collision_source == "contact-log"
    assert _collision_figures(s) == _collision_figures(full)
    # the pairs without contact keep their recorded figures
    for mine, reference in zip(s.pairs, full.pairs, strict=True):
        assert mine.pair == reference.pair
        if not reference.contacts:
            assert mine.contacts == 0 and mine.first_contact_s is None and mine.max_penetration_m == 0.0
            assert mine.min_distance_m is not None and reference.min_distance_m is not None and mine.min_distance_m >= reference.min_distance_m


def test_the_log_at_full_rate_changes_no_figure(full_rate):
    _, full = full_rate
    logged = _summary(Recording(every=1, contacts=True))
    assert logged.collisions_from_contact_log
    assert logged.pairs == full.pairs
    assert _collision_figures(logged) == _collision_figures(full)


def test_a_wider_contact_distance_gives_the_same_collisions(full_rate):
    _, full = full_rate
    wide = _summary(Recording(every=EVERY, contacts=True, contact_distance_m=0.5))
    assert wide.collision_source == "contact-log" and wide.contact_distance_m == 0.5
    assert _collision_figures(wide) == _collision_figures(full)
    narrow = _summary(Recording(every=EVERY, contacts=True))
    assert wide.contact_log_rows is not None and narrow.contact_log_rows is not None and wide.contact_log_rows > narrow.contact_log_rows


def test_a_team_without_pair_series_lists_the_pairs_of_the_log(full_rate):
    _, full = full_rate
    s = _summary(Recording(every=EVERY, pairs=False, contacts=True))
    assert s.collision_source == "contact-log"
    assert _collision_figures(s) == _collision_figures(full)
    assert [p.pair for p in s.pairs] == [p.pair for p in full.pairs if p.contacts]
    assert all(p.min_centre_distance_m is None for p in s.pairs)  # the log is not every sample of a pair's centre distance


def test_a_log_below_the_safety_margin_leaves_the_recorded_figures():
    # a log of the overlaps deeper than 0.1 m does not hold every collision (surface < 0): the record's figures stay
    below = _summary(Recording(every=EVERY, contacts=True, contact_distance_m=-0.1))
    thin = _summary(Recording(every=EVERY))
    assert below.contact_log_rows is not None and below.contact_log_rows > 0
    assert not below.collisions_from_contact_log and below.collision_source == "recorded-samples"
    assert _collision_figures(below) == _collision_figures(thin)
    assert below.pairs == thin.pairs
    line = [line for line in console_lines(below) if "robot collisions:" in line]
    assert line == ["  robot collisions: from the recorded samples (the contact log's distance -0.1 m is below the safety margin 0 m)"]


def test_summary_json_says_the_source_and_the_log(tmp_path, thinned_with_log):
    s = thinned_with_log
    doc = s.to_dict()
    assert doc["contact_distance_m"] == 0.0 and doc["collision_source"] == "contact-log"
    assert doc["contact_log_rows"] == s.contact_log_rows and s.contact_log_rows is not None and s.contact_log_rows > 0
    back = RunSummary.from_json(s.to_json())
    assert (back.contact_distance_m, back.contact_log_rows, back.collision_source) == (s.contact_distance_m, s.contact_log_rows, "contact-log")
    assert back.to_dict() == doc
    assert any(line.startswith("  robot collisions: from the full-rate contact log (") for line in console_lines(s))
    # the results folder's summary is the log's too
    result = _run(Recording(every=EVERY, contacts=True))
    save_run(result, tmp_path / "run")
    written = json.loads((tmp_path / "run" / "summary.json").read_text(encoding="utf-8"))
    assert written["collision_source"] == "contact-log" and written["contacts"] == s.contacts > 0
    assert written["contact_log_rows"] == result.contacts.n_rows


def _log_of(t, series, pairs, distance):
    """The contact log of full-rate surface series (one column per pair) below ``distance``, in time then pair order."""
    k, p = np.nonzero(series < distance)
    i = np.array([pairs[q][0] for q in p], dtype=np.int32)
    j = np.array([pairs[q][1] for q in p], dtype=np.int32)
    return ContactLog(distance, t[k], i, j, series[k, p], series[k, p] + 1.0)


@pytest.mark.parametrize("seed", range(6))
def test_the_episodes_of_a_log_are_those_of_the_full_series(seed):
    """Twin: :func:`metrics.contact_episodes` over a log gives :func:`metrics.episodes` of the full-rate series, pair by pair."""
    rng = np.random.default_rng(seed)
    dt, n = 0.001, 400
    t = np.arange(n) * dt
    pairs = [(0, 1), (0, 2), (1, 2), (2, 3)]
    # slow walks around the margin: episodes of a few samples, gaps of one sample, pairs without rows
    series = 0.05 + np.cumsum(rng.normal(0.0, 0.02, (n, len(pairs))), axis=0) * rng.choice([0.3, 1.0, 3.0], len(pairs))
    margin = 0.05
    for distance in (margin, margin + 0.1):
        found = metrics.contact_episodes(_log_of(t, series, pairs, distance), margin, dt)
        for p, pair in enumerate(pairs):
            want = metrics.episodes(t, series[:, p], margin)
            if series[:, p].min() >= distance:
                assert pair not in found and want.count == 0
            else:
                assert found[pair] == want


def test_episodes_split_where_the_log_skips_a_sample_or_rises_above_the_margin():
    dt = 0.01
    k = np.array([3, 4, 6, 7, 8, 2])
    surface = np.array([-0.1, -0.3, -0.3, 0.05, -0.2, 0.02])  # sample 5 missing, 7 logged but above the margin 0
    i = np.array([0, 0, 0, 0, 0, 1], dtype=np.int32)
    j = np.array([1, 1, 1, 1, 1, 2], dtype=np.int32)
    log = ContactLog(0.1, k * dt, i, j, surface, surface + 1.0)
    found = metrics.contact_episodes(log, 0.0, dt)
    assert found[(0, 1)] == metrics.Episodes(3, 3 * dt, 0.3, -0.3, 4 * dt)  # the first of the two deepest samples
    assert found[(1, 2)] == metrics.Episodes(0, None, 0.0, 0.02, 2 * dt)
    assert metrics.contact_episodes(ContactLog(0.0, np.zeros(0), np.zeros(0, np.int32), np.zeros(0, np.int32), np.zeros(0), np.zeros(0)), 0.0, dt) == {}
