"""Calibration of occupancy forecasts (forte_gym.metrics.calibration) on known answers."""
from __future__ import annotations

import numpy as np
import pytest

from forte_gym.metrics.calibration import (
    Calibrator,
    ReliabilityStats,
    brier_score,
    fit_isotonic,
    fit_temperature,
    from_stats,
)


def _sigmoid(z):
    return 1.0 / (1.0 + np.exp(-z))


def _logit(p):
    return np.log(p) - np.log1p(-p)


def _overconfident(n: int = 200_000, seed: int = 0):
    """True frequencies f, 0/1 truth drawn from them, and a forecast twice as confident as f
    on the logit scale (p = sigmoid(2 logit f))."""
    rng = np.random.default_rng(seed)
    f = rng.uniform(0.03, 0.97, n)
    y = rng.random(n) < f
    return f, y, _sigmoid(2.0 * _logit(f))


def test_temperature_maps_a_twice_as_confident_forecast_back():
    f, y, p = _overconfident()
    cal = fit_temperature(p, y)
    assert cal.temperature == pytest.approx(2.0, rel=0.05)
    back = cal(p)
    assert np.max(np.abs(back - f)) < 0.03
    assert brier_score(back, y) < brier_score(p, y)


def test_isotonic_maps_a_forecast_to_its_frequencies():
    rng = np.random.default_rng(1)
    p = rng.uniform(0, 1, 200_000)
    y = rng.random(p.size) < p / 2  # occupied half as often as forecast
    cal = fit_isotonic(p, y)
    assert np.all(np.diff(cal.ys) >= 0)  # monotone
    for q in (0.2, 0.5, 0.8):
        assert cal(np.array([q]))[0] == pytest.approx(q / 2, abs=0.02)
    f, y2, p2 = _overconfident(seed=2)
    assert np.mean(np.abs(fit_isotonic(p2, y2)(p2) - f)) < 0.02


def test_reliability_stats_brier_and_curve_are_exact():
    rng = np.random.default_rng(3)
    p = rng.random((4, 8, 8)).astype(np.float32)
    y = rng.random((4, 8, 8)) < p
    st = ReliabilityStats(4, n_bins=10)
    st.update(p, y)
    st.update(p[::-1].copy(), y[::-1].copy())
    both_p, both_y = np.concatenate([p, p[::-1]]), np.concatenate([y, y[::-1]])
    assert st.brier() == pytest.approx(brier_score(both_p, both_y), abs=1e-9)
    assert st.brier(0) == pytest.approx(brier_score(np.stack([p[0], p[3]]), np.stack([y[0], y[3]])), abs=1e-9)
    mp, fr, c = st.curve()
    assert c.sum() == both_p.size and np.all((mp >= 0) & (mp <= 1))
    # a forecast that is always right has Brier 0 and ECE 0
    sure = ReliabilityStats(1)
    sure.update(y[:1].astype(float), y[:1])
    assert sure.brier() == 0 and sure.ece() == 0


def test_calibrators_fitted_from_bins_match_the_raw_fit(tmp_path):
    f, y, p = _overconfident(n=100_000, seed=4)
    st = ReliabilityStats(1, n_bins=50)
    st.update(p[None], y[None])
    t_raw, t_bins = fit_temperature(p, y).temperature, from_stats(st, "temperature").temperature
    assert t_bins == pytest.approx(t_raw, rel=0.03)
    iso = from_stats(st, "isotonic")
    assert np.mean(np.abs(iso(p) - f)) < 0.02
    path = iso.save(tmp_path / "cal.json")
    assert Calibrator.load(path) == iso
    with pytest.raises(ValueError, match="method"):
        Calibrator("platt")
    with pytest.raises(ValueError, match="method"):
        from_stats(st, "platt")


def test_the_policy_hands_the_planners_the_calibrated_forecast(tmp_path):
    import gymnasium as gym

    import forte_gym  # noqa: F401
    from forte_gym.config import ConfigError
    from policies import make_policy

    # a calibrator that maps every probability to 0: the planners then see an empty forecast
    zero = Calibrator("isotonic", xs=(0.0, 1.0), ys=(0.0, 0.0)).save(tmp_path / "zero.json")
    env = gym.make("ForteCorridor-v0")
    obs, _ = env.reset(seed=0)
    for _ in range(3):
        obs, *_ = env.step(np.zeros(2, dtype=np.float32))
    seen = {}
    for cal in ("", str(zero)):
        pol = make_policy("forte-dwa", predictor="copy-last", forecast_calibration=cal).attach_env(env)
        pol.predict(obs)
        seen[cal] = pol._state(0).forecast.probs
    assert seen[""].max() > 0.5 and seen[str(zero)].max() == 0.0
    with pytest.raises(ConfigError, match="forecast_calibration"):
        make_policy("forte-dwa", predictor="copy-last", forecast_calibration=str(tmp_path / "missing.json"))
    env.close()
