"""The forecast samples read as hypotheses: per-sample collision checks and DWA's chance constraint."""
from __future__ import annotations

import numpy as np
import pytest

from forte_gym.mapping.grid import DEFAULT_GRID as G
from forte_gym.planning.dwa import (
    DWAParams,
    DWAPlanner,
    forecast_check,
    hypothesis_check,
)
from forte_gym.planning.forecast import FORECAST_SAMPLES
from forte_gym.planning.grid_search import obstacle_clearance
from forte_gym.planning.hypotheses import (
    disc_offsets,
    hypothesis_hits,
    inflated_hypotheses,
    pack_layers,
)

TAU = 10
R_F = 0.18 + 0.1 + 0.05  # robot radius + the FORTE forecast margin + half a cell


def straight_path(length: float = 2.0) -> np.ndarray:
    return np.column_stack([np.linspace(0.0, length, 21), np.zeros(21)])


def walker(f: np.ndarray, x: float, y: float, r: float = 0.2) -> np.ndarray:
    """A disc of radius ``r`` at (x, y) in every layer of ``f`` (tau, H, W), in place."""
    c = G.cell_centers()
    f[:, np.hypot(c[..., 0] - x, c[..., 1] - y) < r] = 1.0
    return f


def test_packed_dilation_is_the_clearance_test_of_each_hypothesis():
    """Bit j of the packed footprint is exactly 'closer than r_f to an occupied cell of
    hypothesis j' (the EDT clearance test of the planners' forecast check), per layer."""
    rng = np.random.default_rng(0)
    occ = rng.random((11, 3, 64, 64)) < 0.01  # 11 hypotheses: the packing needs 16 bits
    packed = inflated_hypotheses(occ, R_F, G.resolution)
    assert packed.dtype == np.uint16 and packed.shape == (3, 64, 64)
    for j in range(11):
        for k in range(3):
            want = obstacle_clearance(occ[j, k], G.resolution) < R_F
            assert np.array_equal((packed[k] >> j) & 1 == 1, want)
    assert len(disc_offsets(0.05, 0.1)) == 1  # a radius below one cell: the cell itself
    assert pack_layers(np.ones((8, 1, 2, 2), bool)).max() == 255


def test_hypothesis_hits_count_a_sample_once_and_only_at_its_time():
    """Sample 1 of 3 holds a walker at 1 m ahead in layer 5 only: the straight 0.2 m/s line reaches
    1 m at step 5 and meets it, in no other sample; a line that passes there at another time
    (0.1 m/s, at 1 m at step 10) meets nothing; one off the grid meets nothing."""
    occ = np.zeros((3, TAU, 64, 64), bool)
    c = G.cell_centers()
    occ[1, 4][np.hypot(c[..., 0] - 1.0, c[..., 1]) < 0.15] = True  # layer index 4 = step 5
    packed = inflated_hypotheses(occ, R_F, G.resolution)
    steps = np.arange(1, TAU + 1) * 0.1
    pts = np.stack([np.column_stack([2.0 * steps, np.zeros(TAU)]),
                    np.column_stack([1.0 * steps, np.zeros(TAU)]),
                    np.column_stack([-1.0 - steps, np.zeros(TAU)])])  # behind the forward grid
    hits = hypothesis_hits(pts, np.arange(TAU), packed, 3, G)
    assert hits.tolist() == [[False, True, False], [False, False, False], [False, False, False]]


def test_dwa_chance_constraint_admits_what_few_samples_block():
    """A walker straight ahead in 1 of 8 samples: its per-cell max blocks the straight line; read as
    hypotheses the straight line collides with probability 1/8, admissible at alpha = 0.25 and
    not at alpha = 0 (which is the max aggregate's check)."""
    samples = np.zeros((8, TAU, 64, 64), np.float32)
    walker(samples[3], 0.9, 0.0)
    agg = samples.max(axis=0)
    occ = np.zeros((64, 64))
    base = dict(forecast={"margin": 0.1}, n_steps=TAU)
    plain = DWAPlanner(DWAParams(**base)).plan(occ, agg, straight_path(), 0.5, 0.0)
    loose = DWAPlanner(DWAParams(**base, chance_alpha=0.25)).plan(occ, agg, straight_path(), 0.5, 0.0,
                                                                  forecast_samples=samples)
    strict = DWAPlanner(DWAParams(**base, chance_alpha=0.0)).plan(occ, agg, straight_path(), 0.5, 0.0,
                                                                  forecast_samples=samples)
    straight = [i for i, (v, w) in enumerate(plain.samples) if abs(w) < 1e-9 and v >= 0.5 - 1e-9]
    assert straight and not plain.admissible[straight].any()
    p_col = loose.cost_terms["collision_prob"]
    assert p_col[straight] == pytest.approx(1 / 8)
    assert loose.admissible[straight].all() and loose.status == "ok"
    assert np.array_equal(strict.admissible, plain.admissible)  # alpha = 0: the max's check
    assert not strict.admissible[straight].any()
    # without samples the chance-constrained planner is the aggregate's planner
    alone = DWAPlanner(DWAParams(**base, chance_alpha=0.25)).plan(occ, agg, straight_path(), 0.5, 0.0)
    assert (alone.v, alone.omega) == (plain.v, plain.omega) and np.array_equal(alone.admissible, plain.admissible)


def test_alpha_zero_admits_exactly_what_the_max_aggregate_admits():
    """On random sample stacks the per-sample check at alpha = 0 agrees rollout by rollout with
    the max aggregate's forecast check (held and extrapolated past the horizon as well)."""
    rng = np.random.default_rng(1)
    p = DWAParams(forecast={"margin": 0.1, "beyond_horizon": "extrapolate"}, n_steps=20, chance_alpha=0.0)
    planner = DWAPlanner(p)
    for _ in range(3):
        samples = np.zeros((8, TAU, 64, 64), np.float32)
        for j in range(8):
            for _ in range(2):
                walker(samples[j], rng.uniform(0.5, 2.5), rng.uniform(-1.5, 1.5), 0.15)
        agg = samples.max(axis=0)
        res = planner.plan(np.zeros((64, 64)), agg, straight_path(), 0.4, 0.0, forecast_samples=samples)
        pts = res.trajectories[:, 1:, :2]
        any_hit = hypothesis_check(pts, samples, p).hits.any(axis=1)
        assert np.array_equal(any_hit, forecast_check(pts, agg, p).hit)


def test_dwa_without_a_free_rollout_takes_the_fewest_colliding_samples():
    """Two walkers come head-on at 1.5 m/s, 0.45 m left and right of the line: six samples draw the
    left one, two the right one, and every rollout (braking included) meets one of them. At
    alpha = 0.1 none is admissible (status static_only) and the rollout taken meets the right
    one, 2 of 8 samples; the max aggregate's planner (least penetration) takes one that meets 6."""
    c = G.cell_centers()
    samples = np.zeros((8, TAU, 64, 64), np.float32)
    for k in range(1, TAU + 1):
        for j in range(8):
            y = 0.45 if j < 6 else -0.45
            samples[j, k - 1][np.hypot(c[..., 0] - (1.3 - 0.15 * k), c[..., 1] - y) < 0.2] = 1
    occ, agg = np.zeros((64, 64)), samples.max(axis=0)
    res = DWAPlanner(DWAParams(forecast={"margin": 0.1}, chance_alpha=0.1)).plan(
        occ, agg, straight_path(), 0.5, 0.0, forecast_samples=samples)
    p_col = res.cost_terms["collision_prob"]
    assert res.status == "static_only" and sorted(set(p_col.round(3))) == [0.25, 0.75]
    assert p_col[res.best_index] == pytest.approx(0.25) and res.omega < 0.0  # away from the likelier walker
    plain = DWAPlanner(DWAParams(forecast={"margin": 0.1})).plan(occ, agg, straight_path(), 0.5, 0.0)
    assert plain.status == "static_only" and p_col[plain.best_index] == pytest.approx(0.75)
    with pytest.raises(ValueError, match="chance_alpha"):
        DWAParams(chance_alpha=1.0)
    with pytest.raises(ValueError, match="samples"):
        hypothesis_check(np.zeros((2, 3, 2)), np.zeros((TAU, 64, 64)), DWAParams())


def test_forte_hands_the_samples_to_a_chance_constrained_dwa():
    """forte-dwa with dwa.chance_alpha: the LDM keeps its N_s samples and the policy brings them
    into the current frame for DWA (one (N_s, tau, H, W) stack, the aggregate its per-cell max up
    to the transform's interpolation); a deterministic predictor has none and drives as without
    the switch."""
    import gymnasium as gym

    from policies import make_policy
    from policies.forte import FORTE_CHANCE_ALPHA

    env = gym.make("ForteScenario1-v0", max_episode_steps=3)
    chance = {"dwa": {"chance_alpha": 0.25}}
    pol = make_policy("forte-dwa", predictor="ldm", n_samples=2, **chance).attach_env(env)
    assert pol._states[0].predictor.keep_samples and FORECAST_SAMPLES in pol._states[0].local.reads
    off = {"dwa": {"chance_alpha": None}}
    st_off = make_policy("forte-dwa", predictor="ldm", n_samples=2, **off)._states[0]
    assert not st_off.predictor.keep_samples and not st_off.reads
    assert make_policy("forte-dwa").config.planners["dwa"]["chance_alpha"] == FORTE_CHANCE_ALPHA  # FORTE's default
    obs, _ = env.reset(seed=0)
    seen = []
    orig = DWAPlanner.plan

    def spy(self, *a, **kw):
        seen.append(kw.get("forecast_samples"))
        return orig(self, *a, **kw)

    DWAPlanner.plan = spy
    try:
        for _ in range(2):
            pol.predict(obs)
        rec = pol.last_records[0]
        assert seen[-1].shape == (2, TAU, 64, 64)
        assert np.abs(seen[-1].max(axis=0) - rec.forecast).max() < 0.05
        a_cv = make_policy("forte-dwa", predictor="cv-track", **chance).attach_env(env)
        b_cv = make_policy("forte-dwa", predictor="cv-track", **off).attach_env(env)
        seen.clear()
        for _ in range(3):
            act_a, _ = a_cv.predict(obs)
            act_b, _ = b_cv.predict(obs)
            assert np.array_equal(act_a, act_b)
            obs, *_ = env.step(act_a)
        assert all(s is None for s in seen)
    finally:
        DWAPlanner.plan = orig
