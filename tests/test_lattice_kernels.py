"""The compiled kernels of the space-time lattice search (forte_gym.planning.lattice_kernels)
against their numpy references in forte_gym.planning.lattice, on random scenes and states:
the same numbers bit for bit (children, costs, hits and arrivals, cost to go, braking
foresight, the beam's selection, the distance transform) and the same plans."""
from __future__ import annotations

from functools import partial

import numpy as np
import pytest

from forte_gym.mapping.grid import DEFAULT_GRID, LOCAL_GRID, WIDE_GRID
from forte_gym.planning import lattice
from forte_gym.planning import lattice_kernels as kernels
from forte_gym.planning.lattice import (
    LatticeParams,
    LatticePlanner,
    braking_risk,
    braking_risk_compiled,
    commands,
    cost_to_go,
    cost_to_go_compiled,
    expand_segment,
    kernel_inputs,
    moving_clearance,
    select_beam,
    select_beam_compiled,
)
from forte_gym.planning.mppi import layer_clearance, truncate_path

TAU = 20


def discs(grid, centres: np.ndarray, radius: float = 0.25) -> np.ndarray:
    """(L, H, W) layers with a disc of each walker (L, P, 2) filled."""
    c = grid.cell_centers()
    d = np.hypot(c[None, None, ..., 0] - centres[:, :, None, None, 0], c[None, None, ..., 1] - centres[:, :, None, None, 1])
    return (d < radius).any(axis=1).astype(np.float64)


def walls(grid, half_width: float) -> np.ndarray:
    c = grid.cell_centers()
    return ((np.abs(c[..., 1]) > half_width) & (np.abs(c[..., 1]) < half_width + 0.2)).astype(np.float64)


def random_scene(rng: np.random.Generator, planner: LatticePlanner, forecast: bool = True, local_map: bool = True,
                 goal_near: bool = True):
    """A corridor with walkers (the forecast shows the walls too), a curved guidance path and a
    goal within reach or far: ``(search maps, guide, its arc lengths, goal_beyond, plan inputs)``."""
    p = planner.params
    half = rng.uniform(1.0, 2.0)
    start = np.column_stack([rng.uniform(0.3, 3.0, 4), rng.uniform(-1.0, 1.0, 4)])
    vel = rng.uniform(-1.0, 1.0, (4, 2))
    t = 0.1 * np.arange(1, TAU + 1)
    fc = np.clip(discs(WIDE_GRID, start[None] + t[:, None, None] * vel[None]) + walls(WIDE_GRID, half)[None], 0, 1)
    s = np.linspace(0.0, 1.0, 31)
    bend = rng.uniform(-0.8, 0.8)
    path = np.column_stack([3.0 * s, bend * s ** 2])
    goal = np.array([rng.uniform(0.6, 1.5), rng.uniform(-0.3, 0.3)]) if goal_near else np.array([8.0, 0.5])
    inputs = dict(o_t=walls(DEFAULT_GRID, half), forecast=fc if forecast else None, path=path, goal=goal,
                  local_map=walls(LOCAL_GRID, half) if local_map else None, forecast_grid=WIDE_GRID)
    sm, _ = planner.search_maps(inputs["o_t"], inputs["forecast"], path, goal, inputs["local_map"], WIDE_GRID)
    guide = truncate_path(path, p.path_horizon)
    s_guide = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(guide, axis=0).T))])
    goal_beyond = float(np.hypot(*(goal - guide[-1])))
    return sm, guide, s_guide, goal_beyond, inputs


def random_states(rng: np.random.Generator, n: int) -> np.ndarray:
    """States (n, 5) around the robot, headings past +-pi, a few off every grid, some repeated
    and some on the lattice's cell boundaries (ties in the sorts and the keys)."""
    X = np.column_stack([rng.uniform(-0.5, 2.5, n), rng.uniform(-1.5, 1.5, n), rng.uniform(-4.0, 4.0, n),
                         rng.uniform(-0.15, 0.5, n), rng.uniform(-1.5, 1.5, n)])
    X[:3, :2] = [[12.0, 0.0], [-9.0, 7.0], [0.5, -11.0]]
    X[3:n // 4] = np.round(X[3:n // 4] / 0.05) * 0.05  # on the lattice's nodes
    X[n // 4:n // 4 + n // 8] = X[: n // 8]  # duplicates
    X[-5:, 3:] = 0.0  # at rest
    return X


def test_expand_kernel_equals_the_numpy_reference():
    """Children, time so far, forecast and static hits and arrivals of random beams, every
    segment, with and without a forecast, the local map and a goal within reach."""
    rng = np.random.default_rng(0)
    arrived = hits = 0
    for forecast, local_map, goal_near in [(True, True, True), (True, False, True), (False, True, False),
                                           (True, True, False)]:
        planner = LatticePlanner(LatticeParams())
        p = planner.params
        sm, *_ = random_scene(rng, planner, forecast, local_map, goal_near)
        ki, cmds = kernel_inputs(sm, p), commands(p)
        for layer in range(p.n_steps // p.segment_steps):
            X, g = random_states(rng, 64), rng.uniform(0.0, 30.0, 64)
            ref = expand_segment(X, g, layer, sm, cmds, p)
            out = planner._expand(X, g, layer, sm, cmds, ki)
            for a, b in zip(ref, out):
                assert a.shape == b.shape and a.dtype == b.dtype
                np.testing.assert_array_equal(a, b)
            arrived += (ref[5] >= 0).sum()
            hits += ref[3].sum() + ref[4].sum()
    assert arrived > 0 and hits > 0  # the inputs reach the goal and the maps


def test_cost_to_go_and_braking_kernels_equal_the_numpy_references():
    rng = np.random.default_rng(1)
    planner = LatticePlanner(LatticeParams())
    p = planner.params
    risky = 0
    for _ in range(4):
        sm, guide, s_guide, goal_beyond, _ = random_scene(rng, planner)
        ki = kernel_inputs(sm, p)
        X = random_states(rng, 500)
        np.testing.assert_array_equal(cost_to_go_compiled(X, sm, guide, s_guide, goal_beyond, p),
                                      cost_to_go(X, sm, guide, s_guide, goal_beyond, p))
        for k in (1, 5, 10, 20, 24, 25):
            for Xk in (X, X[:1], X[:2], X[-5:]):
                ref = braking_risk(Xk, k, sm, p)
                np.testing.assert_array_equal(braking_risk_compiled(Xk, k, sm, p, ki), ref)
                risky += (ref > 0).sum()
    assert risky > 0


@pytest.mark.parametrize("beam_width, greedy_share", [(192, 0.5), (40, 0.25), (16, 1.0), (1000, 0.5)])
def test_select_beam_kernels_equal_the_numpy_reference(beam_width, greedy_share):
    """The same states in the same order, with and without the braking foresight; f with ties."""
    rng = np.random.default_rng(2)
    planner = LatticePlanner(LatticeParams(beam_width=beam_width, greedy_share=greedy_share))
    p = planner.params
    sm, *_ = random_scene(rng, planner)
    ki = kernel_inputs(sm, p)
    for _ in range(3):
        X = random_states(rng, 3000)
        f = np.round(rng.uniform(0.0, 10.0, len(X)), 1)  # many equal f
        np.testing.assert_array_equal(select_beam_compiled(X, f, p), select_beam(X, f, p))
        ref = select_beam(X, f, p, partial(braking_risk, k=10, sm=sm, p=p))
        out = select_beam_compiled(X, f, p, partial(braking_risk_compiled, k=10, sm=sm, p=p, ki=ki))
        np.testing.assert_array_equal(out, ref)
        assert len(out) == min(beam_width, len(np.unique(lattice.lattice_keys(X, p))))


def test_distance_transform_kernel_equals_scipy():
    """``kernels.layer_clearance`` is ``mppi.layer_clearance`` (scipy's exact transform) bit for
    bit: empty, full and sparse layers, odd shapes; and so the moving clearance."""
    rng = np.random.default_rng(3)
    for _ in range(60):
        L, H, W = rng.integers(1, 8), rng.integers(1, 70), rng.integers(1, 70)
        occ = rng.random((L, H, W)) < rng.choice([0.001, 0.01, 0.1, 0.6, 1.0])
        occ[rng.random(L) < 0.3] = False
        np.testing.assert_array_equal(kernels.layer_clearance(occ, 0.1), layer_clearance(occ, 0.1))
    planner = LatticePlanner(LatticeParams())
    sm, *_ = random_scene(rng, planner)
    maps = sm.maps
    moving = moving_clearance(maps)
    assert np.isfinite(moving).any() and (moving > 0).any()
    static = lattice.crop_to_window(maps.static_clearance <= 0.0, maps.static_grid, maps.forecast_grid)
    from scipy import ndimage

    occ = (maps.forecast_clearance <= 0.0) & ~ndimage.binary_dilation(static, iterations=1)[None]
    np.testing.assert_array_equal(moving, layer_clearance(occ, maps.forecast_grid.resolution))


def numpy_plan(monkeypatch, planner: LatticePlanner, *args, **kwargs):
    """The plan with every compiled piece replaced by its numpy reference."""
    with monkeypatch.context() as m:
        m.setattr(LatticePlanner, "_expand", lambda self, X, g, layer, sm, cmds, ki:
                  expand_segment(X, g, layer, sm, cmds, self.params))
        m.setattr(lattice, "cost_to_go_compiled", cost_to_go)
        m.setattr(lattice, "select_beam_compiled", select_beam)
        m.setattr(lattice, "braking_risk_compiled", lambda X, k, sm, p, ki: braking_risk(X, k, sm, p))
        m.setattr(kernels, "layer_clearance", layer_clearance)
        return planner.plan(*args, **kwargs)


def test_plans_equal_the_numpy_search(monkeypatch):
    """Whole cycles: the same command, plan, cost, status and expansions as the search on the
    numpy pieces, in crowded scenes with walls, the goal near or far, and without a forecast."""
    rng = np.random.default_rng(4)
    statuses = set()
    for i in range(6):
        planner = LatticePlanner(LatticeParams())
        *_, inp = random_scene(rng, planner, forecast=i != 5, goal_near=i % 2 == 0)
        v, w = rng.uniform(0.0, 0.5), rng.uniform(-1.0, 1.0)
        args = (inp["o_t"], inp["forecast"], inp["path"], v, w)
        kwargs = dict(local_map=inp["local_map"], forecast_grid=inp["forecast_grid"], goal=inp["goal"])
        ref = numpy_plan(monkeypatch, planner, *args, **kwargs)
        out = planner.plan(*args, **kwargs)
        assert (out.v, out.omega, out.status, out.cost, out.n_expanded, out.layers_beyond) == \
            (ref.v, ref.omega, ref.status, ref.cost, ref.n_expanded, ref.layers_beyond)
        np.testing.assert_array_equal(out.controls, ref.controls)
        np.testing.assert_array_equal(out.trajectory, ref.trajectory)
        statuses.add(out.status)
    assert len(statuses) > 1
