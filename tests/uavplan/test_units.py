import numpy as np
import pytest

from uavplan.units import db_to_lin, dbm_to_w, lin_to_db, w_to_dbm


def test_known_values():
    assert dbm_to_w(30.0) == pytest.approx(1.0)
    assert dbm_to_w(0.0) == pytest.approx(1e-3)
    assert w_to_dbm(1e-3) == pytest.approx(0.0)
    assert db_to_lin(10.0) == pytest.approx(10.0)
    assert db_to_lin(3.0) == pytest.approx(1.99526231, rel=1e-8)
    assert lin_to_db(100.0) == pytest.approx(20.0)


def test_round_trip_arrays():
    x = np.linspace(-150, 60, 101)
    np.testing.assert_allclose(w_to_dbm(dbm_to_w(x)), x, atol=1e-12)
    np.testing.assert_allclose(lin_to_db(db_to_lin(x)), x, atol=1e-12)


def test_zero_power_is_minus_infinity_without_warning():
    assert w_to_dbm(0.0) == -np.inf
