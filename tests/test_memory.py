"""What a run records: the size estimate, decimated recording, per-robot nearest series for large teams."""

import math

import numpy as np
import pytest

from sdreapf.config.scenario import build, load_scenario
from sdreapf.errors import InputError
from sdreapf.sim.simulate import simulate
from sdreapf.sim.trajectory import PAIR_SERIES_MAX_AGENTS, Recorder, Recording, record_bytes


def _team(n, t_final_s, *extra, scenario="circle-swap"):
    return build(load_scenario(scenario, [f"generator.agents={n}", f"simulation.t_final_s={t_final_s}", *extra]))


def _recorder_bytes(rec):
    arrays = [rec.t, rec.surface, rec.centre, rec.yields, rec.obstacles, rec.nearest, rec.nearest_centre, rec.nearest_robot, rec.yielded_to]
    arrays += rec.x + rec.u + rec.uff + rec.points + rec.channels + [o for o in rec.outputs if o is not None]
    return sum(a.nbytes for a in arrays)


@pytest.mark.parametrize("pairs", [True, False])
def test_the_size_estimate_is_the_recorder_size(pairs):
    built = _team(5, 0.01)
    agents = built.agents
    channels = [a.controller.channel_names for a in agents]
    rec = Recorder(agents, channels, 123, 3, 10, 2, pairs=pairs)
    assert record_bytes(agents, [len(c) for c in channels], 123, 3, 2, pairs=pairs) == _recorder_bytes(rec)


def test_a_hundred_robots_for_ten_seconds_fit_at_full_rate():
    built = _team(100, 10.0)
    agents = built.agents
    counts = [len(a.controller.channel_names) for a in agents]
    every, pairs, size, full = Recording().resolve(agents, counts, built.config.n_steps + 1, 3, 0)
    assert (every, pairs) == (1, False) and size == full < 1e9
    # every pair's series would not fit: that is why large teams record per robot
    assert record_bytes(agents, counts, built.config.n_steps + 1, 3, 0, pairs=True) > 0.8e9


def test_decimated_record_keeps_every_kth_sample_and_the_last():
    built = _team(3, 0.05)
    full = simulate(built.agents, built.config, world=built.world)
    built = _team(3, 0.05)
    thin = simulate(built.agents, built.config, world=built.world, recording=Recording(every=7))
    assert thin.record_every == 7 and full.record_every == 1
    rows = list(range(0, 51, 7)) + [50]
    np.testing.assert_array_equal(thin.t, full.t[rows])
    for a, b in zip(full.agents, thin.agents, strict=True):
        np.testing.assert_array_equal(b.states, a.states[rows])
        np.testing.assert_array_equal(b.channels, a.channels[rows])
    np.testing.assert_array_equal(thin.distances, full.distances[rows])
    # the closest approach over every sample is kept exactly, though most samples are not recorded
    k = int(np.argmin(full.distances.min(axis=1)))
    assert thin.closest is not None and thin.closest.surface_m == full.distances[k].min() and thin.closest.t_surface_s == full.t[k]
    assert thin.closest.centre_m == full.centre_distances.min()


def test_a_record_that_does_not_fit_is_decimated_and_says_so():
    built = _team(3, 0.05)
    budget = 0.3 * record_bytes(built.agents, [len(a.controller.channel_names) for a in built.agents], 51, 3, 0, pairs=True)
    result = simulate(built.agents, built.config, world=built.world, recording=Recording(budget_bytes=budget))
    assert result.record_every == 4
    assert any("recording every 4th sample" in e for e in result.events)
    with pytest.raises(InputError, match="record_every"):
        Recording(every=0)


def test_large_teams_record_each_robots_nearest_robot():
    n = PAIR_SERIES_MAX_AGENTS + 2
    box = ["generator.box_m=[12.0, 12.0, 2.0]", "generator.box_origin_m=[-6.0, -6.0, 0.5]"]  # some robots near others, some alone
    built = _team(n, 0.02, *box, scenario="random-encounters")
    culled = simulate(built.agents, built.config, world=built.world)
    built = _team(n, 0.02, *box, scenario="random-encounters")
    full = simulate(built.agents, built.config, world=built.world, recording=Recording(pairs=True), cull=False)
    assert not culled.pair_series and culled.pairs == () and culled.distances.shape == (21, 0)
    assert math.isfinite(culled.cull_range_m)
    for a, b in zip(full.agents, culled.agents, strict=True):
        np.testing.assert_array_equal(a.states, b.states)
    # per robot: the minimum over its pairs of the full record, where that is within range; inf beyond
    d = np.full((full.n_samples, n, n), np.inf)
    for p, (i, j) in enumerate(full.pairs):
        d[:, i, j] = d[:, j, i] = full.distances[:, p]
    nearest = d.min(axis=2)
    within = nearest < culled.cull_range_m
    assert within.any() and (~within).any()
    np.testing.assert_array_equal(culled.nearest_distances[within], nearest[within])
    np.testing.assert_array_equal(culled.nearest_robot[within], d.argmin(axis=2)[within])
    assert np.all(culled.nearest_distances[~within] >= culled.cull_range_m)
    assert culled.closest is not None and culled.closest.surface_m == full.distances.min()
    # who each robot's term measured
    assert culled.yielded_to.shape == (21, n) and np.any(culled.yielded_to >= 0)
