"""The one home of unit conversions (dB, dBm, W, knots, mAh) and of ``log10`` for decibels.

Every other module calls these functions instead of writing ``10*log10`` itself, so a
unit mistake can only live in one place.  All functions accept scalars or numpy arrays
and return the same shape.
"""

from __future__ import annotations

import numpy as np

__all__ = ["db_to_lin", "lin_to_db", "dbm_to_w", "w_to_dbm", "DB_PER_DECADE", "M_S_PER_KNOT", "knots_to_m_s",
           "m_s_to_knots", "C_PER_MAH", "coulomb_to_mah", "mah_to_coulomb"]

DB_PER_DECADE = 10.0
"""Decibels per decade of a power ratio."""


def db_to_lin(value_db):
    """Power ratio in dB -> linear power ratio (``10**(dB/10)``)."""
    return np.power(10.0, np.asarray(value_db, dtype=float) / DB_PER_DECADE)


def lin_to_db(value_lin):
    """Linear power ratio -> dB.  Zero maps to ``-inf`` without a warning."""
    with np.errstate(divide="ignore"):
        return DB_PER_DECADE * np.log10(np.asarray(value_lin, dtype=float))


def dbm_to_w(power_dbm):
    """Power in dBm -> power in W."""
    return db_to_lin(np.asarray(power_dbm, dtype=float) - 30.0)


def w_to_dbm(power_w):
    """Power in W -> power in dBm.  Zero maps to ``-inf`` without a warning."""
    return lin_to_db(power_w) + 30.0


M_S_PER_KNOT = 1852.0 / 3600.0
"""One knot (international nautical mile per hour) in m/s."""


def knots_to_m_s(speed_kn):
    """Speed in knots -> m/s."""
    return np.asarray(speed_kn, dtype=float) * M_S_PER_KNOT if np.ndim(speed_kn) else float(speed_kn) * M_S_PER_KNOT


def m_s_to_knots(speed_m_s):
    """Speed in m/s -> knots."""
    return np.asarray(speed_m_s, dtype=float) / M_S_PER_KNOT if np.ndim(speed_m_s) else float(speed_m_s) / M_S_PER_KNOT


C_PER_MAH = 3.6
"""One milliampere-hour in coulombs (ampere-seconds): 1e-3 A x 3600 s."""


def coulomb_to_mah(charge_c):
    """Charge in coulombs (A s) -> mAh."""
    return np.asarray(charge_c, dtype=float) / C_PER_MAH if np.ndim(charge_c) else float(charge_c) / C_PER_MAH


def mah_to_coulomb(charge_mah):
    """Charge in mAh -> coulombs (A s)."""
    return np.asarray(charge_mah, dtype=float) * C_PER_MAH if np.ndim(charge_mah) else float(charge_mah) * C_PER_MAH
