"""The exact ergodic rate against published values, quadrature, closed forms and Monte Carlo."""

import numpy as np
import pytest
from scipy import integrate, special, stats

from uavplan.model.rate import ergodic_rate, ergodic_rate_mc, scaled_expn
from uavplan.units import db_to_lin

# docs/MODEL.md §2 reference values (bit/s/Hz).
REFERENCE = [
    (31.3, 0.0, 0.9890961515), (31.3, 10.0, 3.4223610457), (31.3, 20.0, 6.6137943380),
    (31.3, 30.0, 9.9219516220), (31.3, 40.0, 13.2424948357),
    (0.0, 0.0, 0.8603473823), (0.0, 10.0, 2.9065148084), (0.0, 30.0, 9.1436194910),
]
TOL_REF_BPS_HZ = 1e-6
TOL_QUAD_BPS_HZ = 1e-7


@pytest.mark.parametrize("k, snr_db, expected", REFERENCE)
def test_reference_values(k, snr_db, expected):
    assert ergodic_rate(db_to_lin(snr_db), k) == pytest.approx(expected, abs=TOL_REF_BPS_HZ)


def _quadrature_rate(snr: float, k: float) -> float:
    """E[log2(1+snr*X)] with 2(1+K)X ~ ncx2(2, 2K), by adaptive quadrature of the density."""
    scale = 2.0 * (1.0 + k)
    if k == 0:
        pdf = lambda x: np.exp(-x)  # noqa: E731  (exponential fading power)
    else:
        pdf = lambda x: scale * stats.ncx2.pdf(scale * x, 2, 2 * k)  # noqa: E731
    mean_sd = 1.0 + 6.0 * np.sqrt((1 + 2 * k) / (1 + k) ** 2)
    f = lambda x: np.log2(1.0 + snr * x) * pdf(x)  # noqa: E731
    a = integrate.quad(f, 0.0, mean_sd, limit=400, epsabs=1e-13)[0]
    b = integrate.quad(f, mean_sd, np.inf, limit=400, epsabs=1e-13)[0]
    return a + b


@pytest.mark.parametrize("k", [0.0, 0.5, 3.0, 10.0, 31.3, 100.0])
@pytest.mark.parametrize("snr_db", [-20.0, -5.0, 0.0, 7.0, 15.0, 30.0, 45.0])
def test_matches_quadrature(k, snr_db):
    snr = db_to_lin(snr_db)
    assert ergodic_rate(snr, k) == pytest.approx(_quadrature_rate(snr, k), abs=TOL_QUAD_BPS_HZ, rel=1e-9)


def test_rayleigh_closed_form():
    # K = 0: R = log2(e) * exp(1/snr) * E1(1/snr)  (Lee 1990).
    snr = db_to_lin(np.linspace(-25, 50, 41))  # exp(1/snr) stays finite down to -28 dB
    closed = special.exp1(1 / snr) * np.exp(1 / snr) / np.log(2)
    np.testing.assert_allclose(ergodic_rate(snr, 0.0), closed, rtol=1e-10)


def test_limits():
    # No fading (K -> inf) gives log2(1 + snr); low SNR gives log2(e)*snr.
    assert ergodic_rate(db_to_lin(20.0), 5000.0) == pytest.approx(np.log2(101.0), abs=2e-3)
    tiny = 1e-6
    assert ergodic_rate(tiny, 31.3) == pytest.approx(tiny / np.log(2), rel=1e-5)
    assert ergodic_rate(0.0, 31.3) == 0.0
    # an SNR so small that (1+K)/snr overflows: 0, the limit, one point or many (not NaN, not an OverflowError)
    assert ergodic_rate(5e-324, 31.3) == 0.0
    np.testing.assert_array_equal(ergodic_rate(np.array([5e-324, 0.0, 5e-324, 1e-300, 1e-300]), 31.3)[:3], 0.0)


def test_monte_carlo_within_four_standard_errors():
    snr = db_to_lin(np.array([0.0, 10.0, 20.0, 30.0]))
    for k in (0.0, 10.0, 31.3):
        mean, se = ergodic_rate_mc(snr, k, rounds=200_000, rng=12345)
        assert np.all(np.abs(mean - ergodic_rate(snr, k)) < 4 * se), (k, mean, ergodic_rate(snr, k), se)


def test_increasing_and_concave_in_snr():
    # Theorem 1: strictly increasing and strictly concave in the linear average SNR.
    snr = np.linspace(0.01, 3000, 4001)
    r = ergodic_rate(snr, 31.3)
    assert np.all(np.diff(r) > 0)
    assert np.all(np.diff(r, 2) < 0)


@pytest.mark.parametrize("one_at_a_time", [False, True], ids=["arrays", "floats"])
def test_scaled_expn_against_scipy_where_scipy_is_accurate(one_at_a_time):
    x = np.array([0.05, 0.7, 1.0, 1.3, 4.0, 25.0, 59.5, 60.0, 61.0, 90.0, 300.0])
    ours = np.array([scaled_expn(60, v) for v in x]) if one_at_a_time else scaled_expn(60, x)
    n = np.arange(1, 61)
    ref = special.expn(n[None, :], x[:, None]) * np.exp(x[:, None])
    np.testing.assert_allclose(ours, ref, rtol=1e-12)


def test_scaled_expn_far_beyond_exp_overflow():
    # exp(x) overflows above ~709; asymptotically exp(x) E_n(x) ~ 1/(x+n) (1 + n/(x+n)^2 ...).
    x = np.array([1e3, 1e5])
    ours = scaled_expn(3, x)
    for j, n in enumerate((1, 2, 3)):
        asym = 1.0 / (x + n) * (1 + n / (x + n) ** 2)
        np.testing.assert_allclose(ours[:, j], asym, rtol=1e-6)


def test_shape_preserved():
    snr = np.full((2, 3), 100.0)
    assert ergodic_rate(snr, 31.3).shape == (2, 3)
