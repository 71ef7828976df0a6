"""The contact log: every pair closer than the contact distance at every sample, whatever the record keeps."""

import math

import numpy as np
import pytest

from sdreapf.config.scenario import build, load_scenario
from sdreapf.errors import ConfigError, InputError
from sdreapf.results.files import CONTACTS_CSV, ResultsFolderError, load_results, save_run
from sdreapf.sim.simulate import simulate
from sdreapf.sim.trajectory import ContactLog, Recording

# 8 hexarotors swapping places on a ring, coarse steps: some pairs overlap (surface distance < 0) on the way
SWAP = ["generator.agents=8", "simulation.t_final_s=2.0", "simulation.dt_s=0.01", "realism.profile=ideal"]


def _team(*extra):
    return build(load_scenario("circle-swap", [*SWAP, *extra]))


def _run(recording, cull, *extra):
    built = _team(*extra)
    return simulate(built.agents, built.config, world=built.world, recording=recording, cull=cull)


def _expected(result, distance):
    """The rows of the full-rate pair series below ``distance``: (t, i, j, surface, centre) in time order, then i, then j."""
    k, p = np.nonzero(result.distances < distance)
    i = np.array([result.pairs[q][0] for q in p], dtype=np.int32)
    j = np.array([result.pairs[q][1] for q in p], dtype=np.int32)
    return result.t[k], i, j, result.distances[k, p], result.centre_distances[k, p]


def _rows(log):
    return log.t, log.i, log.j, log.surface, log.centre


@pytest.fixture(scope="module")
def every_pair():
    """The full-rate record of every pair, the reference the contact logs are read against."""
    return _run(Recording(pairs=True), False)


@pytest.mark.parametrize("distance", [None, 0.5, 3.0])  # 3 m is beyond the culled scene's own reach: the loop widens it
@pytest.mark.parametrize("cull", [False, True])
def test_the_log_is_every_sample_and_pair_below_the_contact_distance(every_pair, distance, cull):
    thin = _run(Recording(every=9, pairs=False, contacts=True, contact_distance_m=distance), cull)
    assert thin.record_every == 9 and not thin.pair_series
    assert math.isfinite(thin.cull_range_m) == cull
    expected_distance = every_pair.config.safety_margin_m if distance is None else distance
    log = thin.contacts
    assert log is not None and log.distance_m == expected_distance
    expected = _expected(every_pair, expected_distance)
    assert expected[0].size > 0  # the run has contacts at this distance
    for got, want in zip(_rows(log), expected, strict=True):
        np.testing.assert_array_equal(got, want)
    assert log.i.dtype == np.int32 and log.j.dtype == np.int32
    assert log.pairs() == sorted({(int(a), int(b)) for a, b in zip(expected[1], expected[2], strict=True)})


def test_the_default_contact_distance_is_the_safety_margin_so_the_log_holds_the_collisions(every_pair):
    margin = 0.05
    result = _run(Recording(every=50, contacts=True), True, f"simulation.safety_margin_m={margin}")
    assert result.contacts is not None and result.contacts.distance_m == margin
    # the margin does not change the flight: the reference's distances hold the collisions
    for got, want in zip(_rows(result.contacts), _expected(every_pair, margin), strict=True):
        np.testing.assert_array_equal(got, want)
    assert result.first_collision_s == result.contacts.t[0]


def test_logging_contacts_changes_nothing_else(every_pair):
    plain = _run(Recording(every=9, pairs=False), True)
    logged = _run(Recording(every=9, pairs=False, contacts=True, contact_distance_m=3.0), True)
    assert plain.contacts is None
    np.testing.assert_array_equal(plain.t, logged.t)
    for a, b in zip(plain.agents, logged.agents, strict=True):
        np.testing.assert_array_equal(a.states, b.states)
        np.testing.assert_array_equal(a.inputs, b.inputs)
        np.testing.assert_array_equal(a.channels, b.channels)
    np.testing.assert_array_equal(plain.nearest_distances, logged.nearest_distances)
    assert plain.closest == logged.closest
    # and the culled, thinned run flew as the every-pair one did
    rows = [*range(0, every_pair.n_samples, 9), every_pair.n_samples - 1]
    for a, b in zip(every_pair.agents, logged.agents, strict=True):
        np.testing.assert_array_equal(a.states[rows], b.states)


def test_a_run_that_stops_on_a_collision_logs_the_colliding_sample():
    result = _run(Recording(every=1000, contacts=True), True, "simulation.stop_on_collision=true")
    assert result.status.value == "collided"
    log = result.contacts
    assert log is not None and log.n_rows > 0
    assert np.all(log.t == result.t[-1]) and np.all(log.surface < 0)


def test_the_results_folder_writes_and_reads_the_log(tmp_path):
    result = _run(Recording(every=9, pairs=False, contacts=True, contact_distance_m=0.5), True)
    save_run(result, tmp_path / "run")
    loaded = load_results(tmp_path / "run")
    assert loaded.contacts is not None and loaded.contacts.distance_m == 0.5
    log = result.contacts
    assert log is not None
    np.testing.assert_array_equal(loaded.contacts.i, log.i)
    np.testing.assert_array_equal(loaded.contacts.j, log.j)
    for name in ("t", "surface", "centre"):  # written to 10 significant digits, as timeseries.csv
        np.testing.assert_allclose(getattr(loaded.contacts, name), getattr(log, name), rtol=1e-9, atol=1e-12)
    # a rerun without the log leaves no stale file behind
    save_run(_run(Recording(every=9, pairs=False), True), tmp_path / "run")
    assert not (tmp_path / "run" / CONTACTS_CSV).exists()
    assert load_results(tmp_path / "run").contacts is None


def test_an_empty_log_is_written_and_read(tmp_path):
    result = _run(Recording(contacts=True, contact_distance_m=-5.0), True)
    assert result.contacts is not None and result.contacts.n_rows == 0 and result.contacts.pairs() == []
    save_run(result, tmp_path / "run")
    loaded = load_results(tmp_path / "run").contacts
    assert loaded is not None and loaded.n_rows == 0 and loaded.distance_m == -5.0


@pytest.mark.parametrize(
    ("edit", "says"),
    [
        (lambda text: text.split("\n", 1)[1], "first line"),
        (lambda text: text.replace("surface", "surf", 1), "header"),
        (lambda text: text[:-3], "cut short"),
        (lambda text: text + "0.5,7,3,0.1,0.2\n", "robots"),
        (lambda text: text + "0.5,1,2,0.1\n", "damaged"),
    ],
)
def test_a_damaged_log_is_a_results_folder_error(tmp_path, edit, says):
    save_run(_run(Recording(every=9, pairs=False, contacts=True, contact_distance_m=0.5), True), tmp_path / "run")
    path = tmp_path / "run" / CONTACTS_CSV
    path.write_text(edit(path.read_text(encoding="utf-8")), encoding="utf-8")
    with pytest.raises(ResultsFolderError, match=says):
        load_results(tmp_path / "run")


@pytest.mark.parametrize(
    ("kwargs", "field"),
    [
        ({"contacts": "yes"}, "record_contacts"),
        ({"contacts": 1}, "record_contacts"),
        ({"contact_distance_m": 0.5}, "contact_distance_m"),  # without contacts
        ({"contacts": True, "contact_distance_m": math.nan}, "contact_distance_m"),
        ({"contacts": True, "contact_distance_m": math.inf}, "contact_distance_m"),
        ({"contacts": True, "contact_distance_m": "0.5"}, "contact_distance_m"),
        ({"contacts": True, "contact_distance_m": True}, "contact_distance_m"),
        ({"every": True}, "record_every"),
    ],
)
def test_bad_recording_options_name_the_field(kwargs, field):
    with pytest.raises(InputError) as err:
        Recording(**kwargs)
    assert err.value.field == field


@pytest.mark.parametrize(
    ("sets", "says"),
    [
        (["recording.every=0"], "recording.every"),
        (["recording.contacts=1"], "recording.contacts"),
        (["recording.contact_distance_m=0.5"], "recording.contact_distance_m: 0.5 is given but contacts are not logged"),
        (["recording.contacts=true", "recording.contact_distance_m=nan"], "recording.contact_distance_m"),
        (["recording.contact=true"], "recording.contact"),
    ],
)
def test_bad_recording_keys_of_a_scenario_name_the_field(sets, says):
    with pytest.raises(ConfigError, match=says):
        load_scenario("paper-uav", sets)


def test_the_recording_section_is_a_recording():
    scenario = load_scenario("paper-uav", ["recording.every=5", "recording.contacts=true", "recording.contact_distance_m=0.25"])
    assert scenario.recording is not None
    assert scenario.recording.recording() == Recording(every=5, contacts=True, contact_distance_m=0.25)
    assert load_scenario("paper-uav").recording is None
    assert isinstance(Recording(contacts=True).contact_distance(0.1), float) and Recording().contact_distance(0.1) is None
    assert ContactLog(0.0, np.zeros(0), np.zeros(0, np.int32), np.zeros(0, np.int32), np.zeros(0), np.zeros(0)).n_rows == 0
