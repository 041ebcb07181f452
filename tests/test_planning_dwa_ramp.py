"""DWA's ramped rollouts (``n_ramp_v``): targets beyond the dynamic window, approached at the
acceleration limits, so a robot that has stopped can still find a way out."""
from __future__ import annotations

import numpy as np
import pytest

from forte_gym.mapping.grid import DEFAULT_GRID as G
from forte_gym.planning.dwa import DWAParams, DWAPlanner, dynamic_window, ramp_rollouts, rollouts

TAU = 10


def test_ramp_rollout_kinematics_from_standstill():
    """From rest, the straight target v = 0.5 m/s is reached after 5 steps of acc_v * sim_dt =
    0.1 m/s: 2 s cover (0.1 + 0.2 + 0.3 + 0.4 + 16 * 0.5) * 0.1 = 0.9 m, and the command is the
    first step's 0.1 m/s, inside the dynamic window."""
    p = DWAParams(n_steps=20, n_ramp_v=6, n_ramp_omega=11)
    window = v_lo, v_hi, w_lo, w_hi = dynamic_window(0.0, 0.0, p)
    first, traj = ramp_rollouts(0.0, 0.0, window, p)
    straight = np.flatnonzero((np.abs(traj[:, -1, 1]) < 1e-9) & (traj[:, -1, 0] > 0.85))
    assert len(straight) == 1
    assert traj[straight[0], -1, 0] == pytest.approx(0.9)
    assert first[straight[0]] == pytest.approx([0.1, 0.0])
    assert ((first[:, 0] >= v_lo - 1e-12) & (first[:, 0] <= v_hi + 1e-12)).all()
    assert ((first[:, 1] >= w_lo - 1e-12) & (first[:, 1] <= w_hi + 1e-12)).all()
    # the 6 x 11 targets less those the constant lattice has: v in {0, 0.1} x |omega| <= 0.3
    assert len(first) == 6 * 11 - 2 * 3
    # a full turn-rate target ramps at acc_omega * sim_dt = 0.3 rad/s per step to 1.5 rad/s
    turn = np.flatnonzero(np.isclose(traj[:, 1, 2], 0.03) & np.isclose(traj[:, -1, 2], 0.03 * (1 + 2 + 3 + 4) + 1.5 * 0.1 * 16))
    assert len(turn) >= 1


def test_ramp_rollouts_off_by_default_and_validated():
    p = DWAParams()
    assert p.n_ramp_v == 0 and p.ramp_when == "blocked"
    s0, _ = rollouts(0.3, dynamic_window(0.3, 0.0, p), p, 0.0)
    # "blocked": the candidates of a cycle are the lattice's until it is blocked; "always": joined
    s1, _ = rollouts(0.3, dynamic_window(0.3, 0.0, p), DWAParams(n_ramp_v=6), 0.0)
    s2, _ = rollouts(0.3, dynamic_window(0.3, 0.0, p), DWAParams(n_ramp_v=6, ramp_when="always"), 0.0)
    assert len(s1) == len(s0) < len(s2)
    for bad in (dict(n_ramp_v=-1), dict(n_ramp_omega=0), dict(ramp_when="sometimes")):
        with pytest.raises(ValueError):
            DWAParams(**bad)


def test_unblocked_cycle_is_the_lattices_own():
    """With ramp_when="blocked" a cycle whose lattice has an admissible rollout is unchanged:
    the same command, the same candidates, no escape."""
    f = np.zeros((TAU, 64, 64))
    f[:, 30:34, 40:44] = 1.0  # a walker standing off the path
    occ = np.zeros((64, 64))
    path = np.column_stack([np.linspace(0.0, 2.0, 21), np.zeros(21)])
    base = dict(n_steps=20, forecast_hold=True, forecast_extrapolate=True)
    plain = DWAPlanner(DWAParams(**base)).plan(occ, f, path, 0.2, 0.1)
    ramped = DWAPlanner(DWAParams(**base, n_ramp_v=6)).plan(occ, f, path, 0.2, 0.1)
    assert plain.status == ramped.status == "ok" and not ramped.escape
    assert (ramped.v, ramped.omega) == (plain.v, plain.omega)
    np.testing.assert_array_equal(ramped.samples, plain.samples)


def test_stopped_robot_escapes_a_head_on_walker_only_with_ramps():
    """A walker (0.2 m disc) comes head-on along the path at 1.2 m/s from 2.5 m; the robot
    stands. Every constant arc of the window (<= 0.1 m/s) stays within 0.2 m of the start and
    meets the walker's extrapolated path within 2 s: static_only. With ramped rollouts a
    turn-and-accelerate rollout is free of it at every time-matched step: ok."""
    f = np.zeros((TAU, 64, 64))
    c = G.cell_centers()
    for k in range(1, TAU + 1):
        f[k - 1][np.hypot(c[..., 0] - (2.5 - 0.12 * k), c[..., 1]) < 0.2] = 1
    occ = np.zeros((64, 64))
    path = np.column_stack([np.linspace(0.0, 2.0, 21), np.zeros(21)])
    base = dict(n_steps=20, forecast_hold=True, forecast_extrapolate=True)
    plain = DWAPlanner(DWAParams(**base)).plan(occ, f, path, 0.0, 0.0)
    ramped = DWAPlanner(DWAParams(**base, n_ramp_v=6)).plan(occ, f, path, 0.0, 0.0)
    assert plain.status == "static_only" and not plain.escape
    assert ramped.status == "ok" and ramped.escape
    assert len(ramped.samples) > len(plain.samples)
    traj = ramped.best_trajectory
    k = np.arange(1, 21)
    walker = np.column_stack([2.5 - 0.12 * k, np.zeros(20)])
    assert np.hypot(*(traj[1:, :2] - walker).T).min() > 0.2 + 0.18
    assert abs(traj[-1, 1]) > 0.3  # it left the walker's line
