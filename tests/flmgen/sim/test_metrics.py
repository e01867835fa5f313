"""Run metrics (flmgen/sim/metrics.py) on synthetic signals with known answers."""

from __future__ import annotations

import numpy as np
import pytest

from flmgen.sim.metrics import decay_band, decay_time, decay_time_2pct, noise_floor, overshoot_pct, settling_time

T = np.arange(4001) / 500.0  # 8 s at the default record rate


def decaying(a=1e-3, tau=0.3, f=36.7):
    return a * np.exp(-T / tau) * np.sin(2 * np.pi * f * T)


def resonant_noise(rng, rms, f=36.7, zeta=0.05, fs=500.0):
    """Narrow-band noise: white noise through a lightly damped resonance (AR(2)), scaled to *rms*."""
    r = np.exp(-zeta * 2 * np.pi * f / fs)
    a1, a2 = 2 * r * np.cos(2 * np.pi * f / fs), -r * r
    w = rng.standard_normal(T.size + 2000)
    y = np.zeros_like(w)
    for k in range(2, w.size):
        y[k] = a1 * y[k - 1] + a2 * y[k - 2] + w[k]
    y = y[2000:]
    return rms * y / np.sqrt(np.mean(y**2))


@pytest.mark.parametrize("seed", range(4))
def test_noise_after_decay_is_not_vibration_white_noise(seed):
    a, tau, sigma = 1e-3, 0.3, 1e-5
    d = decaying(a, tau) + sigma * np.random.default_rng(seed).standard_normal(T.size)
    # The transient enters the 5-sigma band at tau ln(a / 5 sigma) = 0.90 s.
    true = tau * np.log(a / (5 * sigma))
    assert decay_time(T, d) == pytest.approx(true, abs=0.15)
    # The old 2 % band (20 um) is crossed by the 10 um noise until the end of the record.
    assert decay_time_2pct(T, d) > 7.0
    assert decay_band(d) == pytest.approx(5 * sigma, rel=0.1)


@pytest.mark.parametrize("seed", range(3))
def test_noise_after_decay_is_not_vibration_narrowband_noise(seed):
    a, tau, rms = 1e-3, 0.25, 1e-5
    d = decaying(a, tau) + resonant_noise(np.random.default_rng(seed), rms)
    true = tau * np.log(a / (5 * rms))
    new, old = decay_time(T, d), decay_time_2pct(T, d)
    assert new == pytest.approx(true, abs=0.25)
    assert old > 5.0  # 2 % = 20 um, crossed by the 10 um-rms noise late in the record


@pytest.mark.parametrize("tau", [0.2, 1.0, 1.5, 2.0])
def test_noise_free_decay_matches_the_2pct_envelope_time(tau):
    d = decaying(tau=tau, f=13.4)
    true = tau * np.log(50.0)
    assert decay_time(T, d) == pytest.approx(true, abs=0.05)
    assert decay_time(T, d) == decay_time_2pct(T, d)


def test_no_decay_within_the_run_is_inf():
    assert decay_time(T, decaying(tau=3.0)) == np.inf       # 2 % reached at 11.7 s > 8 s
    assert decay_time(T, 1e-3 * np.sin(2 * np.pi * 13.4 * T)) == np.inf  # undamped
    pure_noise = 1e-5 * np.random.default_rng(0).standard_normal(T.size)
    assert decay_time(T, pure_noise) == np.inf             # no transient above the floor
    assert decay_time(T, np.zeros_like(T)) == 0.0


def test_noise_floor_measures_the_tail_rms_and_steadiness():
    rng = np.random.default_rng(1)
    rms, steady = noise_floor(3e-6 * rng.standard_normal(T.size))
    assert rms == pytest.approx(3e-6, rel=0.05) and steady
    _, steady = noise_floor(np.exp(-T / 0.5))                # still decaying e^-2 within the tail
    assert not steady


def test_settling_and_overshoot_on_a_first_order_step():
    tau = 0.8
    y = 1.57 * (1 - np.exp(-T / tau))
    assert settling_time(T, y, 1.57) == pytest.approx(tau * np.log(50), abs=2e-3)
    assert overshoot_pct(y, 0.0, 1.57) == 0.0
    assert overshoot_pct(np.append(y, 1.57 * 1.1), 0.0, 1.57) == pytest.approx(10.0)
