"""Link budget against hand-computed dB budgets (independent of the code's formula path)."""

import math

import numpy as np
import pytest

from uavplan.model.channel import link_model
from uavplan.model.scenario import PRESETS

NO_SHADOW = PRESETS["paper"].replace(**{"channel.shadowing_std_db": 0.0})
TOL_DB = 1e-9


def _budget_db(tx_dbm, g_tx, g_rx, d_m, noise_dbm=-107.0, a0=116.7, d0=2600.0, exp=1.5):
    return tx_dbm + g_tx + g_rx - (a0 + 10 * exp * math.log10(d_m / d0)) - noise_dbm


def _db(x):
    return 10 * math.log10(x)


def test_access_snr_matches_db_budget():
    m = link_model(NO_SHADOW)
    pos = m.ship_m + np.array([3000.0, -4000.0, 2590.0])  # d = sqrt(3^2+4^2+2.59^2) km
    d = math.sqrt(3000 ** 2 + 4000 ** 2 + 2590 ** 2)
    snr = m.snr(pos, np.full(m.slots, 1.0))  # 1 W = 30 dBm
    for k in range(m.slots):
        assert _db(snr[k]) == pytest.approx(_budget_db(30.0, 8.0, 8.0, d), abs=TOL_DB)
    # At the reference distance with 30 dBm: 30 + 16 - 116.7 + 107 = 36.3 dB.
    at_ref = m.ship_m + np.array([0.0, 0.0, 2600.0])
    assert _db(m.snr(at_ref, np.ones(m.slots))[0]) == pytest.approx(36.3, abs=TOL_DB)


def test_backhaul_and_interference_match_db_budget():
    m = link_model(NO_SHADOW)
    pos = np.tile([30_000.0, 2_000.0, 3_000.0], (m.slots, 1))
    d_sa = math.dist(pos[0], (0.0, 0.0, 100.0))
    assert _db(m.backhaul_snr(pos)[0]) == pytest.approx(_budget_db(40.0, 12.0, 8.0, d_sa), abs=TOL_DB)
    power_w = np.full(m.slots, 0.5)
    interf_w = m.interference_w(pos, power_w)
    for k in range(m.slots):
        d_aj = math.dist(pos[k], m.satellite_m[k, 0])
        # Interference is a power: P + G_a + G_j - L (no noise term), docs/MODEL.md §1.
        expected_dbm = 10 * math.log10(500.0) + 8.0 + 30.0 - (116.7 + 15 * math.log10(d_aj / 2600.0))
        assert 10 * math.log10(interf_w[k, 0] * 1e3) == pytest.approx(expected_dbm, abs=TOL_DB)


def test_power_caps_are_where_the_constraints_become_equalities():
    m = link_model(PRESETS["paper"])
    pos = np.tile([40_000.0, 1_000.0, 2_800.0], (m.slots, 1))
    caps = m.power_caps_w(pos)
    np.testing.assert_allclose(m.snr(pos, caps["backhaul"]), m.backhaul_snr(pos), rtol=1e-12)
    np.testing.assert_allclose(m.interference_w(pos, caps["interference"])[:, 0], m.interference_limit_w, rtol=1e-12)


def test_geometry_of_the_preset():
    s = PRESETS["paper"]
    ship = s.ship_positions_m()
    assert ship.shape == (10, 3)
    np.testing.assert_allclose(ship[0], [50_000, 0, 10])
    np.testing.assert_allclose(ship[-1], [68_000, 0, 10])
    np.testing.assert_allclose(np.diff(ship[:, 0]), 2000.0)
    sat = s.satellite_positions_m()
    # c_j,t = c_i,t + (0, (-1)^t * 8000, 0) for t = 1..T
    for t in range(1, 11):
        np.testing.assert_allclose(sat[t - 1, 0], ship[t - 1] + [0, (-1) ** t * 8000, 0])


def test_random_users_are_at_the_stated_distance():
    s = PRESETS["paper"].replace(**{"satellite_users.pattern": "random", "solver.seed": 7})
    sat = s.satellite_positions_m()
    ship = s.ship_positions_m()
    np.testing.assert_allclose(np.linalg.norm((sat[:, 0] - ship)[:, :2], axis=1), 8000.0)
    assert np.std(sat[:, 0, 1]) > 100  # actually random


def test_shadowing_is_seeded_with_the_documented_stream():
    s = PRESETS["paper"].replace(**{"channel.shadowing_std_db": 2.0, "solver.seed": 3})
    m = link_model(s)
    m0 = link_model(s.replace(**{"channel.shadowing_std_db": 0.0}))
    rng = np.random.default_rng(3)
    x_access = 2.0 * rng.standard_normal(10)
    x_backhaul = 2.0 * rng.standard_normal(10)
    x_interf = 2.0 * rng.standard_normal((10, 1))
    np.testing.assert_allclose(10 * np.log10(m0.access_coef / m.access_coef), x_access, atol=1e-9)
    np.testing.assert_allclose(10 * np.log10(m0.backhaul_coef / m.backhaul_coef), x_backhaul, atol=1e-9)
    np.testing.assert_allclose(10 * np.log10(m0.interference_coef / m.interference_coef), x_interf, atol=1e-9)
